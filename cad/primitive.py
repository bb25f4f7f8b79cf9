"""Solid and 2-D primitives on manifold3d, 4x4 transforms, mesh conversion (mm, right-handed frames).

The only module besides the part builders that touches manifold3d directly. Circles get a segment
count from the resolution and their radius, so small holes stay cheap and large arcs stay smooth:
"print" for files, "draft" for live editing, the simulations and the checks, and "live" for the
studio's view alone while a slider moves on a busy server (never simulated, checked or written).

manifold3d computes on a oneTBB thread pool linked into its wheel. A process that already runs
one per core (a CAD or simulation worker) gets it on one thread: `one_geometry_thread()`, called
at import when GEOMETRY_THREADS_ENV is "1" (`studio.engine` sets it for every pool worker).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import manifold3d as m3d
import numpy as np
import trimesh
from manifold3d import CrossSection, Manifold

from studio.errors import GeometryError

#: The resolutions a part can be written to a file at.
RESOLUTIONS: tuple[str, ...] = ("draft", "print")
#: The view's resolution while a slider moves and other tabs wait for the CPU (see studio.server.tab).
LIVE_RESOLUTION = "live"

#: "1": this process computes solids on one thread (see `one_geometry_thread`).
GEOMETRY_THREADS_ENV = "STUDIO_GEOMETRY_THREADS"


def one_geometry_thread() -> None:
    """Make manifold3d compute on the calling thread alone in this process from now on.

    oneTBB sizes its thread pool once, from the CPUs the process may run on when it first
    computes. Where every core is busy its helper threads win no time and cost CPU: on two CPUs
    the six draft parts took 123 ms of CPU for 78 ms of wall time with the pool and 81 ms of both
    on one thread (`python tests/bench/bench_cad.py --threads`). So the first computation runs
    with this thread bound to one CPU, and the binding is restored at once. Call it before any
    geometry is computed in the process; afterwards it changes nothing.
    """
    if not hasattr(os, "sched_setaffinity"):  # pragma: no cover - not Linux: the pool keeps its default
        return
    cpus = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(cpus)})
    try:
        Manifold.cube((1.0, 1.0, 1.0)).num_tri()
    finally:
        os.sched_setaffinity(0, cpus)


if os.environ.get(GEOMETRY_THREADS_ENV) == "1":
    one_geometry_thread()

#: (target chord length [mm], min segments, max segments) of a full circle per resolution. "live"
#: halves the segments of most circles and turns small holes into squares: its parts take about
#: 0.7 of a draft part's CPU (`python tests/bench/bench_cad.py --live`).
_SEGMENTS: dict[str, tuple[float, int, int]] = {"live": (6.0, 4, 16), "draft": (3.0, 8, 24),
                                                "print": (0.35, 24, 160)}


def check_resolution(resolution: str) -> str:
    """Return `resolution` or raise a GeometryError listing the allowed values."""
    if resolution not in _SEGMENTS:
        raise GeometryError(f"resolution={resolution!r} is not allowed; choose one of: {', '.join(_SEGMENTS)}")
    return resolution


def segments(radius_mm: float, resolution: str) -> int:
    """Segments of a full circle of `radius_mm` (a multiple of 4 so axis-aligned extremes are vertices)."""
    chord, lo, hi = _SEGMENTS[resolution]
    n = int(math.ceil(2 * math.pi * max(radius_mm, 1e-3) / chord))
    n = min(max(n, lo), hi)
    return 4 * int(math.ceil(n / 4))


# ---------------------------------------------------------------- transforms (4x4, mm)


def translation(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def rot_x(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    t = np.eye(4)
    t[1:3, 1:3] = [[c, -s], [s, c]]
    return t


def rot_y(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    t = np.eye(4)
    t[0, 0], t[0, 2], t[2, 0], t[2, 2] = c, s, -s, c
    return t


def rot_z(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    return t


def apply(solid: Manifold, a_T_b: np.ndarray) -> Manifold:
    """Express a solid given in frame b in frame a."""
    return solid.transform(np.asarray(a_T_b, dtype=float)[:3, :])


# ---------------------------------------------------------------- 2-D


def polygon(points: Sequence[Sequence[float]] | np.ndarray) -> CrossSection:
    """A simple polygon (any orientation) as a cross-section."""
    pts = np.asarray(points, dtype=float)
    area = 0.5 * float(np.dot(pts[:, 0], np.roll(pts[:, 1], -1)) - np.dot(np.roll(pts[:, 0], -1), pts[:, 1]))
    if area < 0:
        pts = pts[::-1]
    return CrossSection([pts])


def rect(x0: float, y0: float, x1: float, y1: float) -> CrossSection:
    return CrossSection.square((x1 - x0, y1 - y0)).translate((x0, y0))


def disk(cx: float, cy: float, radius: float, resolution: str) -> CrossSection:
    return CrossSection.circle(radius, segments(radius, resolution)).translate((cx, cy))


def stroke(points: Sequence[Sequence[float]], half_width: float, resolution: str) -> CrossSection:
    """A thick polyline with round ends and joints (a 2-D tendon path of the given half width)."""
    n = segments(half_width, resolution)
    circles = [CrossSection.circle(half_width, n).translate((float(p[0]), float(p[1]))) for p in points]
    if len(circles) == 1:
        return circles[0]
    return CrossSection.batch_boolean(
        [CrossSection.batch_hull([a, b]) for a, b in zip(circles[:-1], circles[1:], strict=True)],
        m3d.OpType.Add,
    )


def round_convex(section: CrossSection, radius: float, resolution: str) -> CrossSection:
    """Round the convex corners of a 2-D shape (a fillet where it is cut out of a part)."""
    n = segments(radius, resolution)
    return section.offset(-radius, m3d.JoinType.Round, 2.0, n).offset(radius, m3d.JoinType.Round, 2.0, n)


def round_concave(section: CrossSection, radius: float, resolution: str) -> CrossSection:
    """Fill the concave corners of a 2-D shape with fillets of `radius`."""
    n = segments(radius, resolution)
    return section.offset(radius, m3d.JoinType.Round, 2.0, n).offset(-radius, m3d.JoinType.Round, 2.0, n)


def chamfer_rect(x0: float, y0: float, x1: float, y1: float, c: float) -> CrossSection:
    """A rectangle with 45° chamfers of leg `c` at its four corners."""
    c = min(c, 0.45 * (x1 - x0), 0.45 * (y1 - y0))
    return polygon([(x0 + c, y0), (x1 - c, y0), (x1, y0 + c), (x1, y1 - c), (x1 - c, y1), (x0 + c, y1),
                    (x0, y1 - c), (x0, y0 + c)])


# ---------------------------------------------------------------- extrusion into a plane

#: Maps cross-section (X, Y) and extrusion Z into a part frame where the sketch plane is x-z and
#: the extrusion runs along -y: part (x, y, z) = (X, -Z, Y).
XZ_T_SKETCH = rot_x(math.pi / 2)
#: Sketch plane y-z, extrusion along x: part (x, y, z) = (Z, X, Y).
YZ_T_SKETCH = np.array([[0.0, 0, 1, 0], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1]])


#: Sketch vertices closer than this [mm] are merged before extrusion: float32 STL would merge them
#: anyway and leave the reloaded mesh open.
SKETCH_TOLERANCE_MM = 1e-3


def _clean(section: CrossSection) -> CrossSection:
    return section.simplify(SKETCH_TOLERANCE_MM)


def extrude_xz(section: CrossSection, y0: float, y1: float) -> Manifold:
    """Extrude a sketch drawn in the part's x-z plane (X = x, Y = z) over y in [y0, y1]."""
    solid = _clean(section).extrude(y1 - y0)
    return apply(solid, translation(0.0, y1, 0.0) @ XZ_T_SKETCH)


def extrude_yz(section: CrossSection, x0: float, x1: float) -> Manifold:
    """Extrude a sketch drawn in the part's y-z plane (X = y, Y = z) over x in [x0, x1]."""
    solid = _clean(section).extrude(x1 - x0)
    return apply(solid, translation(x0, 0.0, 0.0) @ YZ_T_SKETCH)


def extrude_xy(section: CrossSection, z0: float, z1: float) -> Manifold:
    """Extrude a sketch drawn in the x-y plane over z in [z0, z1]."""
    return _clean(section).extrude(z1 - z0).translate((0.0, 0.0, z0))


def box(x0: float, y0: float, z0: float, x1: float, y1: float, z1: float) -> Manifold:
    return Manifold.cube((x1 - x0, y1 - y0, z1 - z0)).translate((x0, y0, z0))


def cylinder_y(cx: float, cz: float, radius: float, y0: float, y1: float, resolution: str) -> Manifold:
    """A cylinder on an axis parallel to y through (cx, cz), spanning y in [y0, y1]."""
    solid = Manifold.cylinder(y1 - y0, radius, -1.0, segments(radius, resolution))
    return apply(solid, translation(cx, y1, cz) @ rot_x(math.pi / 2))


def cylinder_z(cx: float, cy: float, radius: float, z0: float, z1: float, resolution: str,
               radius_top: float | None = None) -> Manifold:
    """A cylinder (or cone frustum with `radius_top`) on a vertical axis through (cx, cy)."""
    top = radius if radius_top is None else radius_top
    solid = Manifold.cylinder(z1 - z0, radius, top, segments(max(radius, top), resolution))
    return solid.translate((cx, cy, z0))


def coaxial(steps: Sequence[tuple[float, float, float]], resolution: str) -> Manifold:
    """Coaxial cylinders (radius, z0, z1) on the z axis as one revolved solid: a stepped bore is one cutter."""
    rects = [np.array([(0.0, z0), (r, z0), (r, z1), (0.0, z1)]) for r, z0, z1 in steps]
    return Manifold.revolve(CrossSection(rects), segments(max(r for r, _, _ in steps), resolution))


def coaxial_y(cx: float, cz: float, steps: Sequence[tuple[float, float, float]], resolution: str) -> Manifold:
    """Coaxial cylinders (radius, y0, y1) on an axis parallel to y through (cx, cz)."""
    return apply(coaxial(steps, resolution), translation(cx, 0.0, cz) @ rot_x(-math.pi / 2))


def capsule(a: Sequence[float], b: Sequence[float], radius: float, resolution: str) -> Manifold:
    """The convex hull of two spheres: a round channel from point a to point b."""
    n = segments(radius, resolution)
    s = Manifold.sphere(radius, n)
    return Manifold.batch_hull([s.translate(tuple(map(float, a))), s.translate(tuple(map(float, b)))])


def union(solids: Sequence[Manifold]) -> Manifold:
    solids = [s for s in solids if not s.is_empty()]
    if not solids:
        return Manifold()
    return solids[0] if len(solids) == 1 else Manifold.batch_boolean(list(solids), m3d.OpType.Add)


def subtract(base: Manifold, cutters: Sequence[Manifold]) -> Manifold:
    cutters = [c for c in cutters if not c.is_empty()]
    if not cutters:
        return base
    return Manifold.batch_boolean([base, *cutters], m3d.OpType.Subtract)


# ---------------------------------------------------------------- boundary to trimesh


def checked(solid: Manifold, part: str) -> Manifold:
    """Return the solid or raise a GeometryError naming the part and manifold3d's status."""
    status = solid.status()
    if status != m3d.Error.NoError:
        raise GeometryError(f"part {part!r} is not a valid solid: manifold3d status {status.name}")
    if solid.is_empty():
        raise GeometryError(f"part {part!r} came out empty: its features remove all material")
    return solid


def to_trimesh(solid: Manifold) -> trimesh.Trimesh:
    """The solid as a trimesh (mm), vertices shared as manifold3d gives them."""
    mesh = solid.to_mesh()
    verts = np.asarray(mesh.vert_properties, dtype=float)[:, :3]
    faces = np.asarray(mesh.tri_verts, dtype=np.int64)
    return trimesh.Trimesh(vertices=verts, faces=faces, process=False)


def from_trimesh(mesh: trimesh.Trimesh) -> Manifold:
    """A watertight trimesh as a manifold (for posed copies and collision tests)."""
    m = m3d.Mesh(vert_properties=np.asarray(mesh.vertices, dtype=np.float32),
                 tri_verts=np.asarray(mesh.faces, dtype=np.uint32))
    return Manifold(m)
