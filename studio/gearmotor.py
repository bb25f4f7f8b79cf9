"""The gearmotor's dynamic figures that every physics engine shares (SI: kg·m², N·m, rad/s).

`studio.mechanism.MotorModel` holds the torque-speed line at the spool; this module adds what a
dynamic model needs beyond it: the rotor's inertia reflected through the gearbox, the share of
the line's slope that is gearbox friction, and the driver's torque limit at the spool. The
pybullet drive (`studio.sim.actuation`) and the MJCF (`cad.mjcf`) both read them from here.
"""

from __future__ import annotations

from dataclasses import dataclass

from studio.design import GripperDesign
from studio.mechanism import MotorModel

#: Rotor inertia of a 12 mm micro gearmotor (~0.1 g·cm²). Reflected through the gearbox it is
#: multiplied by the ratio squared: 1e-8 × 100² = 1e-4 kg·m² at the spool, which dwarfs the spool
#: itself (a 5 mm PLA drum, ~1e-7 kg·m²).
ROTOR_INERTIA_KG_M2 = 1e-8
SPOOL_INERTIA_KG_M2 = 1e-7
#: Share of the torque-speed line's slope that is the gearbox's viscous loss rather than back-EMF.
#: The line as a whole is unchanged (same stall torque, same no-load speed), but under the
#: driver's current limit only the electrical part is clipped: the gearbox keeps damping the spool.
#: Without it (all slope electrical) motor and stiff tendon ring at ~20 Hz against the contacts
#: once current-limited (measured: ±0.9 N, ±0.14 rad/s on a tennis ball at 2 % ); at 20 % the
#: ring is gone (±0.003 N).
GEARBOX_VISCOUS_RATIO = 0.2


@dataclass(frozen=True)
class SpoolDynamics:
    """One finger's spool as a rotating joint: inertia, the line and its limits, in N·m and rad/s."""

    inertia_kg_m2: float  # rotor reflected through the gearbox plus the spool drum
    stall_torque_nm: float  # torque at zero speed, full command
    no_load_speed_rad_s: float
    slope_nms_per_rad: float  # stall torque / no-load speed: the whole line's slope
    gearbox_damping_nms_per_rad: float  # the part of the slope the driver's limit does not clip
    torque_limit_nm: float  # the lower of stall and the driver's force limit × spool radius

    @classmethod
    def from_design(cls, design: GripperDesign) -> SpoolDynamics:
        m = MotorModel.from_design(design)
        gear = design.motor_gear_ratio
        tau_stall = m.stall_torque_nmm * 1e-3
        slope = tau_stall / m.no_load_speed_rad_s
        return cls(
            inertia_kg_m2=ROTOR_INERTIA_KG_M2 * gear * gear + SPOOL_INERTIA_KG_M2,
            stall_torque_nm=tau_stall, no_load_speed_rad_s=m.no_load_speed_rad_s, slope_nms_per_rad=slope,
            gearbox_damping_nms_per_rad=GEARBOX_VISCOUS_RATIO * slope,
            torque_limit_nm=min(m.stall_torque_nmm, m.force_limit_n * m.spool_radius_mm) * 1e-3)
