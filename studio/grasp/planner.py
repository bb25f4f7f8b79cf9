"""Object-slicing grasp planner: slices -> planar closings -> 3-D grasps with quality (mm, object frame).

A reconstruction of the paper's planner (its ref. [18], arXiv 1907.09142, "A novel object
slicing based grasp planner ...", whose full text could not be read; docs/planner.md).
What is reconstructed, step by step:

1. Slice the object along its three principal axes of inertia with parallel planes
   (`studio.grasp.slicing`, trimesh sections), keeping each slice's outline.
2. Keep the slices that fit the aperture: the outline's narrowest caliper width must pass between
   the open fingers' inner faces (palm width - link thickness, less a clearance).
3. Sample, for a kept slice, an approach direction in its plane (the gripper's +z), a palm gap
   (distance from the palm face to the outline) and a lateral offset of the outline's centre from
   the palm centre. The gripper's joint axes (y) are the slice normal.
4. Close both fingers in the plane with the design's mechanism and closing law against the
   outline (`studio.grasp.closing`, the one closing solver, which the preview also uses):
   contact points and inward normals on the outline, joint angles and their history.
5. Lift to 3-D (gripper pose `object_T_gripper`, contacts in the object frame, each at the
   out-of-plane depth of the cross-section it lies on) and reject candidates whose fingers
   overlap each other, that leave a finger without contact, whose outline enters the palm or a
   knuckle, or whose palm, knuckles or links come within TABLE_CLEARANCE_MM of the table (the
   object frame's z = 0 plane) in the open pose or anywhere along the closing. The palm (with its
   motors and flange boss) and the knuckles are the CAD parts' convex hulls
   (`studio.grasp.envelope`), the links their rectangles with rounded joint ends. Out-of-plane
   collisions of the links with the object are excluded by construction: the outline is the
   union of the cross-sections across the link width (`studio.grasp.slicing`). The palm and the
   knuckles are wider than that slab, so the whole object is also tested against their hulls in
   3-D: a candidate is rejected if any of the object's surface points (its vertices and samples
   SURFACE_SPACING_MM apart, `studio.grasp.slicing.surface_points`) lies inside them, e.g. a side
   grasp of a bottle's neck whose palm would reach over the shoulder.
6. Score each grasp with the wrench-space quality (`studio.grasp.quality`).

Not in the reconstruction: the approach motion itself (only the open and closing configurations
are checked against the table and the object), and other fingers' contact with the object's far
side out of the plane. Deterministic for a seed: candidates are drawn from
`numpy.random.default_rng((seed, crc32(object name)))` and taken in draw order.
"""

from __future__ import annotations

import zlib
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh

from studio.design import GripperDesign
from studio.errors import GraspError
from studio.grasp.closing import END_REASONS, BatchClosing, ClosingModel, close_outlines, link_rectangles
from studio.grasp.envelope import BodyEnvelope, body_envelope, points_inside_hulls, points_inside_outlines
from studio.grasp.quality import GraspQuality, evaluate_grasps
from studio.grasp.slicing import Slice, slice_mesh, surface_points
from studio.mechanisms import mechanism_name

#: Clearance between the outline and each open finger's inner face for a slice to "fit".
FIT_CLEARANCE_MM = 1.0
#: Palm gaps are drawn from [PALM_GAP_MIN_MM, PALM_GAP_MAX_RATIO * finger length].
PALM_GAP_MIN_MM = 1.0
PALM_GAP_MAX_RATIO = 1.0
#: Why a candidate grasp is rejected, in the order the planner tests it.
REJECTION_REASONS: tuple[str, ...] = (
    "does not fit the open fingers",
    "open gripper below the table",
    "object overlaps the open gripper",
    "fingers collide",
    "a finger cannot wrap (no contact)",
    "gripper dips below the table while closing",
    "palm or knuckle meets the object beyond the fingers' slab",
)
#: The gripper's lowest point must stay this far above the table: a real arm's approach leaves
#: some clearance, the printed links' rounded ends reach ~0.3 mm beyond the planner's outlines,
#: and pybullet inflates every convex hull by its 1 mm collision margin (measured: a hull 2 mm
#: above the table reports a 1.0 mm gap, a box 2.0 mm), so a grasp meant to start clear does.
TABLE_CLEARANCE_MM = 1.5
#: Candidates are drawn in batches of at least this many (and at most MAX_BATCH).
MIN_BATCH = 48
MAX_BATCH = 4096
#: Give up on an object after this many closed candidates per requested grasp (candidates that
#: pass the cheap open-pose checks: fit and table) ...
MAX_CANDIDATES_PER_GRASP = 12
#: ... or after this many drawn candidates per requested grasp (a small object on the table can
#: only be pinched from above with the palm high: most draws fail the open-pose table check).
MAX_DRAWS_PER_GRASP = 400


@dataclass(frozen=True, eq=False)
class Grasp:
    """One planned grasp: the gripper pose, contacts in the object frame, joint history, quality."""

    object_name: str
    object_T_gripper: np.ndarray  # (4, 4), mm
    slice_axis: int
    slice_offset_mm: float
    approach_rad: float
    palm_gap_mm: float
    lateral_offset_mm: float
    contact_points_mm: np.ndarray  # (k, 3) object frame
    contact_normals: np.ndarray  # (k, 3) inward (force on the object)
    contact_finger: np.ndarray  # (k,) 0 or 1
    contact_link: np.ndarray  # (k,) 0 proximal, 1 distal
    contact_along_mm: np.ndarray  # (k,) distance of the contact from the link's joint
    q_final_rad: np.ndarray  # (2 fingers, 2 joints)
    q_history_rad: np.ndarray  # (H, 2, 2)
    free_mask: np.ndarray  # (H, 2): before any link of that finger was blocked
    end_reasons: tuple[str, str]
    friction_ratio: float
    quality: GraspQuality

    @property
    def num_contacts(self) -> int:
        return len(self.contact_points_mm)

    def contact_links(self) -> set[tuple[int, str]]:
        return {(int(f), ("proximal", "distal")[int(k)]) for f, k in zip(self.contact_finger, self.contact_link,
                                                                           strict=True)}


@dataclass(frozen=True)
class _Target:
    name: str
    mesh: trimesh.Trimesh
    center_mm: np.ndarray
    max_radius_mm: float
    friction_ratio: float


def object_name(obj: Any) -> str:
    """The name grasps of `obj` carry: a library object's name, or a mesh's metadata name."""
    if isinstance(obj, trimesh.Trimesh):
        return str(obj.metadata.get("name", "mesh"))
    return str(getattr(obj, "name", type(obj).__name__))


def _target(obj: Any, design: GripperDesign, friction_ratio: float | None) -> _Target:
    if isinstance(obj, trimesh.Trimesh):
        mesh, name, com = obj, object_name(obj), np.asarray(obj.center_mass, dtype=float)
        mu = design.finger_friction_ratio
    elif hasattr(obj, "mesh") and hasattr(obj, "name"):
        mesh, name = obj.mesh, str(obj.name)
        com = np.asarray(getattr(obj, "center_of_mass_mm", mesh.center_mass), dtype=float)
        mu = float(getattr(obj, "friction_ratio", design.finger_friction_ratio))
    else:
        raise GraspError(f"cannot plan on {type(obj).__name__}: pass a trimesh.Trimesh or a HouseholdObject")
    if not mesh.is_watertight:
        raise GraspError(f"object {name!r}: the mesh is not watertight, its slices would not close")
    if friction_ratio is not None:
        mu = float(friction_ratio)
    radius = float(np.linalg.norm(mesh.vertices - com, axis=1).max())
    return _Target(name, mesh, com, radius, mu)


def aperture_mm(design: GripperDesign) -> float:
    """Widest free width between the open fingers' inner faces: between the knuckles when the open
    stops are at parallel, at the fingertips when the fingers open past it (splay)."""
    model = ClosingModel.from_design(design)
    rects = link_rectangles(model, np.broadcast_to(model.path_q_rad[0], (2, 2)))
    inner = rects[0, :, :2, 0]  # finger 0 (x < 0): its links' inner-face corners
    return max(design.palm_width_mm - design.link_thickness_mm, float(-2.0 * inner.min()))


def fitting_slices(design: GripperDesign, mesh: trimesh.Trimesh) -> list[Slice]:
    """Slices whose narrowest width passes between the open fingers and that leave room for the
    finger's width on the object (not within half a link width of the object's ends)."""
    out = []
    room = aperture_mm(design) - 2 * FIT_CLEARANCE_MM
    half_w = design.link_width_mm / 2
    for s in slice_mesh(mesh, design.link_width_mm):
        if s.offset_mm - half_w < s.extent_mm[0] or s.offset_mm + half_w > s.extent_mm[1]:
            continue
        if s.min_width_mm < room:
            out.append(s)
    return out


def plan_grasps(design: GripperDesign, obj: Any, *, num_grasps: int = 42, seed: int = 0,
                mechanism: str | None = None, friction_ratio: float | None = None,
                lateral_offset_ratio: float = 1.0, rejections: Counter[str] | None = None) -> list[Grasp]:
    """Plan up to `num_grasps` feasible grasps of one object (fewer if the object allows fewer).

    Args:
        design: the gripper design (its links, mechanism, motor and friction).
        obj: a `HouseholdObject` (name, mesh, centre of mass, friction against PLA) or a bare
            watertight `trimesh.Trimesh` in mm, z up, resting on z = 0 (μ = the design's finger
            friction, centre = the mesh's centre of mass).
        num_grasps: grasps wanted.
        seed: candidate sampling seed; the same seed gives the same grasps.
        mechanism: override the design's mechanism.
        friction_ratio: override the contact friction μ.
        lateral_offset_ratio: how far off centre the outline may sit, as a fraction of the room left
            between the open fingers (0: always centred between them).
        rejections: if given, the rejected candidates are counted into it by reason (see
            `REJECTION_REASONS`).

    Returns:
        Feasible grasps in candidate-draw order, each with its quality.
    """
    mechanism = mechanism_name(design, mechanism)
    if num_grasps < 0:
        raise GraspError(f"num_grasps={num_grasps} must be >= 0")
    if not 0.0 <= lateral_offset_ratio <= 1.0:
        raise GraspError(f"lateral_offset_ratio={lateral_offset_ratio} must be within 0 to 1")
    target = _target(obj, design, friction_ratio)
    slices = fitting_slices(design, target.mesh)
    if not slices or num_grasps == 0:
        return []
    angles = _fitting_angles(slices, aperture_mm(design) - 2 * FIT_CLEARANCE_MM)
    slices = [sl for sl, a in zip(slices, angles, strict=True) if len(a)]
    angles = [a for a in angles if len(a)]
    if not slices:
        return []
    rng = np.random.default_rng((int(seed), zlib.crc32(target.name.encode())))
    finger_len = design.knuckle_length_mm + design.proximal_length_mm + design.distal_length_mm
    out: list[Grasp] = []
    closed = drawn = 0
    close_budget = MAX_CANDIDATES_PER_GRASP * max(num_grasps, 1)
    draw_budget = MAX_DRAWS_PER_GRASP * max(num_grasps, 1)
    while len(out) < num_grasps and closed < close_budget and drawn < draw_budget:
        # draw enough that about twice the missing grasps reach the closing, at the pass rate so far
        rate = max(closed / drawn, 0.01) if drawn else 1.0
        batch = int(np.clip(2 * (num_grasps - len(out)) / rate, MIN_BATCH, MAX_BATCH))
        cands = _draw(rng, angles, batch, finger_len)
        cands[:, 3] *= lateral_offset_ratio
        drawn += batch
        grasps, n_closed = _evaluate(design, target, slices, cands, mechanism, num_grasps - len(out), rejections)
        closed += n_closed
        out.extend(grasps)
    return out[:num_grasps]


#: Approach-angle bins per slice in which the outline's width across the gripper is tested.
NUM_ANGLE_BINS = 180


def _fitting_angles(slices: list[Slice], room: float) -> list[np.ndarray]:
    """Per slice, the approach-angle bin centres at which the outline passes between the fingers."""
    theta = (np.arange(NUM_ANGLE_BINS) + 0.5) * 2 * np.pi / NUM_ANGLE_BINS
    x_dirs = np.stack([-np.sin(theta), np.cos(theta)], axis=1)
    return [theta[s.width_mm(x_dirs) < room] for s in slices]


def _draw(rng: np.random.Generator, angles: list[np.ndarray], n: int, finger_len: float) -> np.ndarray:
    """Candidates (n, 4): slice index, approach angle, palm gap, lateral offset fraction.

    The slice is uniform over the fitting slices, the approach angle uniform within the angle bins
    where that slice fits, the palm gap uniform in [PALM_GAP_MIN_MM, PALM_GAP_MAX_RATIO x finger
    length] (up to the whole finger: an object lower than the palm is wide can only be reached
    from above with the palm high and pinched by the fingertips) and the lateral offset uniform
    over the room left between the open fingers.
    """
    idx = rng.integers(0, len(angles), n)
    pick = rng.random(n)
    jitter = rng.uniform(-0.5, 0.5, n) * 2 * np.pi / NUM_ANGLE_BINS
    theta = np.array([angles[i][int(p * len(angles[i]))] for i, p in zip(idx, pick, strict=True)]) + jitter
    gap = rng.uniform(PALM_GAP_MIN_MM, max(PALM_GAP_MIN_MM + 1.0, PALM_GAP_MAX_RATIO * finger_len), n)
    lateral = rng.uniform(-1.0, 1.0, n)
    return np.stack([idx, theta, gap, lateral], axis=1)


def _frames(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gripper x and z axes in slice coordinates for approach angles theta (…, 2 each)."""
    z = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    x = np.stack([-np.sin(theta), np.cos(theta)], axis=-1)
    return x, z


def _outline_extents(slices: list[Slice], cands: np.ndarray, xg: np.ndarray,
                     zg: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per candidate, its slice outline's width and middle along the closing direction xg, and its
    lowest point along the approach zg (mm)."""
    n = len(cands)
    width = np.empty(n)
    mid_x = np.empty(n)
    min_z = np.empty(n)
    for si in np.unique(cands[:, 0]).astype(int):  # per slice, all its candidates at once
        sel = np.flatnonzero(cands[:, 0] == si)
        hull = slices[si].hull_mm
        xs = hull @ xg[sel].T  # (H, k)
        width[sel] = xs.max(axis=0) - xs.min(axis=0)
        mid_x[sel] = 0.5 * (xs.max(axis=0) + xs.min(axis=0))
        min_z[sel] = (hull @ zg[sel].T).min(axis=0)
    return width, mid_x, min_z


def _evaluate(design: GripperDesign, target: _Target, slices: list[Slice], cands: np.ndarray,
              mechanism: str | None, wanted: int,
              rejections: Counter[str] | None = None) -> tuple[list[Grasp], int]:
    """The feasible grasps among candidates (at most `wanted`), and how many candidates were closed."""
    room = aperture_mm(design) - 2 * FIT_CLEARANCE_MM
    body = body_envelope(design)
    model = ClosingModel.from_design(design, mechanism)
    open_links = link_outline_points(model, np.broadcast_to(model.path_q_rad[0], (2, 2)))  # on the open stops
    theta, gap, lat = cands[:, 1], cands[:, 2], cands[:, 3]
    xg, zg = _frames(theta)
    width, mid_x, min_z = _outline_extents(slices, cands, xg, zg)
    offset = lat * np.maximum(room - width, 0.0) / 2  # outline centre from the palm centre, still fitting
    origins = (mid_x - offset)[:, None] * xg + (min_z - gap)[:, None] * zg
    poses = _poses(slices, cands[:, 0].astype(int), theta, origins)
    fits = width < room
    clear = np.minimum(_lowest_z_points(poses, body.points_mm), _lowest_z(design, poses, open_links))
    keep = fits & (clear >= TABLE_CLEARANCE_MM)  # the open gripper clears the table
    kept = np.flatnonzero(keep)
    if rejections is not None:
        rejections[REJECTION_REASONS[0]] += int((~fits).sum())
        rejections[REJECTION_REASONS[1]] += int((fits & ~keep).sum())
    if not len(kept):
        return [], 0
    pts_list, nrm_list, seg_list = [], [], []
    for j, k in enumerate(kept.tolist()):
        sl = slices[int(cands[k, 0])]
        rel = sl.points_mm - origins[k]
        pts_list.append(np.stack([rel @ xg[k], rel @ zg[k]], axis=1))
        nrm_list.append(np.stack([sl.normals @ xg[k], sl.normals @ zg[k]], axis=1))
        seg_list.append(np.full(len(rel), j))
    points, segments = np.concatenate(pts_list), np.concatenate(seg_list)
    res = close_outlines(design, points, np.concatenate(nrm_list), segments, len(kept), mechanism=mechanism)
    # the outline must also clear the palm and the knuckles (their x-z outlines, conservative in y)
    body_hit = np.zeros(len(kept), dtype=bool)
    body_hit[segments[points_inside_outlines(points, body.outlines_xz_mm)]] = True
    overlap = np.asarray(res.initial_overlap) | body_hit
    touches = np.asarray(res.contact_mask.any(axis=2))
    ok = ~overlap & ~res.fingers_collide & touches.all(axis=1)
    idx = np.flatnonzero(ok)
    clear_before = len(idx)
    if len(idx):
        links = link_outline_points(model, res.q_history_rad[idx]).reshape(len(idx), -1, 2)
        idx = idx[_lowest_z(design, poses[kept[idx]], links) >= TABLE_CLEARANCE_MM]
    clear_table = len(idx)
    idx, meets_object = _clear_of_object(body, poses[kept[idx]], target.mesh, idx, wanted)
    if rejections is not None:
        collide = ~overlap & np.asarray(res.fingers_collide)
        rejections[REJECTION_REASONS[2]] += int(overlap.sum())
        rejections[REJECTION_REASONS[3]] += int(collide.sum())
        rejections[REJECTION_REASONS[4]] += int((~overlap & ~collide & ~touches.all(axis=1)).sum())
        rejections[REJECTION_REASONS[5]] += clear_before - clear_table
        rejections[REJECTION_REASONS[6]] += meets_object
    chosen: list[int] = idx.tolist()
    lifted = [_lift(slices[int(cands[kept[j], 0])], poses[kept[j]], origins[kept[j]], xg[kept[j]], zg[kept[j]],
                    res, j) for j in chosen]
    quality = evaluate_grasps([(p3, n3) for p3, n3, *_ in lifted], target.friction_ratio, target.center_mm,
                              target.max_radius_mm)
    grasps = []
    for i, (j, (p3, n3, fingers, links_)) in enumerate(zip(chosen, lifted, strict=True)):
        c = int(kept[j])
        sl = slices[int(cands[c, 0])]
        grasps.append(Grasp(
            object_name=target.name, object_T_gripper=poses[c], slice_axis=sl.axis_index,
            slice_offset_mm=sl.offset_mm, approach_rad=float(theta[c]), palm_gap_mm=float(gap[c]),
            lateral_offset_mm=float(offset[c]), contact_points_mm=p3, contact_normals=n3,
            contact_finger=fingers.astype(np.int64), contact_link=links_.astype(np.int64),
            contact_along_mm=res.contact_along_mm[j][fingers, links_], q_final_rad=res.q_final_rad[j],
            q_history_rad=res.q_history_rad[j], free_mask=res.free_mask[j],
            end_reasons=(END_REASONS[res.end_code[j, 0]], END_REASONS[res.end_code[j, 1]]),
            friction_ratio=target.friction_ratio, quality=quality[i],
        ))
    return grasps, len(kept)


#: Gripper poses whose palm and knuckles are tested against the object's surface points at once.
_BODY_CHUNK = 32


def _body_meets_object(body: BodyEnvelope, poses: np.ndarray, points: np.ndarray,
                       hull_points: np.ndarray) -> np.ndarray:
    """Whether any object surface point (N, 3) lies inside the palm or a knuckle, per gripper pose
    object_T_gripper (C, 4, 4).

    A pose is cleared at once when the object's convex hull (its vertices `hull_points`) is
    separated from each part's bounding box along one of the gripper's axes; otherwise the points
    are moved into the gripper frame, one axis at a time, and those inside a part's bounding box
    are tested against that part's facet planes.
    """
    R, t = poses[:, :3, :3], poses[:, :3, 3]
    offset = np.einsum("cj,cjk->ck", t, R)  # so that local = points @ R - offset = R^T (p - t)
    hull_local = np.matmul(hull_points[None], R) - offset[:, None, :]  # (C, V, 3)
    o_lo, o_hi = hull_local.min(axis=1), hull_local.max(axis=1)
    hit = np.zeros(len(poses), dtype=bool)
    for hull, planes in zip(body.hulls_mm, body.planes_mm, strict=True):
        lo, hi = hull.min(axis=0), hull.max(axis=0)
        near = np.flatnonzero(((o_hi > lo) & (o_lo < hi)).all(axis=1) & ~hit)
        if not len(near):
            continue
        centre, half = (lo + hi) / 2, (hi - lo) / 2
        inside_box = np.ones((len(points), len(near)), dtype=bool)
        for k in (2, 0, 1):  # one coordinate at a time keeps the arrays (N, C) and contiguous
            inside_box &= np.abs(points @ R[near, :, k].T - (offset[near, k] + centre[k])) < half[k]
        n, c = np.nonzero(inside_box)
        if len(n):
            local = np.einsum("nj,njk->nk", points[n], R[near[c]]) - offset[near[c]]
            hit[near[c[points_inside_hulls(local, (planes,))]]] = True
    return hit


def _clear_of_object(body: BodyEnvelope, poses: np.ndarray, mesh: trimesh.Trimesh, idx: np.ndarray,
                     wanted: int) -> tuple[np.ndarray, int]:
    """The first `wanted` of the candidates `idx` (poses (len(idx), 4, 4)) whose palm and knuckles
    clear the object in 3-D, and how many were rejected; tested in draw order a chunk at a time
    until enough are found (the rest, like any candidate past `wanted`, are neither kept nor
    counted as rejected)."""
    points = surface_points(mesh)
    hull_points = np.asarray(mesh.convex_hull.vertices, dtype=float)
    out: list[np.ndarray] = []
    found = rejected = 0
    for start in range(0, len(idx), _BODY_CHUNK):
        if found >= wanted:
            break
        ok = ~_body_meets_object(body, poses[start:start + _BODY_CHUNK], points, hull_points)
        out.append(idx[start:start + _BODY_CHUNK][ok])
        found += int(ok.sum())
        rejected += int((~ok).sum())
    kept = np.concatenate(out) if out else idx[:0]
    return kept[:wanted], rejected


def _poses(slices: list[Slice], idx: np.ndarray, theta: np.ndarray, origins: np.ndarray) -> np.ndarray:
    """object_T_gripper (C, 4, 4): gripper z = approach in the slice plane, y = slice normal,
    origin = palm centre."""
    to_3d = np.stack([slices[i].to_3d for i in range(len(slices))])[idx]
    u, v, y = to_3d[:, :3, 0], to_3d[:, :3, 1], to_3d[:, :3, 2]
    z = np.cos(theta)[:, None] * u + np.sin(theta)[:, None] * v
    x = np.stack([y[:, 1] * z[:, 2] - y[:, 2] * z[:, 1], y[:, 2] * z[:, 0] - y[:, 0] * z[:, 2],
                  y[:, 0] * z[:, 1] - y[:, 1] * z[:, 0]], axis=1)
    T = np.zeros((len(idx), 4, 4))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2] = x, y, z
    T[:, :3, 3] = to_3d[:, :3, 3] + origins[:, :1] * u + origins[:, 1:] * v
    T[:, 3, 3] = 1.0
    return T


#: Points on each printed link's rounded end around its joint (radius: half the link thickness).
_JOINT_ROUND_POINTS = 12


def link_outline_points(model: ClosingModel, q: np.ndarray) -> np.ndarray:
    """Points (…, K, 2) in the gripper x-z plane bounding both fingers' links at joint angles q (…, 2, 2):
    each link's rectangle corners and points on the rounded end it has around its joint."""
    rects = link_rectangles(model, q)  # (…, 2, 2, 4, 2)
    joints = 0.5 * (rects[..., 0, :] + rects[..., 3, :])  # (…, 2, 2, 2): each link's own joint
    a = np.linspace(0.0, 2 * np.pi, _JOINT_ROUND_POINTS, endpoint=False)
    ring = model.half_thickness_mm * np.stack([np.cos(a), np.sin(a)], axis=1)  # (R, 2)
    round_ends = joints[..., None, :] + ring  # (…, 2, 2, R, 2)
    pts = np.concatenate([rects, round_ends], axis=-2)
    return pts.reshape(pts.shape[:-4] + (-1, 2))


def _lowest_z_points(poses: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Lowest object-frame z per pose (C, 4, 4) of gripper-frame 3-D points (P, 3)."""
    z_row = poses[:, 2]
    return (points @ z_row[:, :3].T).min(axis=0) + z_row[:, 3]


def _lowest_z(design: GripperDesign, poses: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Lowest object-frame z per pose (C, 4, 4) of gripper-plane points (C, K, 2) or (K, 2) of the
    links, extruded ± half the link width along the gripper's y."""
    z_row = poses[:, 2]
    corners = np.broadcast_to(corners, (len(poses),) + corners.shape[-2:])
    base = z_row[:, 3, None] + z_row[:, 0, None] * corners[..., 0] + z_row[:, 2, None] * corners[..., 1]
    return base.min(axis=1) - np.abs(z_row[:, 1]) * design.link_width_mm / 2


def _lift(s: Slice, pose: np.ndarray, origin: np.ndarray, xg: np.ndarray, zg: np.ndarray, res: BatchClosing,
          j: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Contacts of closing j in the object frame: points (k, 3) at the depth of the cross-section
    they lie on, unit normals (k, 3), and their finger and link indices."""
    R, t = pose[:3, :3], pose[:3, 3]
    fingers, links = np.nonzero(res.contact_mask[j])
    p2 = res.contact_point_mm[j][fingers, links]
    n2 = res.contact_normal[j][fingers, links]
    in_slice = origin + p2[:, :1] * xg + p2[:, 1:] * zg
    nearest = np.argmin(np.linalg.norm(s.points_mm[None, :, :] - in_slice[:, None, :], axis=2), axis=1)
    depth = s.depth_mm[nearest]
    p3 = t + p2[:, :1] * R[:, 0] + depth[:, None] * R[:, 1] + p2[:, 1:] * R[:, 2]
    n3 = n2[:, :1] * R[:, 0] + n2[:, 1:] * R[:, 2]
    n3 = n3 / np.linalg.norm(n3, axis=1, keepdims=True)
    return p3, n3, fingers, links
