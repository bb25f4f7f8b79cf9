"""Procedural watertight meshes for the object library (mm; z up, origin at the resting base centre).

Every builder returns a `Construction`: the mesh plus the point sets whose convex hulls are the
object's collision pieces, taken from the construction itself (a revolved profile splits where it
turns concave, a cup wall splits into sectors, a handle into tube segments). No boolean operations:
surfaces are built as stacks of vertex rings joined by quads, so they are closed by construction.

Revolved rings put their vertices at angles (k + 1/2)·360°/n, so a flat facet (not an edge) faces
+x, +y, -x and -y: a can laid on its side rests on a facet, and the mug's handle leaves its wall
through the three facets centred on +x.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import trimesh

from studio.errors import ObjectError

#: Facets around a revolved or lofted outline: a lying can rests on a facet instead of rolling (a
#: smooth-looking 64-gon; see docs/physics.md, the simulation recipe, on lying cylinders), at a modest triangle count.
DEFAULT_SEGMENTS = 64
#: Points per quarter arc in profiles and rounded corners.
DEFAULT_ARC_STEPS = 8

ProfileFn = Callable[[int], np.ndarray]


@dataclass(frozen=True, eq=False)
class Construction:
    """A built mesh (mm) and the point sets whose convex hulls are its collision pieces (mm)."""

    mesh: trimesh.Trimesh
    pieces: tuple[np.ndarray, ...]


# ----------------------------------------------------------------------------------------- core


def ring_angles(segments: int) -> np.ndarray:
    """Vertex angles (rad) of a revolved ring: half a step off the axes so facets face ±x and ±y."""
    return (np.arange(segments) + 0.5) * (2.0 * math.pi / segments)


def _dedup_consecutive(points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    keep = [0]
    for i in range(1, len(points)):
        if np.linalg.norm(points[i] - points[keep[-1]]) > tol:
            keep.append(i)
    return points[keep]


def surface_from_rings(
    rings: Sequence[np.ndarray],
    *,
    drop_quads: frozenset[tuple[int, int]] = frozenset(),
    extra_vertices: np.ndarray | None = None,
    extra_quads: Sequence[tuple[int, int, int, int]] = (),
    name: str = "mesh",
    check: bool = True,
) -> trimesh.Trimesh:
    """Join consecutive rings of equal size by quads into one closed surface.

    The first and the last ring must each collapse to a point (the poles); rings may also have
    coincident points (a sharp corner of a rounded rectangle), which are merged. `drop_quads`
    removes the quad (ring i, segment k) to leave a hole that `extra_quads` (indices into the
    stacked ring vertices followed by `extra_vertices`) close again, e.g. a mug handle.
    `check=False` skips the closed-solid check (for flat, zero-volume sub-stacks).

    Raises:
        ObjectError: if the result is not a closed, consistently wound, positive-volume solid.
    """
    n = len(rings[0])
    if any(len(r) != n for r in rings):
        raise ObjectError(f"{name}: rings must all have {n} points")
    vertices = np.vstack([np.asarray(r, dtype=float) for r in rings])
    quads: list[tuple[int, int, int, int]] = []
    for i in range(len(rings) - 1):
        for k in range(n):
            if (i, k) in drop_quads:
                continue
            k1 = (k + 1) % n
            quads.append((i * n + k, i * n + k1, (i + 1) * n + k1, (i + 1) * n + k))
    if extra_vertices is not None:
        vertices = np.vstack([vertices, extra_vertices])
    quads.extend(extra_quads)
    q = np.asarray(quads, dtype=np.int64)
    faces = np.vstack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    # merge coincident vertices (poles, collapsed corners), then drop the faces they degenerate
    key = np.round(vertices, 9)
    unique, inverse = np.unique(key, axis=0, return_inverse=True)
    faces = inverse.reshape(-1)[faces]
    ok = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    mesh = trimesh.Trimesh(vertices=unique, faces=faces[ok], process=False)
    if extra_quads:
        trimesh.repair.fix_winding(mesh)
    if not check:
        return mesh
    if mesh.volume < 0:
        mesh.invert()
    if not (mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0):
        raise ObjectError(f"{name}: construction did not close into a watertight solid")
    return mesh


def revolve_rings(profile: np.ndarray, segments: int = DEFAULT_SEGMENTS) -> list[np.ndarray]:
    """Rings of a profile (r, z) revolved about z; a point with r = 0 becomes a pole ring."""
    theta = ring_angles(segments)
    c, s = np.cos(theta), np.sin(theta)
    return [np.column_stack([r * c, r * s, np.full(segments, z)]) for r, z in profile]


def profile_volume_mm3(profile: np.ndarray) -> float:
    """Volume of the smooth solid of revolution of a closed (r, z) polygon (Pappus, frustum sums)."""
    r, z = profile[:, 0], profile[:, 1]
    r2, z2 = np.roll(r, -1), np.roll(z, -1)
    return float(abs(np.sum(math.pi * (z2 - z) * (r * r + r * r2 + r2 * r2) / 3.0)))


def polygon_area_ratio(segments: int) -> float:
    """Area of a regular n-gon inscribed in a circle, over the circle's area."""
    return segments / (2.0 * math.pi) * math.sin(2.0 * math.pi / segments)


def elliptical_arc(cr: float, cz: float, ar: float, az: float, a0_deg: float, a1_deg: float,
                steps: int) -> np.ndarray:
    """Points (r, z) on an elliptical arc centred (cr, cz) with semi-axes (ar, az), both ends included."""
    a = np.radians(np.linspace(a0_deg, a1_deg, steps + 1))
    return np.column_stack([cr + ar * np.cos(a), cz + az * np.sin(a)])


def _convex_runs(rings: Sequence[np.ndarray], name: str, rel_tol: float = 2e-3) -> tuple[np.ndarray, ...]:
    """Split a stack of planar convex rings (pole to pole) into runs whose hull is the run's own solid.

    Greedy: a run grows ring by ring while its convex hull holds no more than `rel_tol` extra
    volume over the true solid between its first and last ring (capped flat), so the pieces
    follow the outline where it turns inward (a bottle's neck, the step under a cap).
    """
    whole = np.vstack(rings)
    bands = np.array([_band_volume(rings[i], rings[i + 1], name) for i in range(len(rings) - 1)])
    if trimesh.convex.convex_hull(whole).volume <= bands.sum() * (1.0 + rel_tol):
        return (whole,)
    pieces: list[np.ndarray] = []
    start, last = 0, len(rings) - 1
    while start < last:
        end = start + 1
        while end < last:
            hull = trimesh.convex.convex_hull(np.vstack(rings[start:end + 2])).volume
            if hull > bands[start:end + 1].sum() * (1.0 + rel_tol):
                break
            end += 1
        pieces.append(np.vstack(rings[start:end + 1]))
        start = end
    return tuple(pieces)


def _band_volume(lower: np.ndarray, upper: np.ndarray, name: str) -> float:
    """Volume between two planar rings joined by quads, capped flat (0 for two coincident poles)."""
    n = len(lower)
    sub = [np.tile(lower.mean(axis=0), (n, 1)), lower, upper, np.tile(upper.mean(axis=0), (n, 1))]
    tri = surface_from_rings(sub, name=name, check=False).triangles
    return abs(float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum()) / 6.0)


# ------------------------------------------------------------------------------------- builders


def revolved_solid(profile_fn: ProfileFn, *, name: str, segments: int = DEFAULT_SEGMENTS,
                   arc_steps: int = DEFAULT_ARC_STEPS) -> Construction:
    """A solid of revolution from an outline running from (0, 0) up the outside to (0, top).

    Args:
        profile_fn: returns the (r, z) outline in mm for a given number of points per arc; the
            outline must start and end on the axis and have z non-decreasing.
        name: used in error messages.
        segments: facets around the axis.
        arc_steps: points per arc of the outline.
    """
    profile = _dedup_consecutive(profile_fn(arc_steps))
    rings = revolve_rings(profile, segments)
    mesh = surface_from_rings(rings, name=name)
    return Construction(mesh, _convex_runs(rings, name))


def cylinder_can(diameter_mm: float, height_mm: float, chamfer_mm: float, *, name: str,
                 segments: int = DEFAULT_SEGMENTS) -> Construction:
    """A can: a cylinder whose two rims are chamfered by `chamfer_mm` (convex: one piece)."""
    r, h, c = diameter_mm / 2.0, height_mm, chamfer_mm
    profile = np.array([[0, 0], [r - c, 0], [r, c], [r, h - c], [r - c, h], [0, h]], dtype=float)
    rings = revolve_rings(_dedup_consecutive(profile), segments)
    mesh = surface_from_rings(rings, name=name)
    return Construction(mesh, (mesh.vertices.copy(),))


def rounded_rect_ring(a: float, b: float, c: float, steps: int, z: float) -> np.ndarray:
    """A rounded rectangle of half-widths (a, b) and corner radius c at height z, counter-clockwise.

    Always 4·(steps + 1) points, so rings of different sizes join by quads; with c = 0 the corner
    points coincide (merged later).
    """
    pts = []
    corners = ((a - c, b - c, 0.0), (-(a - c), b - c, 90.0), (-(a - c), -(b - c), 180.0),
               (a - c, -(b - c), 270.0))
    for cx, cy, a0 in corners:
        ang = np.radians(np.linspace(a0, a0 + 90.0, steps + 1))
        pts.append(np.column_stack([cx + c * np.cos(ang), cy + c * np.sin(ang)]))
    xy = np.vstack(pts)
    return np.column_stack([xy, np.full(len(xy), z)])


SectionFn = Callable[[int], np.ndarray]  # steps -> rows (z, a, b, c), z non-decreasing


def lofted_solid(section_fn: SectionFn, *, name: str, corner_steps: int = 4,
                 arc_steps: int = DEFAULT_ARC_STEPS) -> Construction:
    """A loft of rounded-rectangle sections (z, half-width a, half-width b, corner radius c).

    The first and last sections are capped flat with a fan from their centre.
    """
    rows = section_fn(arc_steps)
    rings = [rounded_rect_ring(a, b, c, corner_steps, z) for z, a, b, c in rows]
    n = len(rings[0])
    bottom = np.tile([0.0, 0.0, rows[0][0]], (n, 1))
    top = np.tile([0.0, 0.0, rows[-1][0]], (n, 1))
    rings = [bottom, *rings, top]
    mesh = surface_from_rings(rings, name=name)
    return Construction(mesh, _convex_runs(rings, name))


def rounded_box_sections(x_mm: float, y_mm: float, z_mm: float, edge_radius_mm: float,
                         vertical_radius_mm: float | None = None) -> SectionFn:
    """Sections of a box whose edges are rounded (the box shrunk by the radius, swept by a ball).

    `vertical_radius_mm` (>= edge radius) rounds the four vertical edges more, as on a tin can.
    """
    rho = edge_radius_mm
    rv = rho if vertical_radius_mm is None else vertical_radius_mm
    a, b = x_mm / 2.0, y_mm / 2.0

    def sections(steps: int) -> np.ndarray:
        phi = np.radians(np.linspace(0.0, 90.0, steps + 1))
        s = rho * np.sin(phi)
        z_lo = rho * (1.0 - np.cos(phi))
        lo = np.column_stack([z_lo, a - rho + s, b - rho + s, rv - rho + s])
        hi = np.column_stack([z_mm - z_lo, a - rho + s, b - rho + s, rv - rho + s])[::-1]
        return np.vstack([lo, hi])

    return sections


def sections_volume_mm3(section_fn: SectionFn, steps: int = 400) -> float:
    """Volume of the smooth loft: the rounded-rectangle section area integrated over z."""
    rows = section_fn(steps)
    z, a, b, c = rows.T
    area = 4.0 * a * b - (4.0 - math.pi) * c * c
    return float(np.trapezoid(area, z))


def sphere(diameter_mm: float, *, segments: int = 48, rings: int = 24) -> Construction:
    """A faceted ball resting on a flat polygonal facet centred under its centre (origin there).

    A revolved polygon inscribed in the meridian, its vertices at polar angles (i + 1/2)·180°/rings,
    so both poles are small flat facets: the ball stands still instead of balancing on a vertex.
    """
    r = diameter_mm / 2.0
    polar = (np.arange(rings) + 0.5) * math.pi / rings
    z0 = r * math.cos(polar[0])
    meridian = np.column_stack([r * np.sin(polar), z0 - r * np.cos(polar)])
    profile = np.vstack([[[0.0, 0.0]], meridian, [[0.0, 2.0 * z0]]])
    rings_ = revolve_rings(profile, segments)
    mesh = surface_from_rings(rings_, name="sphere")
    return Construction(mesh, (np.vstack(rings_),))


def cup_profile(base_diameter_mm: float, rim_diameter_mm: float, height_mm: float, wall_mm: float,
                floor_mm: float, base_chamfer_mm: float = 0.0,
                band_levels_mm: Sequence[float] = ()) -> np.ndarray:
    """Outline (r, z) of an open cup: up the outside, across the rim, down the inside to the axis.

    The wall keeps its normal thickness `wall_mm` on a tapered side; `band_levels_mm` adds
    outline points on the outer wall (where a handle is welded on).
    """
    rb, rt, h = base_diameter_mm / 2.0, rim_diameter_mm / 2.0, height_mm
    slope = (rt - rb) / h  # dr/dz of the wall
    dr = wall_mm * math.sqrt(1.0 + slope * slope)  # horizontal offset that keeps the normal thickness
    c = base_chamfer_mm
    pts: list[tuple[float, float]] = [(0.0, 0.0)]
    if c > 0:
        pts += [(rb - c, 0.0), (rb + slope * c, c)]
    else:
        pts += [(rb, 0.0)]
    pts += [(rb + slope * z, z) for z in sorted(band_levels_mm)]
    pts += [(rt, h), (rt - dr, h), (rb - dr + slope * floor_mm, floor_mm), (0.0, floor_mm)]
    return np.asarray(pts, dtype=float)


def open_cup(profile: np.ndarray, *, name: str, segments: int = DEFAULT_SEGMENTS,
             wall_sectors: int = 32) -> Construction:
    """A revolved open cup (a concave shell); pieces: the floor disc and `wall_sectors` wall slabs."""
    rings = revolve_rings(profile, segments)
    mesh = surface_from_rings(rings, name=name)
    return Construction(mesh, _cup_pieces(profile, segments, wall_sectors))


def _cup_pieces(profile: np.ndarray, segments: int, wall_sectors: int) -> tuple[np.ndarray, ...]:
    # the outline is [axis, outside..., rim outer, rim inner, inner floor corner, axis]
    floor_z = profile[-1, 1]
    rim_outer, rim_inner, floor_inner = profile[-4], profile[-3], profile[-2]
    outside = profile[1:-3]
    r_out_at_floor = float(np.interp(floor_z, outside[:, 1], outside[:, 0]))
    floor_outline = np.vstack([outside[outside[:, 1] <= floor_z], [[r_out_at_floor, floor_z]],
                               [floor_inner]])
    pieces = [np.vstack(revolve_rings(floor_outline, segments))]
    wall_outline = np.array([[r_out_at_floor, floor_z], rim_outer, rim_inner, floor_inner])
    theta = ring_angles(segments)
    per = segments // wall_sectors
    for s in range(wall_sectors):
        idx = [(s * per + j) % segments for j in range(per + 1)]
        th = theta[idx]
        pts = [np.column_stack([r * np.cos(th), r * np.sin(th), np.full(len(th), z)]) for r, z in wall_outline]
        pieces.append(np.vstack(pts))
    return tuple(pieces)


def mug(body_diameter_mm: float, height_mm: float, wall_mm: float, floor_mm: float,
        handle_bottom_mm: float, handle_top_mm: float, handle_thickness_mm: float,
        handle_stub_mm: float, *, name: str, segments: int = DEFAULT_SEGMENTS,
        handle_facets: int = 3, arc_steps: int = 16, wall_sectors: int = 16) -> Construction:
    """A straight mug with a D-shaped handle welded to its wall by construction (one genus-1 solid).

    The handle is a tube of rectangular section `handle_facets` wall facets wide (in y) and
    `handle_thickness_mm` thick. Its two ends are the wall's own vertices around the facets
    centred on +x at the heights `handle_bottom_mm` and `handle_top_mm` (the quads there are
    removed and the tube is stitched into the holes); between them it runs out by
    `handle_stub_mm`, round a half circle, and back.
    """
    R, t = body_diameter_mm / 2.0, handle_thickness_mm
    z1, z2 = handle_bottom_mm, handle_top_mm
    if not (floor_mm + t / 2 < z1 and z1 + t / 2 < z2 - t / 2 and z2 + t / 2 < height_mm):
        raise ObjectError(f"{name}: handle heights {z1}..{z2} mm do not fit the {height_mm} mm body")
    levels = [z1 - t / 2, z1 + t / 2, z2 - t / 2, z2 + t / 2]
    profile = cup_profile(body_diameter_mm, body_diameter_mm, height_mm, wall_mm, floor_mm,
                          base_chamfer_mm=1.5, band_levels_mm=levels)
    rings = revolve_rings(profile, segments)
    row = {round(float(z), 9): i for i, (r, z) in enumerate(profile) if abs(r - R) < 1e-9}
    lo_ring, hi_ring = row[round(z1 - t / 2, 9)], row[round(z2 - t / 2, 9)]
    half = handle_facets // 2
    ks = [(k - half - 1) % segments for k in range(handle_facets + 1)]  # vertex columns around +x
    facets = ks[:-1]
    drop = frozenset((ring, k) for ring in (lo_ring, hi_ring) for k in facets)

    def vid(ring: int, k: int) -> int:
        return ring * segments + k

    # hole cycles ordered [outer side of the loop: columns ascending, inner side: descending]
    lower = [vid(lo_ring, k) for k in ks] + [vid(lo_ring + 1, k) for k in reversed(ks)]
    upper = [vid(hi_ring + 1, k) for k in ks] + [vid(hi_ring, k) for k in reversed(ks)]
    u = R * np.sin(ring_angles(segments)[ks])  # lateral (y) positions of the columns
    x0 = R + handle_stub_mm
    rho = (z2 - z1) / 2.0
    zc = (z1 + z2) / 2.0
    tube_rings = []
    for phi in np.radians(np.linspace(-90.0, 90.0, arc_steps + 1)):
        centre = np.array([x0 + rho * math.cos(phi), 0.0, zc + rho * math.sin(phi)])
        normal = np.array([math.cos(phi), 0.0, math.sin(phi)])
        outer = [centre + [0.0, y, 0.0] + normal * t / 2 for y in u]
        inner = [centre + [0.0, y, 0.0] - normal * t / 2 for y in reversed(u)]
        tube_rings.append(np.array(outer + inner))
    base = len(rings) * segments
    extra = np.vstack(tube_rings)
    m = len(lower)
    chain = [lower] + [list(range(base + j * m, base + (j + 1) * m)) for j in range(len(tube_rings))] + [upper]
    quads = []
    for a_ring, b_ring in zip(chain[:-1], chain[1:], strict=True):
        for i in range(m):
            i1 = (i + 1) % m
            quads.append((a_ring[i], a_ring[i1], b_ring[i1], b_ring[i]))
    mesh = surface_from_rings(rings, drop_quads=drop, extra_vertices=extra, extra_quads=quads, name=name)
    all_vertices = np.vstack([np.vstack(rings), extra])
    pieces = list(_cup_pieces(profile, segments, wall_sectors))
    for j in range(0, len(chain) - 1, 2):
        pieces.append(np.vstack([all_vertices[chain[i]] for i in range(j, min(j + 3, len(chain)))]))
    return Construction(mesh, tuple(pieces))


def handle_volume_mm3(body_diameter_mm: float, handle_bottom_mm: float, handle_top_mm: float,
                      handle_thickness_mm: float, handle_stub_mm: float, segments: int = DEFAULT_SEGMENTS,
                      handle_facets: int = 3) -> float:
    """Volume of the ideal handle: its rectangular section times its centre-line length (Pappus)."""
    R = body_diameter_mm / 2.0
    width = 2.0 * R * math.sin(handle_facets * math.pi / segments)
    rho = (handle_top_mm - handle_bottom_mm) / 2.0
    stub = R + handle_stub_mm - R * math.cos(math.pi / segments)  # from the flat facet outwards
    return width * handle_thickness_mm * (math.pi * rho + 2.0 * stub)
