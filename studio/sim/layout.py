"""Where a trial starts: the object placed on the table and the gripper above it (SI, world z up; no pybullet).

The table is z = 0. The object is put down in its placed pose (`placed_object`), its longest
footprint side along world y (the joint axes), its footprint centre at the requested xy; the
gripper points down over it with the palm as low as the open fingers allow. The studio uses this
module to show the start of a trial without running physics.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from studio.cache import BoundedCache
from studio.design import GripperDesign
from studio.errors import SimulationError
from studio.grasp.closing import ClosingModel, link_rectangles
from studio.grasp.planner import link_outline_points

#: Gripper pointing down: its +z (finger direction) along world -z, its x along world x.
DOWN_WXYZ = (0.0, 1.0, 0.0, 0.0)
#: Gripper lying on its side: fingers along world +x, its x along world y, joint axes vertical.
SIDE_WXYZ = (0.5, 0.5, 0.5, 0.5)
#: The canned start layouts ...
PRESETS = ("top", "side")
#: ... and "planned": the object exactly as a grasp planner saw it (as given, no turn, no jitter;
#: the table is its frame's z = 0), the gripper at the planned pose (`studio.sim.grasp_start`).
APPROACHES = (*PRESETS, "planned")
#: Open fingertips stay this far above the table; the palm stays this far above the object.
TABLE_CLEARANCE_M = 0.008
PALM_CLEARANCE_M = 0.005
#: An object narrower than the open fingers' gap minus twice this margin starts between them.
FINGER_GAP_MARGIN_M = 0.002
#: The object's lowest point starts this far above the table (it settles before the motor starts).
DROP_M = 2e-4
#: Seeded placement jitter of the object (1 sigma).
PLACEMENT_JITTER_M = 0.001
YAW_JITTER_RAD = math.radians(1.0)
#: Hull vertices kept per collision piece (see `thin_hull`).
MAX_HULL_VERTICES = 256


@dataclass(frozen=True)
class ObjectModel:
    """What the simulation needs of a household object, in SI units in the object's frame."""

    name: str
    pieces_m: list[np.ndarray]
    mass_kg: float
    com_m: np.ndarray
    inertia_kg_m2: np.ndarray
    friction_ratio: float
    #: How far the thinned hulls lie inside the object's own pieces at most [m].
    hull_deviation_m: float = 0.0

    @classmethod
    def from_object(cls, obj: Any) -> ObjectModel:
        pieces = []
        deviation = 0.0
        for piece in obj.collision_pieces():
            verts = np.asarray(getattr(piece, "vertices", piece), dtype=float) * 1e-3
            thin, dev = thin_hull(verts, MAX_HULL_VERTICES)
            pieces.append(thin)
            deviation = max(deviation, dev)
        return cls(
            name=str(getattr(obj, "name", "object")),
            pieces_m=pieces,
            mass_kg=float(obj.mass_g) * 1e-3,
            com_m=np.asarray(obj.center_of_mass_mm, dtype=float) * 1e-3,
            inertia_kg_m2=np.asarray(obj.inertia_kg_m2, dtype=float),
            friction_ratio=float(obj.friction_ratio),
            hull_deviation_m=deviation,
        )

    def bounds_m(self) -> np.ndarray:
        v = np.concatenate(self.pieces_m)
        return np.stack([v.min(axis=0), v.max(axis=0)])


def thin_hull(points: np.ndarray, max_vertices: int) -> tuple[np.ndarray, float]:
    """At most `max_vertices` of a point set's hull vertices, spread by farthest-point sampling.

    Returns the kept points and how far the original points lie outside their hull [same unit].
    Bullet's convex-convex tests cost in proportion to the hull's vertices; a library bottle's
    body has 1536, and 256 of them change the surface by a fraction of a millimetre.
    """
    try:
        v = points[ConvexHull(points).vertices]
    except QhullError:
        return points, 0.0  # flat or degenerate: leave it to pybullet (which will say so)
    if len(v) <= max_vertices:
        return v, 0.0
    chosen = [int(np.argmax(np.linalg.norm(v - v.mean(axis=0), axis=1)))]
    dist = np.linalg.norm(v - v[chosen[0]], axis=1)
    for _ in range(max_vertices - 1):
        i = int(np.argmax(dist))
        chosen.append(i)
        dist = np.minimum(dist, np.linalg.norm(v - v[i], axis=1))
    kept = v[np.sort(np.array(chosen))]
    eq = ConvexHull(kept).equations
    return kept, max(float((points @ eq[:, :3].T + eq[:, 3]).max()), 0.0)


def placed_object(obj: Any) -> Any:
    """The pose in which an object is put on the table for a top-down grasp.

    An object with a long axis (a bottle, a can, a box) that stands taller than 1.5x its narrower
    footprint side is laid on its side, long axis along the joint axes: the paper's hard case of
    a bottle lying across the fingers. Every other object stands as the library gives it. The same
    rule applies to every object.
    """
    if getattr(obj, "long_axis", None) is None or getattr(obj, "pose", "upright") != "upright":
        return obj
    v = np.concatenate([np.asarray(getattr(p, "vertices", p), dtype=float) for p in obj.collision_pieces()])
    ext = v.max(axis=0) - v.min(axis=0)
    if ext[2] > 1.5 * min(ext[0], ext[1]):
        return obj.laid_on_side()
    return obj


def open_finger_profile_mm(design: GripperDesign) -> tuple[np.ndarray, float]:
    """Finger 0's inner face on the open stops as a polyline (depth below the palm face, |x| from the
    centre) [mm], knuckle first, and the open fingers' deepest point (their lowest, pointing down)."""
    model = ClosingModel.from_design(design)
    q_open = np.broadcast_to(model.path_q_rad[0], (2, 2))
    rects = link_rectangles(model, q_open)[0]  # finger 0: (2 links, 4 corners, 2)
    inner_x = model.base_x_mm + model.half_thickness_mm
    pts = [(0.0, inner_x), (model.knuckle_mm, inner_x)]
    for k in range(2):  # the inner face runs from corner 0 to corner 1 of each link
        pts += [(float(rects[k, 0, 1]), float(rects[k, 0, 0])), (float(rects[k, 1, 1]), float(rects[k, 1, 0]))]
    profile = np.array([(z, abs(x)) for z, x in pts])
    deepest = float(link_outline_points(model, q_open)[..., 1].max())
    return profile, deepest


def top_palm_height_m(design: GripperDesign, width_m: float, top_m: float) -> float:
    """The lowest palm height for a top approach at which an object `width_m` across the fingers and
    `top_m` tall passes between the open (possibly splayed) fingers, the fingertips clear of the
    table and the palm clear of its top; if it can never pass, the fingertips above its top."""
    profile, deepest = open_finger_profile_mm(design)
    half = (0.5 * width_m + FINGER_GAP_MARGIN_M) * 1e3
    top, low = top_m * 1e3, deepest + TABLE_CLEARANCE_M * 1e3
    high = top + deepest + TABLE_CLEARANCE_M * 1e3  # the fingertips above its top

    def passes(palm: float) -> bool:
        s = np.linspace(max(palm - top, 0.0), min(palm, deepest), 64)  # the object's depths beside the fingers
        if s[0] >= s[-1]:
            return False  # all of it below the fingertips: not between them (that is `high`)
        gap = np.full(len(s), np.inf)
        for (z0, x0), (z1, x1) in zip(profile[:-1], profile[1:], strict=True):
            lo, hi = min(z0, z1), max(z0, z1)
            on = (s >= lo) & (s <= hi)
            x = x0 if hi - lo < 1e-9 else x0 + (x1 - x0) * (s - z0) / (z1 - z0)
            gap = np.where(on, np.minimum(gap, x), gap)
        return bool((gap >= half).all())

    for palm in np.arange(max(low, top + PALM_CLEARANCE_M * 1e3), high, 1.0):
        if passes(float(palm)):
            return float(palm) * 1e-3
    return high * 1e-3


#: (id(object), approach) -> (object, placed object, its ObjectModel): placing and thinning an object's
#: hulls takes a few hundred ms and depends on the object alone, not on the design. The object is
#: kept in the value, so its id cannot be reused while its entry lives.
_PLACED: BoundedCache[tuple[int, str], tuple[Any, Any, ObjectModel]] = BoundedCache(32)


def _placed_model(obj: Any, approach: str) -> tuple[Any, ObjectModel]:
    """The object as placed for `approach` and its simulation model; cached per object."""
    def make() -> tuple[Any, Any, ObjectModel]:
        placed = placed_object(obj) if approach == "top" else obj
        return obj, placed, ObjectModel.from_object(placed)

    _obj, placed, om = _PLACED.get_or_make((id(obj), approach), make)
    return placed, om


@dataclass(frozen=True, eq=False)
class StartLayout:
    """Start poses of a trial (world, m, wxyz): the object's frame and the palm's URDF frame."""

    object_model: ObjectModel | None
    placed: Any | None  # the HouseholdObject as placed (e.g. laid on its side), or None
    object_position_m: np.ndarray
    object_wxyz: tuple[float, float, float, float]
    palm_position_m: np.ndarray
    palm_wxyz: tuple[float, float, float, float]


def start_layout(design: GripperDesign, obj: Any | None, *, object_xy_m: Sequence[float] = (0.0, 0.0),
                 rng: np.random.Generator | None = None, approach: str = "top",
                 palm_gap_m: float | None = None) -> StartLayout:
    """The start of a trial; `rng` draws the placement jitter (None: no jitter).

    approach "top": the gripper points down over the object (laid on its side if elongated), the
    palm as low as the open fingers allow. approach "side": the object stands as the library gives
    it, the gripper lies horizontal with its fingers along world +x and its joint axes vertical,
    the palm face PALM_CLEARANCE_M short of the object at half its height (a power grasp from the
    side; the simulation raises the palm if its own frame would touch the table). `palm_gap_m`
    (side only): the palm face this far short of the object's near side instead, whether or not
    the fingers can straddle it (None: the rule above; `start_overlaps` tells a start that cannot be).
    """
    if approach not in APPROACHES:
        raise SimulationError(f"approach {approach!r} is unknown; choose one of: {', '.join(APPROACHES)}")
    if palm_gap_m is not None and (approach != "side" or not (math.isfinite(palm_gap_m) and palm_gap_m >= 0)):
        raise SimulationError(f"palm_gap_m={palm_gap_m!r} is not allowed; give a distance >= 0 m with the side "
                              f"approach (approach={approach!r})")
    finger_m = (design.knuckle_length_mm + design.proximal_length_mm + design.distal_length_mm) * 1e-3
    x0, y0 = float(object_xy_m[0]), float(object_xy_m[1])
    orientation = SIDE_WXYZ if approach == "side" else DOWN_WXYZ
    if obj is None:
        return StartLayout(None, None, np.zeros(3), (1.0, 0.0, 0.0, 0.0),
                           np.array([x0, y0, finger_m + TABLE_CLEARANCE_M]), orientation)
    placed, om = _placed_model(obj, approach)
    b = om.bounds_m()
    ext = b[1] - b[0]
    if approach == "planned":  # the planner's frame: table at z = 0, the object resting on it as given
        obj_pos = np.array([x0, y0, -float(b[0][2]) + DROP_M])
        return StartLayout(om, placed, obj_pos, (1.0, 0.0, 0.0, 0.0), obj_pos + (0.0, 0.0, finger_m), orientation)
    # the narrower footprint side goes across the fingers: world x for "top" (the joint axes lie
    # along y), world y for "side" (the fingers close along y)
    across_is_x = bool(ext[0] <= ext[1])
    yaw = 0.0 if across_is_x == (approach == "top") else math.pi / 2
    jx, jy, jyaw = ((rng.normal(0.0, 1.0, 3) * (PLACEMENT_JITTER_M, PLACEMENT_JITTER_M, YAW_JITTER_RAD))
                    if rng is not None else (0.0, 0.0, 0.0))
    centre = 0.5 * (b[0] + b[1])
    cy, sy = math.cos(yaw + float(jyaw)), math.sin(yaw + float(jyaw))
    off = (cy * centre[0] - sy * centre[1], sy * centre[0] + cy * centre[1])
    obj_pos = np.array([x0 + float(jx) - off[0], y0 + float(jy) - off[1], -float(b[0][2]) + DROP_M])
    half_yaw = (yaw + float(jyaw)) / 2
    obj_wxyz = (math.cos(half_yaw), 0.0, 0.0, math.sin(half_yaw))
    top = float(ext[2])
    rotated = abs(yaw) > 0
    width_x = float(ext[1] if rotated else ext[0])  # extent along world x once placed (before jitter)
    width_y = float(ext[0] if rotated else ext[1])
    gap_m = (design.palm_width_mm - design.link_thickness_mm) * 1e-3
    fits = (width_x if approach == "top" else width_y) <= gap_m - 2 * FINGER_GAP_MARGIN_M
    if approach == "top":
        return StartLayout(om, placed, obj_pos, obj_wxyz, np.array([x0, y0, top_palm_height_m(design, width_x, top)]),
                           orientation)
    # side: the palm face short of the object's near side (or, if it cannot straddle it, the
    # fingertips short of it)
    near_x = x0 - 0.5 * width_x
    if palm_gap_m is None:
        palm_x = near_x - PALM_CLEARANCE_M - (0.0 if fits else finger_m)
    else:
        palm_x = near_x - float(palm_gap_m)
    return StartLayout(om, placed, obj_pos, obj_wxyz, np.array([palm_x, y0, 0.5 * top]), orientation)


def _convex_overlap(a: np.ndarray, b: np.ndarray, tol: float) -> bool:
    """Whether two convex polygons (k, 2) overlap by more than `tol` (separating-axis test)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for nx, ny in np.stack([-edges[:, 1], edges[:, 0]], axis=1):
            n = np.array([nx, ny]) / max(math.hypot(nx, ny), 1e-12)
            pa, pb = a @ n, b @ n
            if pa.max() <= pb.min() + tol or pb.max() <= pa.min() + tol:
                return False
    return True


def start_overlaps(design: GripperDesign, layout: StartLayout, tol_m: float = 1e-4) -> str | None:
    """For a side start: which part of the open gripper the object's footprint overlaps ("palm",
    "finger_0_proximal", ...), or None if it starts clear. The gripper's plane is world xy (its x
    along world y, its fingers along world +x); heights are not compared (the palm is at half the
    object's height)."""
    if layout.object_model is None:
        return None
    w, _, _, z = layout.object_wxyz
    yaw = 2.0 * math.atan2(z, w)
    rot = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    model = ClosingModel.from_design(design)
    rects = link_rectangles(model, np.broadcast_to(model.path_q_rad[0], (2, 2)))  # (2, 2, 4, (x, depth)) mm
    h = model.half_thickness_mm
    parts = {"palm": np.array([[-0.5, -1e3], [0.5, -1e3], [0.5, 0.0], [-0.5, 0.0]]) * (design.palm_width_mm, 1.0)}
    for i, sx in enumerate((1.0, -1.0)):
        bx = sx * abs(model.base_x_mm)
        parts[f"finger_{i}_knuckle"] = np.array([[bx - h, 0.0], [bx + h, 0.0], [bx + h, model.knuckle_mm],
                                                 [bx - h, model.knuckle_mm]])
        for k, link in enumerate(("proximal", "distal")):
            parts[f"finger_{i}_{link}"] = rects[i, k]
    for piece in layout.object_model.pieces_m:
        xy = piece[:, :2] @ rot.T + layout.object_position_m[:2]
        pts = np.stack([xy[:, 1] - layout.palm_position_m[1], xy[:, 0] - layout.palm_position_m[0]], axis=1) * 1e3
        try:
            hull = pts[ConvexHull(pts).vertices]
        except QhullError:
            continue
        for name, poly in parts.items():
            if _convex_overlap(hull, poly, tol_m * 1e3):
                return name
    return None
