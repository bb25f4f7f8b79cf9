"""Bill of materials of the bought parts and the tendon lengths from the routing (mm, g; one gripper)."""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass

import numpy as np

from cad import layout as geo
from studio.design import GripperDesign
from studio.mechanism import MotorModel

#: Length left at each tendon end for the knot [mm].
KNOT_TAIL_MM = 20.0
#: Turns of motor tendon kept on the spool at the open position.
SPOOL_RESERVE_TURNS = 2.0
DOWEL_LENGTHS_MM: tuple[float, ...] = (4, 5, 6, 8, 10, 12, 14, 16, 18, 20, 25, 30)


@dataclass(frozen=True)
class BomItem:
    item: str
    spec: str
    quantity: int
    where: str
    note: str = ""


@dataclass(frozen=True)
class TendonRoute:
    """Tendon lengths of one finger at the open position [mm]."""

    motor_span_mm: float  # spool tangent to carriage anchor
    motor_total_mm: float  # cut length: span, spool reserve, travel, knot tails
    pulley_segments_mm: tuple[tuple[str, float], ...]  # the pulley tendon, anchor to anchor
    pulley_total_mm: float  # cut length with knot tails
    branch2_pass_radius_mm: float


def _dist(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    return float(np.linalg.norm(np.subtract(a, b)))


def tendon_route(d: GripperDesign) -> TendonRoute:
    """Follow both tendons of a finger through the layout (finger frame, q = 0)."""
    j = geo.joint_layout(d)
    dr = geo.drive(d)
    r1, r2, td = d.proximal_pulley_radius_mm, d.distal_pulley_radius_mm, d.tendon_diameter_mm
    K, L1 = d.knuckle_length_mm, d.proximal_length_mm
    od = dr.bearing[2]
    xb, zb = dr.carriage_x, dr.bearing_z_open
    xs, _, zs = dr.spool_centre
    span = (zb - dr.carriage_below) - zs
    reserve = SPOOL_RESERVE_TURNS * 2 * math.pi * dr.spool_r
    motor_total = span + reserve + dr.travel_mm + 2 * KNOT_TAIL_MM
    r_pass = geo.pass_radius_mm(d)
    wrap1 = r1 * geo.anchor_angle_rad(d.proximal_joint_limit_deg)
    wrap2 = r2 * geo.anchor_angle_rad(d.distal_joint_limit_deg)
    rb = od / 2 + td / 2
    segments = (
        ("proximal pulley wrap to anchor", wrap1),
        ("proximal pulley to bearing", _dist((r1, j.groove_y, K), (xb + od / 2, 0.0, zb))),
        ("half turn over the bearing", math.pi * rb),
        ("bearing to proximal joint pass", _dist((xb - od / 2, 0.0, zb), (r_pass, j.pass_y, K))),
        ("channel through the proximal link", _dist((r_pass, j.pass_y, K), (r2, j.pass_y, K + L1))),
        ("distal pulley wrap to anchor", wrap2),
    )
    pulley_total = sum(s for _, s in segments) + 2 * KNOT_TAIL_MM
    return TendonRoute(span, motor_total, segments, pulley_total, r_pass)


def _dowel(length_mm: float) -> str:
    fit = [x for x in DOWEL_LENGTHS_MM if x <= length_mm + 1e-9]
    return f"{fit[-1]:g} mm" if fit else f"cut to {length_mm:.1f} mm"


def bill_of_materials(d: GripperDesign) -> list[BomItem]:
    """Every bought part of one gripper (two fingers)."""
    j = geo.joint_layout(d)
    dr = geo.drive(d)
    pl = geo.palm_layout(d)
    route = tendon_route(d)
    motor = MotorModel.from_design(d)
    pin_len = j.cheek_a + j.clearance + j.pin_depth
    name, bore, od, bw = dr.bearing
    items = [
        BomItem("joint pin", f"steel dowel Ø{d.pin_diameter_mm:g} x {_dowel(pin_len)} (room {pin_len:.1f} mm)", 4,
                "proximal and distal joints", "pressed in the fork's pin-side cheek, the tongue turns on it"),
        BomItem("ball bearing", f"{name} ({bore:g} x {od:g} x {bw:g} mm)", 2, "movable-pulley carriage",
                "the floating pulley: the pulley tendon makes a half turn over it"),
        BomItem("bearing axle", f"steel dowel Ø{bore:g} x {_dowel(dr.carriage_size[1])}", 2, "carriage"),
    ]
    for joint in ("proximal", "distal"):
        s = geo.torsion_spring(d, joint)
        fit = "" if s.fits else "; does NOT fit the seat: choose another rate or widen the link"
        items.append(BomItem(
            f"{joint} torsion spring",
            f"music wire Ø{s.wire_mm:g}, coil Ø{s.outer_diameter_mm:.2f} OD, {s.coils:.2f} coils, "
            f"{s.rate_nmm_per_rad:g} N·mm/rad, 180° legs of {s.leg_length_mm:.1f} mm", 2, f"{joint} joints",
            f"preloaded {s.preload_deg:g}° at the open stop by the leg slots{fit}"))
    items += [
        BomItem("magnet", f"diametrally magnetised NdFeB Ø{d.magnet_diameter_mm:g} x {d.magnet_thickness_mm:g} mm", 4,
                "tongue of each joint, on the pin axis", "turns with the link"),
        BomItem("hall angle sensor IC", f"absolute magnetic encoder, {d.sensor_resolution_bits}-bit (e.g. AS5600)", 4,
                "PCB in the fork's sensor cheek"),
        BomItem("sensor PCB", f"{j.pcb_side:.1f} x {j.pcb_side:.1f} mm, fits a {j.pcb_depth:.1f} mm deep slot", 4,
                "fork sensor cheek"),
        BomItem("DC gearmotor",
                f"{d.motor_gear_ratio:g}:1, stall {d.motor_stall_torque_nm:g} N·m, {d.motor_no_load_speed_rpm:g} rpm, "
                f"{d.motor_mass_g:g} g, Ø{geo.MOTOR_DIAMETER_MM:g} x {geo.MOTOR_LENGTH_MM:g} mm body, "
                f"Ø{d.motor_shaft_diameter_mm:g} D-shaft", 2, "palm",
                f"tendon force at stall {motor.max_force_n:.1f} N on the Ø{2 * d.spool_radius_mm:g} mm spool"),
        BomItem("screw", "M2 x 5 pan head", 4, "motor to palm"),
        BomItem("screw", "M3 x 10 socket head", 4, "knuckle feet to palm"),
        BomItem("heat-set insert", f"M3, Ø{geo.INSERT_HOLE_MM:g} mm hole, {geo.INSERT_DEPTH_MM:g} mm deep", 4, "palm"),
        BomItem("screw", f"{pl.flange[4]} x 16 socket head", 4, "palm flange to the arm", pl.flange[0]),
        BomItem("tendon (motor)", f"braided line Ø{d.tendon_diameter_mm:g} mm, {route.motor_total_mm:.0f} mm each", 2,
                "spool to carriage", f"span {route.motor_span_mm:.1f} mm at the open position"),
        BomItem("tendon (pulley)", f"braided line Ø{d.tendon_diameter_mm:g} mm, {route.pulley_total_mm:.0f} mm each", 2,
                "proximal anchor, over the bearing, to the distal anchor",
                f"branch 2 passes the proximal joint at r = {route.branch2_pass_radius_mm:.2f} mm"),
    ]
    total_m = 2 * (route.motor_total_mm + route.pulley_total_mm) / 1000.0
    items.append(BomItem("tendon (total)", f"braided line Ø{d.tendon_diameter_mm:g} mm, {total_m:.2f} m", 1,
                         "both fingers", "cut lengths including knot tails"))
    return items


def bom_csv(items: list[BomItem]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["item", "spec", "quantity", "where", "note"])
    for it in items:
        w.writerow([it.item, it.spec, it.quantity, it.where, it.note])
    return buf.getvalue()


def bom_markdown(items: list[BomItem]) -> str:
    def esc(s: str) -> str:
        return s.replace("|", "\\|")

    rows = ["| item | spec | qty | where | note |", "|---|---|---:|---|---|"]
    rows += [f"| {esc(it.item)} | {esc(it.spec)} | {it.quantity} | {esc(it.where)} | {esc(it.note)} |" for it in items]
    return "# Bill of materials (bought parts, one gripper)\n\n" + "\n".join(rows) + "\n"
