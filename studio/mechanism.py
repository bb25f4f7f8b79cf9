"""Tendon networks of the four mechanisms (paper eq. 1-13), joint springs, the DC gearmotor.

Pure numpy. Units: mm, rad, N, N·mm, s. Joint 1 is the knuckle-proximal joint, joint 2 the
proximal-distal joint; flexion is positive, q = 0 is parallel to the palm normal and each joint's
open stop is `q_open_rad` (the design's open stops; negative opens past parallel). The laws work
on the flexion from the open stop, θ = q - q_open, where the tendon is just taut and each spring
has its preload; every method takes and returns the joint angles q themselves.

Each mechanism gives, for one finger:

* `joint_torques_nmm(f)`: joint torques from the actuator's tendon force with the paper's
  equal split at each bifurcation (eq. 7-9; for the movable pulley that split is exact);
* `tendon_travel_mm(q)`: actuator-side tendon travel that the joint angles take up;
* `branch_tensions(u, q)`: the elastic network used by the simulation: the motor has wound
  `u` mm of tendon, every tendon element is a stiff spring that cannot push, and the network
  (floating pulley, knot, or single line) settles; returns the tendon force and joint torques;
* `close(u, blocked, q_blocked)`: the quasi-static closing law: the joint angles and the tendon
  force once `u` mm have been wound, with the given links held by contact.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from studio.design import GripperDesign

#: Sequential closing needs the distal to wait until the proximal is blocked; its spring preload
#: torque is raised to this multiple of the tendon force that closes a free proximal to its stop.
SEQUENTIAL_PRELOAD_MARGIN_RATIO = 1.1

#: Branch stiffness of the knot networks relative to the motor tendon (both are the same line).
_BRANCH_STIFFNESS_RATIO = 2.0


def bifurcation_forces(f_n: float, num_joints: int) -> np.ndarray:
    """Paper eq. 7: the tendon force in each branch at the j-th bifurcation, f / 2^j (j = 1..n)."""
    return f_n / 2.0 ** np.arange(1, num_joints + 1)


def coupled_ratio(r1_mm: float, r12_mm: float, r2_mm: float) -> float:
    """Paper eq. 4: dq_{j+1}/dq_j = (r_j¹ - r_j²) / r_{j+1}¹ for a non-stretchable bifurcated tendon."""
    return (r1_mm - r12_mm) / r2_mm


def free_closing_ratio_movable_pulley(r1_mm: float, r2_mm: float, k1: float, k2: float) -> float:
    """dq2/dq1 of a floating pulley in free closing: r_j f/2 = k_j dq_j  =>  (r2 k1) / (r1 k2)."""
    return (r2_mm * k1) / (r1_mm * k2)


@dataclass(frozen=True)
class ClosingState:
    """Quasi-static state of one finger after `travel_mm` of tendon has been wound."""

    travel_mm: float
    q_rad: tuple[float, float]
    tendon_force_n: float
    at_limit: tuple[bool, bool]
    stalled: bool  # the travel cannot be taken up: the finger is stopped (tendon force unbounded)


@dataclass(frozen=True)
class FingerMechanism:
    """The tendon network, springs and limits of one finger (both fingers are identical)."""

    name: str
    r1_mm: float
    r2_mm: float
    r12_mm: float  # pass-over radius of the second branch at the proximal joint (eq. 4)
    k_nmm_per_rad: tuple[float, float]
    preload_rad: tuple[float, float]
    q_max_rad: tuple[float, float]
    spring_tendon_n_per_mm: float
    tendon_stiffness_n_per_mm: float
    q_open_rad: tuple[float, float] = (0.0, 0.0)  # the open stops (q_max_rad are the flexion stops)

    @property
    def range_rad(self) -> tuple[float, float]:
        """Flexion range of each joint, from its open stop to its flexion stop."""
        return (self.q_max_rad[0] - self.q_open_rad[0], self.q_max_rad[1] - self.q_open_rad[1])

    def _theta(self, q1: float, q2: float) -> tuple[float, float]:
        return q1 - self.q_open_rad[0], q2 - self.q_open_rad[1]

    @classmethod
    def from_design(cls, design: GripperDesign, mechanism: str | None = None) -> FingerMechanism:
        name = mechanism or design.mechanism
        r1, r2 = design.proximal_pulley_radius_mm, design.distal_pulley_radius_mm
        k1, k2 = design.proximal_spring_nmm_per_rad, design.distal_spring_nmm_per_rad
        p1 = math.radians(design.proximal_spring_preload_deg)
        p2 = math.radians(design.distal_spring_preload_deg)
        qmax = design.joint_limits_rad
        qopen = design.open_stops_rad
        if name == "sequential":
            # Single tendon over both pulleys: tau_j = r_j f. The distal waits until the force that
            # closes a free proximal to its stop is exceeded, i.e. until the proximal is blocked.
            f_prox_full = k1 * (qmax[0] - qopen[0] + p1) / r1
            p2 = max(p2, SEQUENTIAL_PRELOAD_MARGIN_RATIO * r2 * f_prox_full / k2)
        return cls(
            name=name, r1_mm=r1, r2_mm=r2,
            r12_mm=design.coupled_pass_radius_mm if name in ("coupled", "spring_tendon") else 0.0,
            k_nmm_per_rad=(k1, k2), preload_rad=(p1, p2), q_max_rad=qmax,
            spring_tendon_n_per_mm=design.spring_tendon_stiffness_n_per_mm,
            tendon_stiffness_n_per_mm=design.tendon_stiffness_n_per_mm, q_open_rad=qopen,
        )

    # ---------------------------------------------------------------- statics

    def joint_torques_nmm(self, f_n: float) -> np.ndarray:
        """Joint torques from actuator tendon force f with the paper's split (eq. 7-9)."""
        r1, r2, r12 = self.r1_mm, self.r2_mm, self.r12_mm
        if self.name == "sequential":
            return np.array([r1 * f_n, r2 * f_n])
        half = bifurcation_forces(f_n, 1)[0]
        # movable pulley (eq. 9, r_j² = 0) and the bifurcated networks (eq. 8)
        return np.array([r1 * half + r12 * half, r2 * half])

    def spring_torques_nmm(self, q_rad: np.ndarray) -> np.ndarray:
        """Return-spring torques k_j (q_j - open_j + preload_j) (opening, so subtract from the tendon's)."""
        k = np.asarray(self.k_nmm_per_rad)
        return k * (np.asarray(q_rad, dtype=float) - np.asarray(self.q_open_rad) + np.asarray(self.preload_rad))

    def tendon_travel_mm(self, q_rad: np.ndarray) -> float:
        """Actuator-side travel the joint angles take up from the open stops (inextensible tendons)."""
        q1, q2 = self._theta(float(q_rad[0]), float(q_rad[1]))
        if self.name == "movable_pulley":
            return 0.5 * (self.r1_mm * q1 + self.r2_mm * q2)
        if self.name == "sequential":
            return self.r1_mm * q1 + self.r2_mm * q2
        if self.name == "coupled":
            return max(self.r1_mm * q1, self.r12_mm * q1 + self.r2_mm * q2)
        # spring_tendon: the inextensible second branch sets the travel (eq. 3)
        return self.r12_mm * q1 + self.r2_mm * q2

    def free_closing_ratio(self) -> float:
        """dq2/dq1 while both links close freely (quasi-static, from 0 to the first stop)."""
        if self.name == "movable_pulley":
            k1, k2 = self.k_nmm_per_rad
            return free_closing_ratio_movable_pulley(self.r1_mm, self.r2_mm, k1, k2)
        if self.name == "coupled":
            return coupled_ratio(self.r1_mm, self.r12_mm, self.r2_mm)
        # measured on the closing law for the others
        u_end = self.full_closing_travel_mm()
        s0 = self.close(0.02 * u_end)
        s1 = self.close(0.35 * u_end)
        dq1 = s1.q_rad[0] - s0.q_rad[0]
        dq2 = s1.q_rad[1] - s0.q_rad[1]
        return math.inf if abs(dq1) < 1e-12 else dq2 / dq1

    # ---------------------------------------------------------------- dynamics (simulation)

    def branch_tensions(self, u_mm: float, q_rad: np.ndarray) -> tuple[float, np.ndarray]:
        """Elastic tendon network: tendon force at the motor [N] and joint torques [N·mm].

        `u_mm` is the tendon length the motor has wound. Every element is a linear spring that goes
        slack instead of pushing; the floating pulley and the knot are massless and settle at once.
        """
        f, tau1, tau2 = self.branch_tensions_scalar(float(u_mm), float(q_rad[0]), float(q_rad[1]))
        return f, np.array([tau1, tau2])

    def branch_tensions_scalar(self, u_mm: float, q1: float, q2: float) -> tuple[float, float, float]:
        """`branch_tensions` on plain floats, (f_n, tau1_nmm, tau2_nmm): the simulation calls it every step."""
        q1, q2 = q1 - self.q_open_rad[0], q2 - self.q_open_rad[1]
        kt = self.tendon_stiffness_n_per_mm
        r1, r2, r12 = self.r1_mm, self.r2_mm, self.r12_mm
        if self.name == "movable_pulley":
            f = kt * max(u_mm - 0.5 * (r1 * q1 + r2 * q2), 0.0)
            return f, r1 * f / 2, r2 * f / 2
        if self.name == "sequential":
            f = kt * max(u_mm - (r1 * q1 + r2 * q2), 0.0)
            return f, r1 * f, r2 * f
        kb = _BRANCH_STIFFNESS_RATIO * kt
        k_b1 = kb if self.name == "coupled" else 1.0 / (1.0 / kb + 1.0 / self.spring_tendon_n_per_mm)
        s1, s2 = r1 * q1, r12 * q1 + r2 * q2  # take-up of each branch
        y = _knot_position(u_mm, kt, s1, s2, k_b1, kb)
        fb1 = k_b1 * max(y - s1, 0.0)
        fb2 = kb * max(y - s2, 0.0)
        f = kt * max(u_mm - y, 0.0)
        return f, r1 * fb1 + r12 * fb2, r2 * fb2

    # ---------------------------------------------------------------- quasi-static closing law

    def close(
        self,
        travel_mm: float,
        blocked: tuple[bool, bool] = (False, False),
        q_blocked: tuple[float, float] = (0.0, 0.0),
    ) -> ClosingState:
        """Joint angles after `travel_mm` of tendon, with links held by contact where `blocked`.

        A blocked link keeps its angle (the contact takes the extra torque). Returns `stalled` when
        the travel cannot be taken up: then the angles are the last reachable ones. Angles in and
        out are joint angles q; the laws below work on θ = q - q_open.
        """
        u = max(float(travel_mm), 0.0)
        theta_b = self._theta(float(q_blocked[0]), float(q_blocked[1]))
        if self.name in ("movable_pulley", "sequential"):
            st = self._close_differential(u, blocked, theta_b)
        elif self.name == "coupled":
            st = self._close_coupled(u, blocked, theta_b)
        else:
            st = self._close_spring_tendon(u, blocked, theta_b)
        if self.q_open_rad == (0.0, 0.0):
            return st
        o1, o2 = self.q_open_rad
        return dataclasses.replace(st, q_rad=(st.q_rad[0] + o1, st.q_rad[1] + o2))

    def full_closing_travel_mm(self) -> float:
        """Travel that brings the free finger to its stops (or to where it can go no further)."""
        if self.name == "coupled":
            ratio = coupled_ratio(self.r1_mm, self.r12_mm, self.r2_mm)
            q1_end = min(self.range_rad[0], self.range_rad[1] / ratio if ratio > 0 else math.inf)
            return self.r1_mm * q1_end
        if self.name == "spring_tendon":
            return self.r12_mm * self.range_rad[0] + self.r2_mm * self.range_rad[1]
        return self.tendon_travel_mm(np.array(self.q_max_rad))

    def _close_differential(self, u: float, blocked, q_blocked) -> ClosingState:
        c = 0.5 if self.name == "movable_pulley" else 1.0
        r = np.array([self.r1_mm, self.r2_mm])
        k = np.array(self.k_nmm_per_rad)
        p = np.array(self.preload_rad)
        qmax = np.array(self.range_rad)
        fixed = np.array(blocked, dtype=bool)
        qb = np.clip(np.array(q_blocked, dtype=float), 0.0, qmax)

        def angles(f: float) -> np.ndarray:
            q = np.clip((c * r * f - k * p) / k, 0.0, qmax)
            return np.where(fixed, qb, q)

        def travel(f: float) -> float:
            return float(c * np.dot(r, angles(f)))

        # breakpoints of the piecewise-linear travel(f): where a free joint leaves 0 or meets its stop
        bps = sorted({0.0, *(k * p / (c * r)), *(k * (qmax + p) / (c * r))})
        if fixed.all() or u > travel(bps[-1]) + 1e-12:
            f_top = bps[-1]
            q = angles(f_top)
            free_moving = (~fixed) & (q < qmax - 1e-12)
            stalled = bool(fixed.all() or not free_moving.any())
            return ClosingState(u, (float(q[0]), float(q[1])), f_top if not fixed.all() else math.inf,
                                _flags(q >= qmax - 1e-12), stalled)
        if u <= travel(0.0):
            q = angles(0.0)
            return ClosingState(u, (float(q[0]), float(q[1])), 0.0, _flags(q >= qmax), False)
        lo = 0.0
        for hi in bps[1:]:
            t_lo, t_hi = travel(lo), travel(hi)
            if t_hi >= u:
                f = lo if t_hi - t_lo < 1e-15 else lo + (u - t_lo) * (hi - lo) / (t_hi - t_lo)
                q = angles(f)
                return ClosingState(u, (float(q[0]), float(q[1])), float(f),
                                    _flags(q >= qmax - 1e-12), False)
            lo = hi
        raise AssertionError("unreachable: travel beyond the last breakpoint was handled above")

    def _close_coupled(self, u: float, blocked, q_blocked) -> ClosingState:
        ratio = coupled_ratio(self.r1_mm, self.r12_mm, self.r2_mm)
        qmax = np.array(self.range_rad)
        if any(blocked):
            # a non-stretchable network: one blocked link stops both (paper §II after eq. 4)
            i = 0 if blocked[0] else 1
            q1 = q_blocked[0] if i == 0 else q_blocked[1] / ratio
            q = np.array([q1, ratio * q1])
            return ClosingState(u, (float(q[0]), float(q[1])), math.inf, (False, False), True)
        u_end = self.full_closing_travel_mm()
        stalled = u > u_end + 1e-12
        q1 = min(u, u_end) / self.r1_mm
        q = np.array([q1, ratio * q1])
        k = np.array(self.k_nmm_per_rad)
        tau_spring = k * (q + np.array(self.preload_rad))
        f2 = tau_spring[1] / self.r2_mm
        f1 = max((tau_spring[0] - self.r12_mm * f2) / self.r1_mm, 0.0)
        return ClosingState(u, (float(q[0]), float(q[1])), float(f1 + f2),
                            _flags(q >= qmax - 1e-12), stalled)

    def _close_spring_tendon(self, u: float, blocked, q_blocked) -> ClosingState:
        r1, r2, r12, ks = self.r1_mm, self.r2_mm, self.r12_mm, self.spring_tendon_n_per_mm
        k1, k2 = self.k_nmm_per_rad
        p1, p2 = self.preload_rad
        qmax1, qmax2 = self.range_rad
        stalled = False
        if blocked[1]:
            q2 = q_blocked[1]
            if blocked[0] or r12 <= 0:
                q1 = q_blocked[0] if blocked[0] else self._spring_tendon_q1_free(u, q2)
                return ClosingState(u, (float(q1), float(q2)), math.inf, (False, False), True)
            q1 = min(max((u - r2 * q2) / r12, 0.0), qmax1)
        elif blocked[0]:
            q1 = q_blocked[0]
            q2 = (u - r12 * q1) / r2
            if q2 > qmax2:
                q2, stalled = qmax2, True
        else:
            q1 = self._spring_tendon_q1_free(u, None)
            q2 = (u - r12 * q1) / r2
            if q2 > qmax2:
                q2, stalled = qmax2, True
                u = r12 * q1 + r2 * q2
        q2 = max(q2, 0.0)
        f2 = k2 * (q2 + p2) / r2
        f1 = ks * max(u - r1 * q1, 0.0)
        return ClosingState(u, (float(q1), float(q2)), float(f1 + f2),
                            (bool(q1 >= qmax1 - 1e-12), bool(q2 >= qmax2 - 1e-12)), stalled)

    def _spring_tendon_q1_free(self, u: float, q2_fixed: float | None) -> float:
        r1, r2, r12, ks = self.r1_mm, self.r2_mm, self.r12_mm, self.spring_tendon_n_per_mm
        k1, k2 = self.k_nmm_per_rad
        p1, p2 = self.preload_rad
        # joint 1: r1 ks (u - r1 q1) + r12 f2 = k1 (q1 + p1), f2 = k2 (q2 + p2) / r2, q2 = (u - r12 q1)/r2
        num = r1 * ks * u + r12 * k2 * (u / r2 + p2) / r2 - k1 * p1
        den = r1 * r1 * ks + k1 + r12 * r12 * k2 / (r2 * r2)
        return float(min(max(num / den, 0.0), self.range_rad[0]))


def _flags(mask: np.ndarray) -> tuple[bool, bool]:
    return (bool(mask[0]), bool(mask[1]))


def _knot_position(u: float, kt: float, s1: float, s2: float, k1: float, k2: float) -> float:
    """Position of a massless knot pulled by the motor tendon (kt) and held by two slack-able branches.

    Branch i becomes taut once the knot passes its take-up s_i; the balance
    kt (u - y) = sum k_i (y - s_i)+ is piecewise linear in y and has one solution.
    """
    (s_lo, k_lo), (s_hi, k_hi) = sorted(((s1, k1), (s2, k2)), key=lambda sk: sk[0])
    if u <= s_lo:
        return u
    y = (kt * u + k_lo * s_lo) / (kt + k_lo)
    if y <= s_hi:
        return y
    return (kt * u + k_lo * s_lo + k_hi * s_hi) / (kt + k_lo + k_hi)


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
