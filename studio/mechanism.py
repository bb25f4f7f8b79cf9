"""The DC gearmotor and the ejection check; the tendon networks themselves live in `studio.mechanisms`.

Pure numpy. Units: mm, rad, N, N·mm, s. The network names (`FingerMechanism`, `ClosingState`,
`coupled_ratio`, ...) are re-exported here for the code that imports them from this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from studio.design import GripperDesign
from studio.mechanisms import (
    SEQUENTIAL_PRELOAD_MARGIN_RATIO,
    ClosingState,
    FingerMechanism,
    bifurcation_forces,
    coupled_ratio,
    free_closing_ratio_movable_pulley,
)

__all__ = [
    "SEQUENTIAL_PRELOAD_MARGIN_RATIO", "ClosingState", "EjectionCheck", "FingerMechanism", "MotorModel",
    "bifurcation_forces", "coupled_ratio", "free_closing_ratio_movable_pulley", "predict_ejection",
]


# ---------------------------------------------------------------- actuator


@dataclass(frozen=True)
class MotorModel:
    """DC gearmotor as a torque-speed line at the spool, with stall; tendon force = torque / r_spool."""

    stall_torque_nmm: float  # at the spool
    no_load_speed_rad_s: float  # at the spool
    spool_radius_mm: float
    force_limit_n: float
    stall_current_a: float
    rated_torque_nmm: float

    @classmethod
    def from_design(cls, design: GripperDesign) -> MotorModel:
        """Apply the gearbox when the paper's figures are motor-shaft ratings (see design help)."""
        w0 = design.motor_no_load_speed_rpm * 2 * math.pi / 60.0
        tau_s = design.motor_stall_torque_nm * 1000.0
        tau_r = design.motor_rated_torque_nm * 1000.0
        if design.motor_rating_side == "motor_shaft":
            gain = design.motor_gear_ratio * design.gearbox_efficiency_ratio
            tau_s, tau_r, w0 = tau_s * gain, tau_r * gain, w0 / design.motor_gear_ratio
        return cls(tau_s, w0, design.spool_radius_mm, design.tendon_force_limit_n,
                   design.motor_stall_current_a, tau_r)

    @property
    def stall_force_n(self) -> float:
        """Tendon force at stall from the motor alone [N]."""
        return self.stall_torque_nmm / self.spool_radius_mm

    @property
    def max_force_n(self) -> float:
        """The tendon force at which closing ends: the lower of the stall force and the driver limit."""
        return min(self.stall_force_n, self.force_limit_n)

    @property
    def no_load_tendon_speed_mm_s(self) -> float:
        return self.no_load_speed_rad_s * self.spool_radius_mm

    def torque_nmm(self, speed_rad_s: float) -> float:
        """Available spool torque at a spool speed, on the line tau_s (1 - w / w0), clipped to [0, tau_s]."""
        tau = self.stall_torque_nmm * (1.0 - speed_rad_s / self.no_load_speed_rad_s)
        return float(min(max(tau, 0.0), self.stall_torque_nmm))

    def tendon_force_n(self, speed_rad_s: float) -> float:
        return min(self.torque_nmm(speed_rad_s) / self.spool_radius_mm, self.force_limit_n)

    def current_a(self, torque_nmm: float) -> float:
        """Armature current, proportional to torque (stall current at stall torque)."""
        return self.stall_current_a * max(torque_nmm, 0.0) / self.stall_torque_nmm


# ---------------------------------------------------------------- ejection (Birglen & Gosselin 2004)


@dataclass(frozen=True)
class EjectionCheck:
    """Normal contact forces of a two-phalanx finger for given contact locations; F1 < 0 = ejection."""

    proximal_force_n: float
    distal_force_n: float
    ejects: bool
    reason: str


def predict_ejection(
    net_torques_nmm: np.ndarray, k1_mm: float, k2_mm: float, l1_mm: float, q2_rad: float
) -> EjectionCheck:
    """Contact forces F = J^-T tau' of a planar two-phalanx finger (Birglen & Gosselin, T-RA 2004).

    `net_torques_nmm` are tendon minus spring torques; contacts at `k1_mm` along the proximal from
    joint 1 and `k2_mm` along the distal from joint 2, normal to the phalanges:
    tau1 = k1 F1 + (l1 cos q2 + k2) F2, tau2 = k2 F2. A negative proximal force means the proximal
    phalanx cannot hold its contact: the finger pushes the object out (the paper's Fig. 1).
    """
    if k1_mm <= 0 or k2_mm <= 0:
        raise ValueError(f"contact distances must be positive, got k1={k1_mm}, k2={k2_mm}")
    tau1, tau2 = float(net_torques_nmm[0]), float(net_torques_nmm[1])
    f2 = tau2 / k2_mm
    f1 = (tau1 - (l1_mm * math.cos(q2_rad) + k2_mm) * f2) / k1_mm
    if f1 < 0:
        return EjectionCheck(f1, f2, True, f"proximal contact force {f1:.2f} N < 0: the proximal phalanx lifts off")
    if f2 < 0:
        return EjectionCheck(f1, f2, True, f"distal contact force {f2:.2f} N < 0: the distal phalanx lifts off")
    return EjectionCheck(f1, f2, False, "both phalanges press on the object")
