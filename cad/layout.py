"""Derived dimensions of the printed parts, bought parts and tendon routes (mm, deg; finger-0 frames).

Frames. The finger frame F of finger 0 has its origin on the palm face (z = 0) under the finger's
proximal joint, x towards the other finger (palmar), y along the joint axes, z along the open
finger. Each link's own frame has its origin on its base joint axis with the same axes at q = 0.
Finger 1 is finger 0 turned 180° about the gripper's z axis. Every function here reads only the
design fields it names, so part caches can be keyed by those fields (see `cad.part.PART_FIELDS`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from studio.design import GripperDesign

#: Nominal gearmotor envelope (a Ø16 mm metal micro gearmotor of about 50 g, as in the paper §IV).
MOTOR_DIAMETER_MM = 16.0
MOTOR_LENGTH_MM = 36.0
MOTOR_SHAFT_LENGTH_MM = 12.0
MOTOR_SCREW_SPACING_MM = 9.0
MOTOR_SCREW_HOLE_MM = 2.4  # M2 clearance

#: Standard miniature ball bearings: (name, bore, outer diameter, width) in mm.
BEARINGS: tuple[tuple[str, float, float, float], ...] = (
    ("681", 1.0, 3.0, 1.0), ("682", 2.0, 5.0, 1.5), ("MR52", 2.0, 5.0, 2.5), ("MR63", 3.0, 6.0, 2.5),
    ("MR83", 3.0, 8.0, 3.0), ("693", 3.0, 8.0, 4.0), ("623", 3.0, 10.0, 4.0), ("624", 4.0, 13.0, 5.0),
)

#: Torsion-spring music wire diameters [mm] and the wire's Young's modulus [N/mm²].
SPRING_WIRES_MM: tuple[float, ...] = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 1.0, 1.2)
SPRING_E_N_PER_MM2 = 206_000.0

#: Arm flange patterns (ISO 9409-1 style): (name, pitch circle, hole, counterbore, screw, boss Ø).
FLANGES: tuple[tuple[str, float, float, float, str, float], ...] = (
    ("ISO 9409-1-50-4-M6", 50.0, 6.6, 11.0, "M6", 63.0),
    ("ISO 9409-1-31.5-4-M5", 31.5, 5.5, 9.5, "M5", 40.0),
)

#: Heat-set insert for the knuckle screws (M3): hole diameter and depth [mm].
INSERT_HOLE_MM = 4.0
INSERT_DEPTH_MM = 5.5
KNUCKLE_SCREW_HOLE_MM = 3.4


# ---------------------------------------------------------------- joints (shared by all finger links)

JOINT_FIELDS: tuple[str, ...] = (
    "link_width_mm", "link_thickness_mm", "pin_diameter_mm", "print_clearance_mm", "min_wall_mm",
    "tendon_diameter_mm", "magnet_diameter_mm", "magnet_thickness_mm",
)


@dataclass(frozen=True)
class JointLayout:
    """Cross-section of every pin joint: a tongue in a fork, y ranges and radii (mm)."""

    width: float
    thickness: float
    clearance: float
    wall: float
    tendon: float
    cheek_a: float  # pin side (y < 0): press bore, spring-leg slot
    cheek_b: float  # sensor side (y > 0): PCB pocket
    tongue_y0: float
    tongue_y1: float
    boss_r: float  # round end of tongues and cheeks
    body_start: float  # child's full-width body starts this far above its base joint
    slot_depth: float  # fork slot reaches this far below the joint axis
    bore_r: float  # tongue bore (turns, with clearance)
    press_r: float  # cheek bore (pin pressed in)
    pin_depth: float  # blind bore depth in the tongue from its y0 face
    groove_half: float  # tendon groove half width (in plane and across)
    groove_y: float  # centre of the anchored branch's groove slab
    pass_y: float  # centre of branch 2's slab (the one going on to the distal joint)
    magnet_r: float
    magnet_depth: float
    pcb_side: float
    pcb_depth: float
    stop_gap: float

    @property
    def gap_y0(self) -> float:
        return self.tongue_y0 - self.clearance

    @property
    def gap_y1(self) -> float:
        return self.tongue_y1 + self.clearance

    @property
    def tongue_width(self) -> float:
        return self.tongue_y1 - self.tongue_y0


def joint_layout(d: GripperDesign) -> JointLayout:
    W, T, c, w = d.link_width_mm, d.link_thickness_mm, d.print_clearance_mm, d.min_wall_mm
    td, pin = d.tendon_diameter_mm, d.pin_diameter_mm
    m_d, m_t = d.magnet_diameter_mm, d.magnet_thickness_mm
    need = max(4.0, m_t + 2 * w)
    rule_tongue = W - 2 * (2 * w + c)
    extra_b = min(max(rule_tongue - need, 0.0), 1.6)  # thicker sensor cheek when the width allows
    cheek_a, cheek_b = 2 * w, 2 * w + extra_b
    y0 = -W / 2 + cheek_a + c
    y1 = W / 2 - cheek_b - c
    boss_r = T / 2
    body_start = boss_r + 1.0 + c
    slot_depth = math.hypot(T / 2, body_start) + c
    magnet_depth = m_t + 0.2
    pin_depth = max((y1 - y0) - magnet_depth - w, 0.6)
    groove_half = td / 2 + c
    mid = 0.5 * (y0 + y1)
    pitch = 2 * groove_half + w
    return JointLayout(
        width=W, thickness=T, clearance=c, wall=w, tendon=td, cheek_a=cheek_a, cheek_b=cheek_b,
        tongue_y0=y0, tongue_y1=y1, boss_r=boss_r, body_start=body_start, slot_depth=slot_depth,
        bore_r=pin / 2 + c, press_r=pin / 2, pin_depth=pin_depth, groove_half=groove_half,
        groove_y=mid - pitch / 2, pass_y=mid + pitch / 2, magnet_r=m_d / 2 + c / 2, magnet_depth=magnet_depth,
        pcb_side=min(max(8.0, m_d + 4.0), T - 2 * w - 0.5), pcb_depth=cheek_b - w, stop_gap=0.1,
    )


def pass_radius_mm(d: GripperDesign) -> float:
    """Where branch 2 passes the proximal joint (palmar side): the design's r₁², or the least the pin allows.

    A through-pin occupies the joint axis, so the second branch cannot cross it at r = 0; it runs
    in its own slab just outside the bore wall. The mechanism model's movable pulley assumes 0.
    """
    bore_r = d.pin_diameter_mm / 2 + d.print_clearance_mm
    least = bore_r + d.min_wall_mm + d.tendon_diameter_mm / 2 + d.print_clearance_mm
    return max(d.coupled_pass_radius_mm, least)


def anchor_angle_rad(limit_deg: float) -> float:
    """Angle from the pulley's tangent point to the tendon anchor: the whole flexion plus 20°."""
    return math.radians(min(limit_deg + 20.0, 150.0))


# ---------------------------------------------------------------- springs


@dataclass(frozen=True)
class TorsionSpring:
    wire_mm: float
    mean_diameter_mm: float
    coils: float
    body_length_mm: float
    leg_length_mm: float
    rate_nmm_per_rad: float
    preload_deg: float
    fits: bool

    @property
    def outer_diameter_mm(self) -> float:
        return self.mean_diameter_mm + self.wire_mm


def torsion_spring(d: GripperDesign, joint: str) -> TorsionSpring:
    """A music-wire torsion spring of the joint's rate around the pin: k = E d⁴ / (64 D N)."""
    k = getattr(d, f"{joint}_spring_nmm_per_rad")
    preload = getattr(d, f"{joint}_spring_preload_deg")
    budget = 0.5 * (d.link_width_mm - 2 * (2 * d.min_wall_mm + d.print_clearance_mm)) - 0.3
    inner = d.pin_diameter_mm + 2 * d.print_clearance_mm
    best: TorsionSpring | None = None
    for wire in SPRING_WIRES_MM:
        mean = inner + wire
        coils = SPRING_E_N_PER_MM2 * wire**4 / (64.0 * mean * k)
        length = (coils + 1.0) * wire
        leg = max(0.5, min(3.0, d.link_thickness_mm / 2 - d.min_wall_mm - (mean + wire) / 2 - d.print_clearance_mm))
        cand = TorsionSpring(wire, mean, coils, length, leg, k, preload, fits=coils >= 1.5 and length <= budget)
        if cand.fits:
            best = cand  # thicker wire that still fits: the stiffest-wound, most robust choice
        elif best is None and coils >= 1.5:
            best = cand
    if best is None:  # even the thinnest wire winds less than 1.5 coils: take the finest, flag it
        wire = SPRING_WIRES_MM[0]
        mean = inner + wire
        coils = SPRING_E_N_PER_MM2 * wire**4 / (64.0 * mean * k)
        best = TorsionSpring(wire, mean, coils, (coils + 1.0) * wire, 1.0, k, preload, fits=False)
    return best


SPRING_FIELDS = {
    joint: ("link_width_mm", "min_wall_mm", "print_clearance_mm", "pin_diameter_mm", "link_thickness_mm",
            f"{joint}_spring_nmm_per_rad", f"{joint}_spring_preload_deg")
    for joint in ("proximal", "distal")
}


def spring_seat(d: GripperDesign, joint: str) -> tuple[float, float]:
    """(radius, depth) of the counterbore that holds the spring's coil in the tongue."""
    s = torsion_spring(d, joint)
    lay = joint_layout(d)
    depth = min(s.body_length_mm + 0.3, 0.5 * lay.tongue_width)
    return s.outer_diameter_mm / 2 + d.print_clearance_mm, depth


# ---------------------------------------------------------------- carriage and drive (finger frame)


@dataclass(frozen=True)
class Drive:
    """Movable-pulley carriage, its channel, spool and motor of one finger, in the finger frame (mm)."""

    bearing: tuple[str, float, float, float]
    carriage_x: float  # bearing centre x
    bearing_z_open: float  # bearing centre z at q = 0
    travel_mm: float  # carriage travel from open to both joints at their limits
    carriage_size: tuple[float, float]  # x, y
    carriage_below: float  # block extends this far below the bearing axle
    carriage_above: float
    channel: tuple[float, float, float, float, float, float]  # box x0, y0, z0, x1, y1, z1
    fork_bottom_z: float  # knuckle's fork slot bottom
    spool_r: float
    flange_r: float
    spool_width: float  # drum
    flange_t: float
    spool_centre: tuple[float, float, float]
    motor_y0: float  # gearbox face
    shaft_wall: float


DRIVE_FIELDS: tuple[str, ...] = JOINT_FIELDS + (
    "knuckle_length_mm", "proximal_pulley_radius_mm", "distal_pulley_radius_mm", "proximal_joint_limit_deg",
    "distal_joint_limit_deg", "spool_radius_mm", "coupled_pass_radius_mm", "proximal_open_stop_deg",
    "distal_open_stop_deg",
)


@dataclass(frozen=True)
class CarriageSpec:
    """The carriage's own geometry (mm): its bearing and block, independent of where it runs."""

    bearing: tuple[str, float, float, float]
    size: tuple[float, float]  # x, y
    below: float  # block extends this far below the bearing axle
    above: float
    x: float  # bearing centre x in the finger frame


CARRIAGE_FIELDS: tuple[str, ...] = (
    "link_thickness_mm", "link_width_mm", "min_wall_mm", "print_clearance_mm", "tendon_diameter_mm",
    "proximal_pulley_radius_mm", "pin_diameter_mm", "coupled_pass_radius_mm",
)


def carriage_spec(d: GripperDesign) -> CarriageSpec:
    """Pick the largest-fitting standard bearing nearest the branch spacing and size the sled around it."""
    T, W, c, w, td = d.link_thickness_mm, d.link_width_mm, d.print_clearance_mm, d.min_wall_mm, d.tendon_diameter_mm
    r1 = d.proximal_pulley_radius_mm
    r_pass = pass_radius_mm(d)
    od_max = (T - 2 * w) - 2 * td - 4 * c
    width_max = W - 4 * w - 6 * c
    fitting = [b for b in BEARINGS if b[2] <= od_max and b[3] <= width_max]
    target = r1 - r_pass
    bearing = min(fitting, key=lambda b: (abs(b[2] - target), -b[2])) if fitting else BEARINGS[0]
    _, bore, od, bw = bearing
    cx = max(od + 2 * td + 2 * c, bore + 2 * w + 1.0)
    cy = bw + 2 * c + 2 * max(w, 1.0)
    half_room = T / 2 - w - cx / 2 - c
    x = max(-half_room, min(0.5 * (r1 + r_pass), half_room)) if half_room > 0 else 0.0
    below = od / 2 + c + max(3.0, 3 * td) + td
    return CarriageSpec(bearing, (cx, cy), below, bore / 2 + w, x)


def drive(d: GripperDesign) -> Drive:
    lay = joint_layout(d)
    c, td = d.print_clearance_mm, d.tendon_diameter_mm
    r1, r2 = d.proximal_pulley_radius_mm, d.distal_pulley_radius_mm
    cs = carriage_spec(d)
    bearing, (cx, cy), below, above, carriage_x = cs.bearing, cs.size, cs.below, cs.above, cs.x
    od = bearing[2]
    fork_bottom = d.knuckle_length_mm - lay.slot_depth
    bearing_z = fork_bottom - 1.5 - od / 2 - td
    # the whole flexion range, from the open stops to the flexion stops
    q1 = math.radians(d.proximal_joint_limit_deg - d.proximal_open_stop_deg)
    q2 = math.radians(d.distal_joint_limit_deg - d.distal_open_stop_deg)
    travel = 0.5 * (r1 * q1 + r2 * q2)
    z_top = bearing_z + max(above, od / 2 + td) + c
    z_bot = bearing_z - below - travel - 1.0 - c
    channel = (carriage_x - cx / 2 - c, -cy / 2 - c, z_bot, carriage_x + cx / 2 + c, cy / 2 + c, z_top)
    rs = d.spool_radius_mm
    flange_r = rs + max(1.5, 2 * td)
    spool_w = max(6.0, 5 * td)
    flange_t = max(1.2, d.min_wall_mm)
    zs_channel = z_bot - 2.0 - flange_r - 1.0
    zs_insert = -(INSERT_DEPTH_MM + d.min_wall_mm + MOTOR_DIAMETER_MM / 2 + c + 0.5)
    zs = min(zs_channel, zs_insert)
    shaft_wall = max(2.0, 2 * d.min_wall_mm)
    motor_y0 = spool_w / 2 + flange_t + 1.0 + shaft_wall
    return Drive(
        bearing=bearing, carriage_x=carriage_x, bearing_z_open=bearing_z, travel_mm=travel,
        carriage_size=(cx, cy), carriage_below=below, carriage_above=above, channel=channel,
        fork_bottom_z=fork_bottom, spool_r=rs, flange_r=flange_r, spool_width=spool_w, flange_t=flange_t,
        spool_centre=(carriage_x - rs, 0.0, zs), motor_y0=motor_y0, shaft_wall=shaft_wall,
    )


# ---------------------------------------------------------------- palm (gripper frame)


@dataclass(frozen=True)
class PalmLayout:
    size: tuple[float, float]  # x, y of the block
    depth: float  # block from z = -depth to 0
    boss_t: float  # mounting boss below the block
    flange: tuple[str, float, float, float, str, float]
    knuckle_screws: tuple[tuple[float, float], ...]  # (x, y) in the finger frame


PALM_FIELDS: tuple[str, ...] = DRIVE_FIELDS + ("palm_width_mm", "motor_shaft_diameter_mm")


def knuckle_foot(d: GripperDesign) -> tuple[float, float, tuple[tuple[float, float], ...]]:
    """(extension beyond the link in ±y, plate thickness, screw positions) of the knuckle's foot."""
    ext = 7.0
    screws = ((0.0, -(d.link_width_mm / 2 + ext / 2)), (0.0, d.link_width_mm / 2 + ext / 2))
    return ext, 3.5, screws


def palm_layout(d: GripperDesign) -> PalmLayout:
    dr = drive(d)
    half = d.palm_width_mm / 2
    around = max(MOTOR_DIAMETER_MM / 2, dr.flange_r + 1.0)
    x_motor_far = half - dr.spool_centre[0] + around
    x_motor_near = half - dr.spool_centre[0] - around
    size_x = 2 * (max(half + d.link_thickness_mm / 2, x_motor_far, half - dr.channel[0]) + 5.0)
    ext, _, screws = knuckle_foot(d)
    size_y = 2 * max(dr.motor_y0 + MOTOR_LENGTH_MM, d.link_width_mm / 2 + ext + 4.0)
    depth = -(dr.spool_centre[2] - around - max(3.0, 2 * d.min_wall_mm))
    flange = FLANGES[-1]
    for f in FLANGES:
        r_cb = f[3] / 2
        x_hole = f[1] / 2 / math.sqrt(2)
        if x_hole + r_cb + d.min_wall_mm < x_motor_near and x_hole + r_cb < size_y / 2 - 3.0:
            flange = f
            break
    return PalmLayout(size=(size_x, size_y), depth=depth, boss_t=8.0, flange=flange, knuckle_screws=screws)
