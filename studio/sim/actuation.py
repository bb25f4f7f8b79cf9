"""Per-step actuation of one finger: DC gearmotor state, elastic tendon network, joint torques (SI out).

The motor winds tendon on its spool; the spool angle and speed are state, integrated each physics
step from the motor's torque-speed line (clipped at the driver's current limit) minus the tendon
load. The tendon is the mechanism model's stiff elastic network (`FingerMechanism.branch_tensions`),
so its tension comes from the winding minus the take-up of the joints and the motor stops by
itself when the tension reaches stall (docs/physics.md: a speed-commanded motor against a stiff
tendon chatters; this formulation does not). Inputs are joint angles [rad] and speeds [rad/s]; outputs
are joint torques [N·m]. Internally the mechanism's mm / N·mm units are used.
"""

from __future__ import annotations

from dataclasses import dataclass

from studio.design import GripperDesign
from studio.gearmotor import GEARBOX_VISCOUS_RATIO, ROTOR_INERTIA_KG_M2, SPOOL_INERTIA_KG_M2
from studio.mechanism import FingerMechanism, MotorModel


@dataclass
class MotorState:
    """Spool angle [rad] (tendon wound = spool radius × angle) and speed [rad/s]."""

    angle_rad: float = 0.0
    speed_rad_s: float = 0.0
    torque_nmm: float = 0.0


class FingerDrive:
    """One finger's motor + tendon + springs + damping, stepped explicitly at the physics rate.

    Args:
        design: the gripper design (motor, spool, springs, damping, tendon).
        mechanism: the tendon network name (defaults to the design's).
        dt_s: the physics time step.
    """

    def __init__(self, design: GripperDesign, mechanism: str | None, dt_s: float) -> None:
        self.mech = FingerMechanism.from_design(design, mechanism)
        self.motor = MotorModel.from_design(design)
        self.dt_s = float(dt_s)
        gear = design.motor_gear_ratio
        self.inertia_kg_m2 = ROTOR_INERTIA_KG_M2 * gear * gear + SPOOL_INERTIA_KG_M2
        m = self.motor
        # everything below in N·m, rad/s, m
        self._tau_stall = m.stall_torque_nmm * 1e-3
        self._w0 = m.no_load_speed_rad_s
        self._slope = self._tau_stall / self._w0  # back-EMF damping of the line [N·m·s/rad]
        self._tau_limit = min(m.stall_torque_nmm, m.force_limit_n * m.spool_radius_mm) * 1e-3
        self._b = GEARBOX_VISCOUS_RATIO * self._slope
        self._rs_mm = m.spool_radius_mm
        self._k1, self._k2 = self.mech.k_nmm_per_rad
        # spring twist at q: preload at the open stop plus the flexion from it
        self._p1 = self.mech.preload_rad[0] - self.mech.q_open_rad[0]
        self._p2 = self.mech.preload_rad[1] - self.mech.q_open_rad[1]
        self._c = design.joint_damping_nmms_per_rad * 1e-3  # N·m·s/rad
        self.state = MotorState()
        self.command = 1.0  # +1 close (wind), -1 open (unwind), 0 off
        self.tendon_force_n = 0.0

    @property
    def wound_mm(self) -> float:
        return self._rs_mm * self.state.angle_rad

    @property
    def max_force_n(self) -> float:
        return self._tau_limit * 1e3 / self._rs_mm

    @property
    def no_load_speed_rad_s(self) -> float:
        return self._w0

    def carriage_mm(self) -> float:
        """Where the motor tendon's far end is (the floating pulley / knot): wound minus stretch."""
        kt = self.mech.tendon_stiffness_n_per_mm
        return self.wound_mm - self.tendon_force_n / kt

    def current_a(self) -> float:
        return self.motor.current_a(abs(self.state.torque_nmm))

    def step(self, q1: float, q2: float, qd1: float, qd2: float) -> tuple[float, float]:
        """Advance the motor one step; return the two joint torques [N·m] to apply this step."""
        st = self.state
        f, t1, t2 = self.mech.branch_tensions_scalar(self._rs_mm * st.angle_rad, q1, q2)
        self.tendon_force_n = f
        load = f * self._rs_mm * 1e-3  # tendon torque on the spool [N·m]
        dt, J = self.dt_s, self.inertia_kg_m2
        w = st.speed_rad_s
        cmd = self.command
        # The line's speed term is stiff (J / slope ≈ 0.2 ms < dt): integrate it implicitly.
        # Electrical torque cmd·τs − (slope − b)·ω is clipped by the driver; the gearbox's −b·ω is not.
        b = self._b
        w_new = (J * w + dt * (cmd * self._tau_stall - load)) / (J + dt * self._slope)
        tau_e = cmd * self._tau_stall - (self._slope - b) * w_new
        if tau_e > self._tau_limit or tau_e < -self._tau_limit:
            tau_e = self._tau_limit if tau_e > 0 else -self._tau_limit
            w_new = (J * w + dt * (tau_e - load)) / (J + dt * b)
        tau = tau_e - b * w_new
        angle = st.angle_rad + dt * w_new
        if angle < 0.0:  # the spool's unwound stop: the tendon cannot be paid out further
            angle, w_new = 0.0, max(w_new, 0.0)
        st.angle_rad, st.speed_rad_s, st.torque_nmm = angle, w_new, tau * 1e3
        # joint torques [N·m]: tendon minus spiral springs minus viscous damping
        tau1 = (t1 - self._k1 * (q1 + self._p1)) * 1e-3 - self._c * qd1
        tau2 = (t2 - self._k2 * (q2 + self._p2)) * 1e-3 - self._c * qd2
        return tau1, tau2
