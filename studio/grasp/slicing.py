"""Parallel-plane slices of an object mesh along its principal axes (mm, object frame, z up).

Step 1-2 of the object-slicing planner (a reconstruction of the paper's ref. [18], arXiv
1907.09142, whose text could not be read; docs/planner.md): the mesh is cut by planes normal
to each principal axis of inertia through the centre of mass, spaced `spacing_mm` apart.

A finger is a slab of the link width, not a line, so each slice's outline is the union of the
cross-sections across that slab (at `SLAB_SAMPLES` parallel planes): the fingers close against
whatever part of the object lies within their width, and each outline point remembers the plane
offset it came from, so contacts are lifted to 3-D where they are. Slices depend only on the mesh
and the slab width, so they are cached.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import shapely
import trimesh
from shapely.geometry import MultiPolygon, Polygon

from studio.finger import resample_outline

#: Distance between parallel slicing planes.
SLICE_SPACING_MM = 8.0
#: Spacing of the resampled outline points the fingers are closed against.
OUTLINE_SPACING_MM = 1.5
#: Parallel cross-sections across the finger's width whose union is the slice outline.
SLAB_SAMPLES = 5
#: Mean spacing of the surface points the planner tests against the palm and knuckles in 3-D.
SURFACE_SPACING_MM = 2.5


@dataclass(frozen=True, eq=False)
class Slice:
    """One planar cross-section: a candidate grasp plane."""

    axis_index: int  # 0, 1, 2: principal axis, smallest moment of inertia (the long axis) first
    normal: np.ndarray  # (3,) plane normal in the object frame
    offset_mm: float  # plane position along the normal, from the centre of mass
    to_3d: np.ndarray  # (4, 4) slice coordinates (u, v, 0, 1) -> object frame
    polygon: Polygon | MultiPolygon  # the slab outline (union of cross-sections), slice coordinates
    points_mm: np.ndarray  # (P, 2) resampled exterior rings
    normals: np.ndarray  # (P, 2) inward unit normals at those points
    depth_mm: np.ndarray  # (P,) out-of-plane offset (along `normal`) of the section each point lies on
    slab_width_mm: float
    extent_mm: tuple[float, float]  # the object's extent along `normal`, from the centre of mass
    hull_mm: np.ndarray  # (H, 2) convex hull of the outline, for width tests

    def width_mm(self, direction: np.ndarray) -> np.ndarray:
        """Caliper width of the outline across unit directions (…, 2)."""
        proj = self.hull_mm @ np.asarray(direction, dtype=float).T
        return proj.max(axis=0) - proj.min(axis=0)

    @property
    def min_width_mm(self) -> float:
        ang = np.linspace(0.0, np.pi, 90, endpoint=False)
        return float(self.width_mm(np.stack([np.cos(ang), np.sin(ang)], axis=1)).min())


def principal_axes(mesh: trimesh.Trimesh, tie_ratio: float = 0.03) -> np.ndarray:
    """Rows: the principal axes of inertia (3, 3), smallest moment first, right-handed.

    Where moments tie (within `tie_ratio`, e.g. the two radial axes of a can or all three of a
    ball) the axes inside that eigenspace are arbitrary; they are then chosen as close as possible
    to the object frame's z, x, y axes in that order, so that an upright object is sliced
    horizontally (planes parallel to the table) as well.
    """
    inertia = np.asarray(mesh.moment_inertia, dtype=float)
    w, v = np.linalg.eigh(inertia)
    axes = v.T.copy()
    scale = max(float(np.abs(w).max()), 1e-12)
    groups: list[list[int]] = []
    for i in range(3):
        if groups and abs(w[i] - w[groups[-1][-1]]) <= tie_ratio * scale:
            groups[-1].append(i)
        else:
            groups.append([i])
    for g in groups:
        if len(g) < 2:
            continue
        basis = axes[g]  # rows spanning the tied eigenspace
        chosen: list[np.ndarray] = []
        for ref in np.eye(3)[[2, 0, 1]]:
            vec = basis.T @ (basis @ ref)  # projection of ref onto the eigenspace
            for c in chosen:
                vec = vec - np.dot(vec, c) * c
            if np.linalg.norm(vec) > 1e-6:
                chosen.append(vec / np.linalg.norm(vec))
            if len(chosen) == len(g):
                break
        axes[g] = np.array(chosen)
    for i in range(3):
        j = int(np.argmax(np.abs(axes[i])))
        if axes[i, j] < 0:
            axes[i] = -axes[i]
    if np.linalg.det(axes) < 0:
        axes[2] = -axes[2]
    return axes


def _polygons(segments: np.ndarray) -> list[Polygon]:
    """Filled polygons bounded by a cross-section's segments (S, 2, 2) in slice coordinates.

    A region inside another (a cup's cavity, a handle's loop) is filled too: the fingers close
    from outside, so only the outer boundary matters. Endpoints are rounded to 1 nm so that the
    segments of neighbouring faces meet exactly.
    """
    if len(segments) == 0:
        return []
    lines = shapely.linestrings(np.round(np.asarray(segments, dtype=float), 6))
    faces = shapely.get_parts(shapely.polygonize(lines))
    faces = [f for f in faces if f.is_valid and f.area > 1e-9]
    if not faces:
        return []
    union = shapely.union_all(faces)
    return [g for g in getattr(union, "geoms", [union]) if isinstance(g, Polygon) and g.area > 1.0]


def _make_slice(axis_index: int, normal: np.ndarray, offset: float, to_3d: np.ndarray,
                layers: list[tuple[float, list[Polygon]]], slab_width: float,
                extent: tuple[float, float]) -> Slice | None:
    polys = [p for _, ps in layers for p in ps]
    if not polys:
        return None
    union = shapely.union_all(polys)
    parts = [g for g in getattr(union, "geoms", [union]) if isinstance(g, Polygon) and g.area > 1.0]
    if not parts:
        return None
    rings_p, rings_n = [], []
    for poly in parts:
        p, n = resample_outline(np.asarray(poly.exterior.coords, dtype=float), OUTLINE_SPACING_MM)
        rings_p.append(p)
        rings_n.append(n)
    pts = np.concatenate(rings_p)
    # each point lies on the layer whose boundary is nearest
    dist = np.full((len(layers), len(pts)), np.inf)
    for k, (_, ps) in enumerate(layers):
        if ps:
            dist[k] = shapely.distance(shapely.MultiPolygon(ps).boundary, shapely.points(pts))
    depth = np.array([d for d, _ in layers])[np.argmin(dist, axis=0)]
    geom = parts[0] if len(parts) == 1 else MultiPolygon(parts)
    hull = np.asarray(shapely.convex_hull(geom).exterior.coords, dtype=float)
    return Slice(axis_index, normal, float(offset), to_3d, geom, pts, np.concatenate(rings_n), depth,
                 float(slab_width), extent, hull)


def section_offsets(mesh: trimesh.Trimesh, normal: np.ndarray, spacing_mm: float) -> np.ndarray:
    """Plane offsets from the centre of mass, `spacing_mm` apart, strictly inside the object."""
    proj = (mesh.vertices - mesh.center_mass) @ normal
    lo, hi = float(proj.min()), float(proj.max())
    num = max(1, int(np.floor((hi - lo) / spacing_mm)))
    mid = 0.5 * (lo + hi)
    return mid + (np.arange(num) - (num - 1) / 2.0) * spacing_mm


def slice_mesh(mesh: trimesh.Trimesh, slab_width_mm: float = 0.0,
               spacing_mm: float = SLICE_SPACING_MM) -> tuple[Slice, ...]:
    """All slices of a mesh along its three principal axes, each with the outline of a slab
    `slab_width_mm` wide (0: the plain cross-section); cached per mesh, width and spacing."""
    return _slices_cached(_MeshKey(mesh), round(float(slab_width_mm), 6), float(spacing_mm))


@lru_cache(maxsize=128)
def _slices_cached(key: _MeshKey, slab_width_mm: float, spacing_mm: float) -> tuple[Slice, ...]:
    mesh = key.mesh
    layers_at = (np.linspace(-0.5, 0.5, SLAB_SAMPLES) * slab_width_mm if slab_width_mm > 0
                 else np.zeros(1))
    out: list[Slice] = []
    for i, normal in enumerate(principal_axes(mesh)):
        offsets = section_offsets(mesh, normal, spacing_mm)
        heights = (offsets[:, None] + layers_at[None, :]).ravel()
        sections, _, _ = trimesh.intersections.mesh_multiplane(mesh, mesh.center_mass, normal, heights)
        to_3d = _plane_transform(mesh, normal)
        proj = (mesh.vertices - mesh.center_mass) @ normal
        extent = (float(proj.min()), float(proj.max()))
        for k, off in enumerate(offsets):
            layers = [(float(d), _polygons(sections[k * len(layers_at) + j])) for j, d in enumerate(layers_at)]
            t = to_3d.copy()
            t[:3, 3] = to_3d[:3, 3] + off * normal
            s = _make_slice(i, normal, off, t, layers, slab_width_mm, extent)
            if s is not None:
                out.append(s)
    return tuple(out)


def surface_points(mesh: trimesh.Trimesh, spacing_mm: float = SURFACE_SPACING_MM) -> np.ndarray:
    """Points (N, 3) on the whole surface: the mesh's vertices and area-weighted samples about
    `spacing_mm` apart (fixed seed, so deterministic); cached per mesh. What the planner tests the
    palm and knuckles against away from the slice's slab."""
    return _surface_cached(_MeshKey(mesh), float(spacing_mm))


@lru_cache(maxsize=128)
def _surface_cached(key: _MeshKey, spacing_mm: float) -> np.ndarray:
    mesh = key.mesh
    count = int(np.ceil(mesh.area / spacing_mm**2))
    samples, _ = trimesh.sample.sample_surface(mesh, count, seed=0)
    pts = np.vstack([np.asarray(mesh.vertices, dtype=float), np.asarray(samples, dtype=float)])
    pts.setflags(write=False)
    return pts


def _plane_transform(mesh: trimesh.Trimesh, normal: np.ndarray) -> np.ndarray:
    """Slice coordinates -> object frame for the plane through the centre of mass (the transform
    trimesh's `mesh_multiplane` uses, shifted by each height along the normal)."""
    return np.linalg.inv(trimesh.geometry.plane_transform(origin=mesh.center_mass, normal=normal))


class _MeshKey:
    """Hashable handle on a mesh: equal when the vertex and face arrays are equal.

    Not trimesh's `identifier_hash`, which is invariant to rigid motion: an object laid on its side
    would get the upright object's slices, in the wrong frame.
    """

    def __init__(self, mesh: trimesh.Trimesh) -> None:
        self.mesh = mesh
        v = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
        f = np.ascontiguousarray(mesh.faces, dtype=np.int64)
        self.key = hashlib.blake2b(v.tobytes() + f.tobytes(), digest_size=16).hexdigest()

    def __hash__(self) -> int:
        return hash(self.key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _MeshKey) and other.key == self.key
