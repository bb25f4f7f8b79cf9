"""One function per printed part, each a manifold3d solid in mm in its own print frame (flat face down).

Parts are modelled in their kinematic (link) frame (see `cad.layout`) and carry `link_T_print`, the
pose of the print frame in that link frame. `build_parts` caches every part by the design fields it
reads (`PART_FIELDS`) and the resolution, so moving one slider rebuilds only what it touches.
Finger 1 reuses finger 0's parts turned 180° about z; palm features are built once per finger and
turned with it, so the palm has the same symmetry.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from manifold3d import JoinType, OpType

from cad import layout as geo
from cad.part_record import Part as Part
from cad.part_record import PartWire as PartWire
from cad.primitive import (
    CrossSection,
    Manifold,
    apply,
    box,
    capsule,
    chamfer_rect,
    check_resolution,
    checked,
    coaxial,
    coaxial_y,
    cylinder_y,
    cylinder_z,
    disk,
    extrude_xy,
    extrude_xz,
    extrude_yz,
    polygon,
    rect,
    rot_x,
    rot_y,
    rot_z,
    round_concave,
    round_convex,
    segments,
    stroke,
    subtract,
    to_trimesh,
    translation,
    union,
)
from studio.cache import BoundedCache
from studio.design import GripperDesign
from studio.errors import GeometryError

PART_NAMES: tuple[str, ...] = ("palm", "knuckle", "proximal", "distal", "carriage", "spool")

#: Every design field each part's geometry reads (the cache key of that part).
PART_FIELDS: dict[str, tuple[str, ...]] = {
    "knuckle": tuple(dict.fromkeys(geo.DRIVE_FIELDS + geo.SPRING_FIELDS["proximal"] + ("proximal_open_stop_deg",))),
    "proximal": tuple(dict.fromkeys(
        geo.JOINT_FIELDS + geo.SPRING_FIELDS["proximal"] + geo.SPRING_FIELDS["distal"]
        + ("proximal_length_mm", "proximal_pulley_radius_mm", "distal_pulley_radius_mm",
           "proximal_joint_limit_deg", "coupled_pass_radius_mm", "proximal_open_stop_deg", "distal_open_stop_deg"))),
    "distal": tuple(dict.fromkeys(
        geo.JOINT_FIELDS + geo.SPRING_FIELDS["distal"]
        + ("distal_length_mm", "distal_pulley_radius_mm", "distal_joint_limit_deg", "distal_open_stop_deg"))),
    "carriage": geo.CARRIAGE_FIELDS,
    "spool": ("spool_radius_mm", "motor_shaft_diameter_mm", "tendon_diameter_mm", "print_clearance_mm",
              "min_wall_mm"),
    "palm": geo.PALM_FIELDS,
}


# ---------------------------------------------------------------- shared link pieces


def _link_frame_to_print(thickness: float) -> np.ndarray:
    """Finger links print on their dorsal face: link x (palmar) points up, dorsal face at z = 0."""
    print_T_link = translation(0.0, 0.0, thickness / 2) @ rot_y(-math.pi / 2)
    return np.linalg.inv(print_T_link)


def _cylinder_x(cy: float, cz: float, radius: float, x0: float, x1: float, res: str) -> Manifold:
    return apply(cylinder_z(0.0, 0.0, radius, x0, x1, res), translation(0.0, cy, cz) @ rot_y(math.pi / 2))


def _fork_profile_yz(j: geo.JointLayout, top_z: float, joint_z: float, res: str) -> CrossSection:
    """The y-z outline of a part whose tip is a fork around the joint at `joint_z` (full width below)."""
    fillet = min(1.5, 0.35 * (j.gap_y1 - j.gap_y0))
    slot = rect(j.gap_y0, joint_z - j.slot_depth, j.gap_y1, top_z + 5.0)
    return rect(-j.width / 2, -1.0, j.width / 2, top_z + 1.0) - round_convex(slot, fillet, res)


def _tongue_profile_yz(j: geo.JointLayout, top_z: float, res: str, fork_joint_z: float | None) -> CrossSection:
    """The y-z outline of a link: tongue at the base, full width from `body_start`, optional tip fork."""
    tongue = rect(j.tongue_y0, -j.boss_r - 1.0, j.tongue_y1, j.body_start + 0.5)
    body = rect(-j.width / 2, j.body_start, j.width / 2, top_z + 1.0)
    shape = round_concave(tongue + body, min(0.6, 0.5 * j.cheek_a), res)
    if fork_joint_z is not None:
        fillet = min(1.5, 0.35 * (j.gap_y1 - j.gap_y0))
        slot = rect(j.gap_y0, fork_joint_z - j.slot_depth, j.gap_y1, top_z + 5.0)
        shape = shape - round_convex(slot, fillet, res)
    return shape


def _fork_end_xz(j: geo.JointLayout, joint_z: float, open_deg: float, res: str) -> CrossSection:
    """Round cheek ends around the tip joint plus the dorsal open stop the child's body rests on.

    The stop lug is turned about the joint by the open stop angle, so the child's body face lies on
    it at q = open_deg (a negative open stop turns it dorsally: the child opens past parallel).
    """
    r = j.boss_r
    stop = rect(-r, 0.0, -r + j.thickness / 4, j.body_start - j.stop_gap)
    # sketch X = link x, Y = link z; a joint turn q about +y is a turn of -q in the sketch plane
    return disk(0.0, joint_z, r, res) + stop.rotate(-open_deg).translate((0.0, joint_z))


def _lug_reach(j: geo.JointLayout, open_deg: float) -> float:
    """How far a stop lug turned by a (negative) open stop reaches beyond the dorsal face [mm]."""
    return j.body_start * math.sin(math.radians(max(-open_deg, 0.0)))


def _tongue_cutters(d: GripperDesign, j: geo.JointLayout, joint: str, pulley_r: float, limit_deg: float,
                    res: str) -> list[Manifold]:
    """Bore, magnet pocket, spring seat and leg slot, and the anchored tendon groove of a tongue."""
    seat_r, seat_depth = geo.spring_seat(d, joint)
    spring = geo.torsion_spring(d, joint)
    open_deg = getattr(d, f"{joint}_open_stop_deg")
    y0, y1 = j.tongue_y0, j.tongue_y1
    cut = [coaxial_y(0.0, 0.0, [(j.bore_r, y0 - 0.5, y0 + j.pin_depth), (seat_r, y0 - 0.5, y0 + seat_depth),
                                (j.magnet_r, y1 - j.magnet_depth, y1 + 0.5)], res)]
    # the spring's tongue leg: relaxed when the slot pair is 180° apart, i.e. at q = open - preload
    # (the preload is the spring's twist on the open stop)
    a_t = math.radians(90.0 - spring.preload_deg + open_deg)
    u = (math.cos(a_t), math.sin(a_t))
    # leg slots run out from the axis through the bore, so they never graze the bore's wall
    leg = stroke([(0.0, 0.0), (u[0] * (seat_r + spring.leg_length_mm), u[1] * (seat_r + spring.leg_length_mm))],
                 spring.wire_mm / 2 + j.clearance, res)
    ys = y0 + seat_depth
    cut.append(extrude_xz(leg, ys - spring.wire_mm - j.clearance, ys + 0.2))
    cut.extend(_groove(j, pulley_r, limit_deg, res, open_deg))
    return cut


def _fan(origin_fn: Callable[[float], tuple[float, float]], limit_rad: float, reach: float,
         radius: float, res: str, open_rad: float = 0.0) -> list[np.ndarray]:
    """Skeleton of the region swept by a tendon leaving the link along (sin q, -cos q) from
    origin_fn(q), q in [open, limit]: the quads between consecutive tangent lines (offset later)."""
    qs = np.linspace(open_rad, limit_rad, _arc_steps(limit_rad - open_rad, radius, res))
    quads = []
    for qa, qb in zip(qs[:-1], qs[1:], strict=True):
        (ax, az), (bx, bz) = origin_fn(float(qa)), origin_fn(float(qb))
        quads.append(np.array([(ax, az), (ax + reach * math.sin(qa), az - reach * math.cos(qa)),
                               (bx + reach * math.sin(qb), bz - reach * math.cos(qb)), (bx, bz)]))
    return quads


#: Half width of the skeleton bands that are offset into tendon paths [mm].
_SKELETON_MM = 0.01


def _band(points: list[tuple[float, float]]) -> list[np.ndarray]:
    """Thin quads along a polyline (the skeleton of a tendon path)."""
    out = []
    for (ax, az), (bx, bz) in zip(points[:-1], points[1:], strict=True):
        t = np.array([bx - ax, bz - az])
        n = np.array([-t[1], t[0]]) / max(float(np.hypot(*t)), 1e-12) * _SKELETON_MM
        a, b = np.array([ax, az]), np.array([bx, bz])
        out.append(np.array([a - n, b - n, b + n, a + n]))
    return out


def _tendon_path(skeleton: list[np.ndarray], half: float, res: str) -> CrossSection:
    """One round offset of a tendon path's skeleton: a single, self-consistent outline (no coincident
    arcs from separately built circles, which would not survive an STL round trip)."""
    sections = [polygon(q) for q in skeleton]
    merged = CrossSection.batch_boolean(sections, OpType.Add) if len(sections) > 1 else sections[0]
    return merged.offset(half - _SKELETON_MM, JoinType.Round, 2.0, segments(half, res))


#: Largest inward sag [mm] of the polygonal groove bottom below its true circle, per resolution: the
#: tendon seats on it in a printed part; the view-only "live" parts take a coarser one (a live
#: proximal then takes about 0.75 of the CPU it takes with the fine one).
GROOVE_SAG_MM: dict[str, float] = {"print": 0.05, "draft": 0.05, "live": 0.3}


def _arc_steps(angle_rad: float, radius: float, res: str) -> int:
    """Points along an arc of `radius` so that its chords sag at most GROOVE_SAG_MM[res]."""
    step = 2 * math.acos(max(0.0, 1.0 - GROOVE_SAG_MM[res] / max(radius, 1e-3)))
    return max(2, int(math.ceil(angle_rad / step)) + 1)


def _groove(j: geo.JointLayout, r: float, limit_deg: float, res: str, open_deg: float = 0.0) -> list[Manifold]:
    """Tendon groove of pulley radius r: wrap arc, exit fan, anchor cross hole and knot pocket.

    The groove is centred at r + clearance with half width d/2 + clearance, so its bottom lies at
    r - d/2 and a seated tendon's centre line runs at the pulley radius r.
    """
    a = j.groove_half
    rc = r + j.clearance
    theta_a = geo.anchor_angle_rad(limit_deg)
    limit = math.radians(limit_deg)
    lo = math.radians(min(open_deg, 0.0))
    # the wrap arc shares the fan's angle grid so their polygonal floors coincide
    step = (limit - lo) / (_arc_steps(limit - lo, rc, res) - 1)
    # the wrap arc starts 30° below parallel (at least 10° below the open stop), on the fan's grid
    start = min(math.radians(-30.0), lo - math.radians(10.0))
    ks = range(-int(math.ceil((lo - start) / step - 1e-9)), int(math.ceil((theta_a - lo) / step)) + 1)
    arc = [(rc * math.cos(lo + k * step), rc * math.sin(lo + k * step)) for k in ks]
    reach = j.thickness + 2.0
    fan = _fan(lambda q: (rc * math.cos(q), rc * math.sin(q)), limit, reach, rc, res, lo)
    anchor = arc[-1]
    sketch = _tendon_path(fan + _band(arc) + _band([anchor, (-j.boss_r - 1.0, anchor[1])]), a, res)
    knot_r = 1.5 * j.tendon + j.clearance
    return [
        extrude_xz(sketch, j.groove_y - a, j.groove_y + a),
        _cylinder_x(j.groove_y, anchor[1], knot_r, -j.boss_r - 1.0, -j.boss_r + 1.5, res),
    ]


def _fork_cutters(d: GripperDesign, j: geo.JointLayout, joint_z: float, child_joint: str, res: str) -> list[Manifold]:
    """Press bore in cheek A, the child's spring-leg slot in cheek A, the hall PCB slot in cheek B."""
    seat_r, _ = geo.spring_seat(d, child_joint)
    spring = geo.torsion_spring(d, child_joint)
    leg = stroke([(0.0, joint_z), (0.0, joint_z - (seat_r + spring.leg_length_mm))],
                 spring.wire_mm / 2 + j.clearance, res)
    s = j.pcb_side
    return [
        cylinder_y(0.0, joint_z, j.press_r, -j.width / 2 - 0.5, j.gap_y0 + j.clearance / 2, res),
        extrude_xz(leg, j.gap_y0 - spring.wire_mm - j.clearance, j.gap_y0 + j.clearance / 2),
        box(-s / 2, j.width / 2 - j.pcb_depth, joint_z - s / 2, s / 2, j.width / 2 + 0.5, joint_z + j.boss_r + 1.0),
    ]


def _finish(name: str, solid: Manifold, link_T_print: np.ndarray, res: str, dims: dict[str, Any]) -> Part:
    print_T_link = np.linalg.inv(link_T_print)
    solid = checked(apply(solid, print_T_link), name)
    mesh = to_trimesh(solid)
    return Part(name=name, mesh=mesh, volume_mm3=float(solid.volume()), genus=int(solid.genus()),
                resolution=res, link_T_print=link_T_print, dims=dims, solid=solid)


def spool_size(d: GripperDesign) -> tuple[float, float, float]:
    """(flange radius, drum width, flange thickness) of the spool [mm]."""
    return d.spool_radius_mm + max(1.5, 2 * d.tendon_diameter_mm), max(6.0, 5 * d.tendon_diameter_mm), max(
        1.2, d.min_wall_mm)


_POSES: BoundedCache[tuple[Any, ...], np.ndarray] = BoundedCache(96)


def link_T_print(design: GripperDesign, name: str) -> np.ndarray:
    """Pose of a part's print frame in its link frame, from the design alone (no geometry built).

    Cached by the fields the part reads (PART_FIELDS, as the part is): a slider that moves one link
    re-poses every part many times a second. The array is read-only.
    """
    if name not in PART_FIELDS:
        raise GeometryError(f"unknown part {name!r}; parts: {', '.join(PART_NAMES)}")

    def make() -> np.ndarray:
        pose = _link_T_print(design, name)
        pose.setflags(write=False)
        return pose

    return _POSES.get_or_make((name, design.values(PART_FIELDS[name])), make)


def _link_T_print(design: GripperDesign, name: str) -> np.ndarray:
    if name == "palm":
        pl = geo.palm_layout(design)
        return translation(0.0, 0.0, -pl.depth - pl.boss_t)
    if name == "knuckle":
        return np.eye(4)
    if name in ("proximal", "distal"):
        return _link_frame_to_print(design.link_thickness_mm)
    if name == "carriage":
        return translation(0.0, 0.0, -geo.carriage_spec(design).below)
    if name == "spool":
        _, sw, ft = spool_size(design)
        return rot_x(-math.pi / 2) @ translation(0.0, 0.0, -(2 * ft + sw) / 2)
    raise GeometryError(f"unknown part {name!r}; parts: {', '.join(PART_NAMES)}")


# ---------------------------------------------------------------- the parts


def build_knuckle(d: GripperDesign, resolution: str = "draft") -> Part:
    """Knuckle: foot bolted to the palm, carriage channel, tendon channels, fork of the proximal joint."""
    res = check_resolution(resolution)
    j = geo.joint_layout(d)
    dr = geo.drive(d)
    K, r = d.knuckle_length_mm, j.boss_r
    ext, foot_t, screws = geo.knuckle_foot(d)
    side = rect(-r, 0.5, r, K) + _fork_end_xz(j, K, d.proximal_open_stop_deg, res)
    body = extrude_xz(side, -j.width / 2 - 1.0, j.width / 2 + 1.0) ^ extrude_yz(
        _fork_profile_yz(j, K + j.body_start, K, res), -r - 1.0 - _lug_reach(j, d.proximal_open_stop_deg), r + 1.0)
    foot_outline = chamfer_rect(-r - 1.5, -j.width / 2 - ext, r + 1.5, j.width / 2 + ext, 1.5)
    for sx, sy in screws:
        foot_outline = foot_outline - disk(sx, sy, geo.KNUCKLE_SCREW_HOLE_MM / 2, res)
    foot = extrude_xy(foot_outline, 0.0, foot_t)
    solid = union([body, foot])
    x0, y0, _, x1, y1, z1 = dr.channel
    od = dr.bearing[2]
    r_pass = geo.pass_radius_mm(d)
    a = j.groove_half
    z_in = z1 - 0.5
    z_out = dr.fork_bottom_z + 0.5
    cut = [
        box(x0, y0, -1.0, x1, y1, z1),
        capsule((dr.carriage_x + od / 2, j.groove_y, z_in), (d.proximal_pulley_radius_mm, j.groove_y, z_out), a, res),
        capsule((dr.carriage_x - od / 2, j.pass_y, z_in), (r_pass, j.pass_y, z_out), a, res),
        *_fork_cutters(d, j, K, "proximal", res),
    ]
    dims = {"press_bore_r": j.press_r, "fork_gap_mm": j.gap_y1 - j.gap_y0, "channel": dr.channel,
            "joint_z": K}
    return _finish("knuckle", subtract(solid, cut), link_T_print(d, "knuckle"), res, dims)


def build_proximal(d: GripperDesign, resolution: str = "draft") -> Part:
    """Proximal phalanx: tongue with pulley r1 on the proximal joint, channel for branch 2, distal fork."""
    res = check_resolution(resolution)
    j = geo.joint_layout(d)
    L1, r = d.proximal_length_mm, j.boss_r
    side = disk(0.0, 0.0, r, res) + rect(-r, 0.0, r, L1) + _fork_end_xz(j, L1, d.distal_open_stop_deg, res)
    body = extrude_xz(side, -j.width / 2 - 1.0, j.width / 2 + 1.0) ^ extrude_yz(
        _tongue_profile_yz(j, L1 + j.body_start, res, L1), -r - 1.0 - _lug_reach(j, d.distal_open_stop_deg), r + 1.0)
    r1, r2 = d.proximal_pulley_radius_mm, d.distal_pulley_radius_mm
    r_pass = geo.pass_radius_mm(d)
    a = j.groove_half
    limit = math.radians(d.proximal_joint_limit_deg)
    fan = _fan(lambda q: (r_pass, 0.0), limit, j.thickness + 2.0, r_pass, res, math.radians(d.proximal_open_stop_deg))
    branch2 = _tendon_path(fan + _band([(r_pass, 0.0), (r2, L1)]), a, res)
    cut = [
        *_tongue_cutters(d, j, "proximal", r1, d.proximal_joint_limit_deg, res),
        extrude_xz(branch2, j.pass_y - a, j.pass_y + a),
        *_fork_cutters(d, j, L1, "distal", res),
    ]
    dims = {"bore_r": j.bore_r, "press_bore_r": j.press_r, "pulley_r": r1, "pass_r": r_pass,
            "groove_y": j.groove_y, "pass_y": j.pass_y, "joint_z": L1}
    return _finish("proximal", subtract(body, cut), link_T_print(d, "proximal"), res, dims)


def build_distal(d: GripperDesign, resolution: str = "draft") -> Part:
    """Distal phalanx: tongue with pulley r2 (branch 2 anchored in its groove) and a rounded fingertip."""
    res = check_resolution(resolution)
    j = geo.joint_layout(d)
    L2, r = d.distal_length_mm, j.boss_r
    tip_r = min(0.8 * r, 6.0)
    side = round_convex(disk(0.0, 0.0, r, res) + rect(-r, 0.0, r, L2), tip_r, res)
    body = extrude_xz(side, -j.width / 2 - 1.0, j.width / 2 + 1.0) ^ extrude_yz(
        _tongue_profile_yz(j, L2, res, None), -r - 1.0, r + 1.0)
    groove_j = _with_groove_y(j, j.pass_y)
    cut = _tongue_cutters(d, groove_j, "distal", d.distal_pulley_radius_mm, d.distal_joint_limit_deg, res)
    dims = {"bore_r": j.bore_r, "pulley_r": d.distal_pulley_radius_mm, "groove_y": j.pass_y, "tip_z": L2}
    return _finish("distal", subtract(body, cut), link_T_print(d, "distal"), res, dims)


def _with_groove_y(j: geo.JointLayout, y: float) -> geo.JointLayout:
    return dataclasses.replace(j, groove_y=y)


def build_carriage(d: GripperDesign, resolution: str = "draft") -> Part:
    """Movable-pulley carriage (sled): bearing slot and axle bore, motor-tendon anchor hole and knot pocket."""
    res = check_resolution(resolution)
    cs = geo.carriage_spec(d)
    c, td = d.print_clearance_mm, d.tendon_diameter_mm
    _, bore, od, bw = cs.bearing
    cx, cy = cs.size
    lo, hi = -cs.below, cs.above
    solid = extrude_xy(chamfer_rect(-cx / 2, -cy / 2, cx / 2, cy / 2, min(0.8, 0.2 * cx)), lo, hi)
    cut = [
        box(-cx / 2 - 1.0, -bw / 2 - c, -od / 2 - c, cx / 2 + 1.0, bw / 2 + c, hi + 1.0),
        cylinder_y(0.0, 0.0, bore / 2, -cy / 2 - 1.0, cy / 2 + 1.0, res),
        coaxial([(td / 2 + c, lo - 1.0, -od / 2 - c + 0.5), (1.5 * td + c, -od / 2 - c - 1.5, -od / 2 - c + 0.5)], res),
        # the cross anchor is 0.15 mm wider than the vertical hole it crosses: equal radii would be tangent
        _cylinder_x(0.0, lo + 1.0 + td, td / 2 + c + 0.15, -cx / 2 - 1.0, cx / 2 + 1.0, res),
    ]
    dims = {"bearing": cs.bearing[0], "axle_bore_r": bore / 2, "bearing_od": od, "bearing_width": bw}
    return _finish("carriage", subtract(solid, cut), link_T_print(d, "carriage"), res, dims)


def build_spool(d: GripperDesign, resolution: str = "draft") -> Part:
    """Motor spool: a flanged drum of the design's spool radius with a D-shaft hole and a tendon cross hole."""
    res = check_resolution(resolution)
    rs, shaft, c, td = d.spool_radius_mm, d.motor_shaft_diameter_mm, d.print_clearance_mm, d.tendon_diameter_mm
    rf, sw, ft = spool_size(d)
    h = 2 * ft + sw
    ch = min(0.4, 0.3 * ft)
    profile = polygon([(0.0, 0.0), (rf - ch, 0.0), (rf, ch), (rf, ft), (rs, ft), (rs, ft + sw), (rf, ft + sw),
                       (rf, h - ch), (rf - ch, h), (0.0, h)])
    solid = Manifold.revolve(profile, segments(rf, res))
    hole_r = shaft / 2 + c / 2
    flat = shaft / 2 - shaft / 6 + c / 2
    d_hole = disk(0.0, 0.0, hole_r, res) ^ rect(-hole_r - 1.0, -hole_r - 1.0, flat, hole_r + 1.0)
    e = 0.5 * (hole_r + rs)
    ra = max(0.2, min(td / 2 + c / 2, 0.5 * (rs - hole_r) - 0.3))
    cut = [extrude_xy(d_hole, -1.0, h + 1.0), _cylinder_x(e, ft + sw / 2, ra, -rf - 1.0, rf + 1.0, res)]
    l_T_p = link_T_print(d, "spool")
    dims = {"drum_r": rs, "flange_r": rf, "d_hole_r": hole_r, "d_flat": flat, "width": h}
    return _finish("spool", apply(subtract(solid, cut), l_T_p), l_T_p, res, dims)


def _palm_finger_cutters(d: GripperDesign, res: str, pl: geo.PalmLayout) -> list[Manifold]:
    """Finger 0's carriage channel, spool cavity, shaft hole, motor pocket and screws, tendon exit,
    knuckle insert holes (finger frame)."""
    dr = geo.drive(d)
    c, td = d.print_clearance_mm, d.tendon_diameter_mm
    x0, y0, z0, x1, y1, _ = dr.channel
    xs, _, zs = dr.spool_centre
    half_y = pl.size[1] / 2
    wall0 = dr.spool_width / 2 + dr.flange_t + 1.0
    cut = [
        box(x0, y0, z0, x1, y1, 1.0),
        cylinder_y(xs, zs, dr.flange_r + 1.0, -half_y - 1.0, wall0, res),
        cylinder_y(xs, zs, d.motor_shaft_diameter_mm / 2 + c + 0.5, wall0 - 0.5, dr.motor_y0 + 0.5, res),
        cylinder_y(xs, zs, geo.MOTOR_DIAMETER_MM / 2 + c, dr.motor_y0, half_y + 1.0, res),
        cylinder_z(dr.carriage_x, 0.0, td / 2 + c + 0.2, zs, z0 + 0.5, res),
    ]
    for dx in (-geo.MOTOR_SCREW_SPACING_MM / 2, geo.MOTOR_SCREW_SPACING_MM / 2):
        cut.append(cylinder_y(xs + dx, zs, geo.MOTOR_SCREW_HOLE_MM / 2, wall0 - 0.5, dr.motor_y0 + 0.5, res))
    for sx, sy in pl.knuckle_screws:
        cut.append(cylinder_z(sx, sy, geo.INSERT_HOLE_MM / 2, -geo.INSERT_DEPTH_MM, 1.0, res))
    return cut


def build_palm(d: GripperDesign, resolution: str = "draft") -> Part:
    """Palm: both fingers' motor pockets with shaft holes, carriage channels, tendon exits, knuckle
    inserts, and a mounting flange (the boss under the block) with bolt holes for the arm; the
    bolt heads sit on the boss at the bottom of bores through the block (gripper frame, z <= 0)."""
    res = check_resolution(resolution)
    pl = geo.palm_layout(d)
    sx, sy = pl.size
    name, pcd, hole, cbore, _, boss_d = pl.flange
    bottom = -pl.depth - pl.boss_t
    p = pcd / 2 / math.sqrt(2)
    bolts = [(p, p), (-p, p), (-p, -p), (p, -p)]
    outline = chamfer_rect(-sx / 2, -sy / 2, sx / 2, sy / 2, 3.0)
    flange = disk(0.0, 0.0, boss_d / 2, res)
    for hx, hy in bolts:
        outline = outline - disk(hx, hy, cbore / 2, res)
        flange = flange - disk(hx, hy, hole / 2, res)
    solid = union([extrude_xy(outline, -pl.depth, 0.0), extrude_xy(flange, bottom, -pl.depth + 0.5)])
    finger = _palm_finger_cutters(d, res, pl)
    half = d.palm_width_mm / 2
    cut: list[Manifold] = []
    for g_T_f in (translation(-half, 0.0, 0.0), rot_z(math.pi) @ translation(-half, 0.0, 0.0)):
        cut.extend(apply(c, g_T_f) for c in finger)
    dims = {"size_x": sx, "size_y": sy, "depth": pl.depth, "flange": name, "boss_t": pl.boss_t}
    return _finish("palm", subtract(solid, cut), link_T_print(d, "palm"), res, dims)


BUILDERS: dict[str, Callable[[GripperDesign, str], Part]] = {
    "palm": build_palm, "knuckle": build_knuckle, "proximal": build_proximal, "distal": build_distal,
    "carriage": build_carriage, "spool": build_spool,
}

_CACHE: BoundedCache[tuple[Any, ...], Part] = BoundedCache(96)


def build_part(design: GripperDesign, name: str, resolution: str = "draft") -> Part:
    """One part, from the cache when the fields it depends on are unchanged."""
    if name not in BUILDERS:
        raise GeometryError(f"unknown part {name!r}; parts: {', '.join(PART_NAMES)}")
    check_resolution(resolution)
    key = (name, design.values(PART_FIELDS[name]), resolution)
    return _CACHE.get_or_make(key, lambda: BUILDERS[name](design, resolution))


def build_part_wire(job: tuple[GripperDesign, str, str]) -> PartWire:
    """(design, part name, resolution) -> the part as `PartWire`: what a worker process of a CAD pool runs."""
    design, name, resolution = job
    return build_part(design, name, resolution).to_wire()


def add_built_part(design: GripperDesign, part: Part) -> Part:
    """Put a part built elsewhere (a worker process) into the cache, as `build_part` would have."""
    _CACHE.put((part.name, design.values(PART_FIELDS[part.name]), check_resolution(part.resolution)), part)
    return part


def parts_to_build(design: GripperDesign, resolution: str = "draft") -> list[str]:
    """The parts of `design` at `resolution` that the cache does not hold, in PART_NAMES order."""
    return [name for name in PART_NAMES if not part_is_built(design, name, resolution)]


def part_is_built(design: GripperDesign, name: str, resolution: str = "draft") -> bool:
    """Whether `build_part(design, name, resolution)` would come from the cache (no geometry is built)."""
    return (name, design.values(PART_FIELDS[name]), check_resolution(resolution)) in _CACHE


def build_parts(design: GripperDesign, resolution: str = "draft") -> dict[str, Part]:
    """Every printed part (identical fingers once), keyed by PART_NAMES."""
    return {name: build_part(design, name, resolution) for name in PART_NAMES}


def clear_cache() -> None:
    _CACHE.clear()
