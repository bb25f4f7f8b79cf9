"""Motor + tendon actuation model of the simulation: stall at the force limit, knot balance, no chatter."""

from __future__ import annotations

import numpy as np
import pytest

from studio.design import MECHANISMS, GripperDesign
from studio.mechanism import FingerMechanism
from studio.sim.actuation import FingerDrive


def _wind_against_blocked_joints(drive: FingerDrive, seconds: float) -> list[float]:
    forces = []
    for _ in range(int(seconds / drive.dt_s)):
        drive.step(0.2, 0.3, 0.0, 0.0)
        forces.append(drive.tendon_force_n)
    return forces


@pytest.mark.parametrize("mechanism", MECHANISMS)
def test_motor_winding_against_blocked_joints_stops_at_the_driver_force_limit(mechanism):
    drive = FingerDrive(GripperDesign(), mechanism, 1e-3)
    drive.command = 1.0
    forces = _wind_against_blocked_joints(drive, 4.0)
    assert forces[-1] == pytest.approx(drive.max_force_n, rel=1e-3)
    assert abs(drive.state.speed_rad_s) < 1e-4
    # the tension rises to the limit without ringing beyond it (docs/physics.md: no chattering motor line)
    assert max(forces) < drive.max_force_n * 1.02
    assert min(np.diff(forces[len(forces) // 2:])) > -1e-3


def test_stall_force_is_the_lower_of_motor_stall_and_driver_limit():
    weak = GripperDesign(tendon_force_limit_n=300.0)
    drive = FingerDrive(weak, None, 1e-3)
    assert drive.max_force_n == pytest.approx(drive.motor.stall_force_n)
    assert FingerDrive(GripperDesign(), None, 1e-3).max_force_n == pytest.approx(40.0)


def test_free_running_spool_reaches_the_no_load_speed_of_the_torque_line():
    drive = FingerDrive(GripperDesign(), None, 1e-3)
    drive.command = 1.0
    for _ in range(200):  # q large enough that the tendon stays slack
        drive.step(1.5, 1.5, 0.0, 0.0)
    assert drive.tendon_force_n == 0.0
    assert drive.state.speed_rad_s == pytest.approx(drive.no_load_speed_rad_s, rel=1e-3)


def test_unwinding_stops_at_the_spool_stop():
    drive = FingerDrive(GripperDesign(), None, 1e-3)
    drive.command = -1.0
    for _ in range(100):
        drive.step(0.0, 0.0, 0.0, 0.0)
    assert drive.state.angle_rad == 0.0
    assert drive.tendon_force_n == 0.0


@pytest.mark.parametrize("mechanism", ["coupled", "spring_tendon"])
def test_knot_of_the_tendon_network_balances_the_motor_tendon_against_the_branches(mechanism):
    mech = FingerMechanism.from_design(GripperDesign(), mechanism)
    rng = np.random.default_rng(3)
    for _ in range(200):
        u, q1, q2 = rng.uniform(0, 15), rng.uniform(0, 1.6), rng.uniform(0, 1.6)
        f, tau1, tau2 = mech.branch_tensions_scalar(u, q1, q2)
        vec_f, vec_tau = mech.branch_tensions(u, np.array([q1, q2]))
        assert (f, tau1, tau2) == (vec_f, vec_tau[0], vec_tau[1])
        # the branch forces implied by the torques add up to the motor tendon's force
        fb2 = tau2 / mech.r2_mm
        fb1 = (tau1 - mech.r12_mm * fb2) / mech.r1_mm
        assert fb1 >= -1e-12 and fb2 >= -1e-12
        assert fb1 + fb2 == pytest.approx(f, abs=1e-9)


def test_joint_torques_subtract_spring_and_damping_from_the_tendon():
    design = GripperDesign()
    drive = FingerDrive(design, "movable_pulley", 1e-3)
    tau1, tau2 = drive.step(0.1, 0.2, 1.0, -1.0)  # nothing wound yet: springs and damping only
    k1, k2 = drive.mech.k_nmm_per_rad
    p1, p2 = drive.mech.preload_rad
    o1, o2 = drive.mech.q_open_rad  # the preload is the spring's twist at the open stop
    c = design.joint_damping_nmms_per_rad * 1e-3
    assert tau1 == pytest.approx(-k1 * (0.1 - o1 + p1) * 1e-3 - c)
    assert tau2 == pytest.approx(-k2 * (0.2 - o2 + p2) * 1e-3 + c)
