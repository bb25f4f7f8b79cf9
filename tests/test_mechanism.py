"""Tendon networks (paper eq. 1-13), springs and motor, checked on numbers worked by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from studio.design import GripperDesign
from studio.mechanism import (
    FingerMechanism,
    MotorModel,
    bifurcation_forces,
    coupled_ratio,
    free_closing_ratio_movable_pulley,
    predict_ejection,
)


def mech(name, **changes):
    # the hand-worked numbers take the open stops at parallel (q = 0), as the paper draws them
    return FingerMechanism.from_design(GripperDesign(proximal_open_stop_deg=0.0).replace(**changes), name)


def test_each_bifurcation_halves_the_tendon_force_eq7():
    np.testing.assert_allclose(bifurcation_forces(8.0, 3), [4.0, 2.0, 1.0])


def test_movable_pulley_joint_torque_is_radius_times_half_the_force_eq9():
    m = mech("movable_pulley")
    np.testing.assert_allclose(m.joint_torques_nmm(10.0), [8.1 * 5.0, 6.0 * 5.0])


def test_sequential_single_tendon_puts_the_whole_force_on_each_pulley():
    m = mech("sequential")
    np.testing.assert_allclose(m.joint_torques_nmm(10.0), [81.0, 60.0])


def test_bifurcated_network_torque_sums_both_branches_eq8():
    m = mech("coupled", coupled_pass_radius_mm=2.0)
    # tau1 = r1 f/2 + r1² f/2 = (8.1 + 2) * 5, tau2 = r2 f/2
    np.testing.assert_allclose(m.joint_torques_nmm(10.0), [50.5, 30.0])


def test_coupled_ratio_is_eq4():
    assert coupled_ratio(8.0, 2.0, 4.0) == pytest.approx(1.5)
    m = mech("coupled", coupled_pass_radius_mm=2.0)
    s = m.close(3.0)
    assert s.q_rad[1] / s.q_rad[0] == pytest.approx((8.1 - 2.0) / 6.0)


def test_blocked_proximal_link_lets_distal_take_double_travel():
    m = mech("movable_pulley")
    du = 1.0
    a = m.close(4.0, (True, False), (0.3, 0.0))
    b = m.close(4.0 + du, (True, False), (0.3, 0.0))
    assert a.q_rad[0] == b.q_rad[0] == 0.3
    # branch take-up at the distal pulley: r2 dq2 = 2 du (paper eq. 13)
    assert 6.0 * (b.q_rad[1] - a.q_rad[1]) == pytest.approx(2 * du)


def test_blocked_distal_link_lets_proximal_take_double_travel():
    m = mech("movable_pulley")
    a = m.close(3.0, (False, True), (0.0, 0.4))
    b = m.close(3.5, (False, True), (0.0, 0.4))
    assert 8.1 * (b.q_rad[0] - a.q_rad[0]) == pytest.approx(2 * 0.5)


def test_movable_pulley_free_closing_takes_equal_branch_travel_only_when_springs_are_tuned():
    # tuned: r1²/k1 = r2²/k2 -> r1 dq1 = r2 dq2 = dl (paper eq. 10-11)
    tuned = mech("movable_pulley", proximal_spring_nmm_per_rad=20.0, distal_spring_nmm_per_rad=20.0 * (6 / 8.1) ** 2,
                 proximal_spring_preload_deg=0.0, distal_spring_preload_deg=0.0)
    s = tuned.close(2.0)
    assert 8.1 * s.q_rad[0] == pytest.approx(2.0, rel=1e-9)
    assert 6.0 * s.q_rad[1] == pytest.approx(2.0, rel=1e-9)
    # untuned springs: the split follows dq2/dq1 = (r2 k1)/(r1 k2)
    untuned = mech("movable_pulley", proximal_spring_nmm_per_rad=20.0, distal_spring_nmm_per_rad=40.0,
                   proximal_spring_preload_deg=0.0, distal_spring_preload_deg=0.0)
    s = untuned.close(2.0)
    assert s.q_rad[1] / s.q_rad[0] == pytest.approx((6.0 * 20.0) / (8.1 * 40.0))
    assert untuned.free_closing_ratio() == pytest.approx(free_closing_ratio_movable_pulley(8.1, 6.0, 20.0, 40.0))


def test_quasi_static_equilibrium_holds_for_free_links():
    m = mech("movable_pulley")
    s = m.close(5.0)
    tau = m.joint_torques_nmm(s.tendon_force_n)
    np.testing.assert_allclose(tau, m.spring_torques_nmm(np.array(s.q_rad)), rtol=1e-9)
    assert m.tendon_travel_mm(np.array(s.q_rad)) == pytest.approx(5.0)


def test_coupled_network_stops_both_links_when_one_is_blocked():
    m = mech("coupled")
    a = m.close(3.0, (True, False), (0.2, 0.27))
    b = m.close(6.0, (True, False), (0.2, 0.27))
    assert a.stalled and b.stalled and a.q_rad == b.q_rad


def test_sequential_distal_waits_until_the_proximal_is_blocked():
    m = mech("sequential")
    u_prox_full = 8.1 * math.radians(90)
    for u in np.linspace(0.1, 0.99 * u_prox_full, 7):
        assert m.close(u).q_rad[1] == 0.0
    blocked = m.close(3.0, (True, False), (0.2, 0.0))
    assert blocked.q_rad[1] > 0.0


def test_spring_tendon_follows_eq6_and_keeps_closing_the_distal_when_the_proximal_is_blocked():
    m = mech("spring_tendon", coupled_pass_radius_mm=1.0)
    s = m.close(4.0)
    delta = 4.0 - 8.1 * s.q_rad[0]  # elongation of the stretchable branch (eq. 5)
    assert delta > 0
    assert s.q_rad[1] == pytest.approx(delta / 6.0 + (8.1 - 1.0) / 6.0 * s.q_rad[0])
    a = m.close(4.0, (True, False), (0.3, 0.0))
    b = m.close(5.0, (True, False), (0.3, 0.0))
    assert b.q_rad[1] - a.q_rad[1] == pytest.approx(1.0 / 6.0)


def test_elastic_movable_pulley_network_splits_the_motor_force_in_half():
    m = mech("movable_pulley")
    f, tau = m.branch_tensions(3.0, np.array([0.1, 0.2]))
    x = 0.5 * (8.1 * 0.1 + 6.0 * 0.2)
    assert f == pytest.approx(50.0 * (3.0 - x))
    np.testing.assert_allclose(tau, [8.1 * f / 2, 6.0 * f / 2])
    assert m.branch_tensions(0.1, np.array([0.1, 0.2]))[0] == 0.0  # a slack tendon cannot push


def test_elastic_knot_network_holds_both_branches_taut_and_balances():
    m = mech("coupled")
    f, tau = m.branch_tensions(3.0, np.array([0.2, 0.2]))
    assert f > 0 and tau[0] > 0 and tau[1] > 0
    # torques = radius * branch tension, branch tensions sum to the motor tendon force
    assert tau[0] / 8.1 + tau[1] / 6.0 == pytest.approx(f, rel=1e-9)


def test_motor_line_with_motor_shaft_ratings_goes_through_the_gearbox():
    d = GripperDesign()
    m = MotorModel.from_design(d)
    assert m.stall_torque_nmm == pytest.approx(12.5 * 100 * 0.6)
    assert m.no_load_speed_rad_s == pytest.approx(1200 * 2 * math.pi / 60 / 100)
    assert m.stall_force_n == pytest.approx(750.0 / 5.0)
    assert m.max_force_n == 40.0  # the driver limit is lower
    assert m.torque_nmm(0.0) == pytest.approx(750.0)
    assert m.torque_nmm(m.no_load_speed_rad_s / 2) == pytest.approx(375.0)
    assert m.torque_nmm(2 * m.no_load_speed_rad_s) == 0.0
    assert m.current_a(375.0) == pytest.approx(0.375)


def test_motor_line_with_output_shaft_ratings_gives_the_weak_reading():
    m = MotorModel.from_design(GripperDesign(motor_rating_side="output_shaft"))
    assert m.stall_force_n == pytest.approx(12.5 / 5.0)
    assert m.max_force_n == pytest.approx(2.5)


def test_ejection_predictor_on_hand_worked_numbers():
    # tau' = (100, 20) N·mm, k1 = 20, k2 = 10, l1 = 50, q2 = 90°: F2 = 2, F1 = (100 - (0 + 10)*2)/20 = 4
    ok = predict_ejection(np.array([100.0, 20.0]), 20.0, 10.0, 50.0, math.pi / 2)
    assert ok.distal_force_n == pytest.approx(2.0) and ok.proximal_force_n == pytest.approx(4.0)
    assert not ok.ejects
    # q2 = 0: F1 = (100 - 60 * 2) / 20 = -1 -> the proximal lifts off
    bad = predict_ejection(np.array([100.0, 20.0]), 20.0, 10.0, 50.0, 0.0)
    assert bad.proximal_force_n == pytest.approx(-1.0) and bad.ejects
