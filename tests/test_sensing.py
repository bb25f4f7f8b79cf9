"""The grasp-state estimator on hand-made signal traces: stops, noise at the still band, slips."""

from __future__ import annotations

import math

import numpy as np
import pytest

from studio.design import GripperDesign
from studio.planar import FingerGeometry
from studio.sensing import EstimatorParams, GraspEstimator, GripperSignals, SensingError, run_estimator

DT = 0.01
MOTOR_ON_S = 0.1
STOP_S = 0.3


@pytest.fixture(scope="module")
def params() -> EstimatorParams:
    return EstimatorParams.from_design(GripperDesign())


@pytest.fixture(scope="module")
def parallel() -> EstimatorParams:
    """Open stops at parallel: there the distals alone close onto each other (at 78°); from the splayed
    default open stop the proximals must close too before the fingers can meet."""
    return EstimatorParams.from_design(GripperDesign(proximal_open_stop_deg=0.0))


def closing_trace(p: EstimatorParams, stop_deg: tuple[float, float] | None = (20.0, 20.0), duration_s: float = 1.0,
                  speed_deg_s: float = 100.0) -> dict[str, np.ndarray]:
    """Both distal links close at a constant speed from MOTOR_ON_S and stop at `stop_deg` (None: close
    on to 78°, where the simulated fingers meet); the proximals stay at their open stop. Once a finger stops,
    its motor current ramps to the limit in 0.1 s; while it moves it draws a small free current."""
    t = np.arange(0.0, duration_s + 1e-9, DT)
    q = np.zeros((len(t), 2, 2))
    q[:, :, 0] = p.open_stop_rad[0]
    current = np.zeros((len(t), 2))
    spool = np.zeros((len(t), 2))
    free_a = 0.05 * p.limit_current_a
    for i in range(2):
        end = 78.0 if stop_deg is None else stop_deg[i]
        ang = np.clip((t - MOTOR_ON_S) * speed_deg_s, 0.0, end)
        q[:, i, 1] = np.radians(ang)
        t_stop = MOTOR_ON_S + end / speed_deg_s
        current[:, i] = np.where(t < MOTOR_ON_S, 0.0, free_a + np.clip((t - t_stop) / 0.1, 0.0, 1.0)
                                 * (p.limit_current_a - free_a))
        spool[:, i] = q[:, i, 1] * 0.5 * 6.0 / p.spool_radius_mm
    return {"t": t, "q": q, "current": current, "spool": spool}


def signals(tr: dict[str, np.ndarray]) -> GripperSignals:
    return GripperSignals(tr["t"], tr["q"], tr["current"], tr["spool"])


def test_a_link_that_stops_on_the_object_is_in_contact_from_one_still_window_later(params):
    run = run_estimator(params, signals(closing_trace(params)))
    e = run.estimate
    assert e.outcome == "held"
    assert e.contact_at_grasp.tolist() == [[False, True], [False, True]]
    # it stopped at STOP_S; the estimator knows it once a whole still window has passed
    assert e.stopped_t_s[0, 1] == pytest.approx(STOP_S, abs=DT + 1e-9)
    assert STOP_S < e.contact_t_s[0, 1] <= STOP_S + params.still_window_s + 2 * DT
    assert math.isnan(e.stopped_t_s[0, 0]) and math.isnan(e.contact_t_s[0, 0])  # the proximal never moved
    k = int(round(0.25 / DT))
    assert not run.contacts[k].any() and run.contacts[-1, :, 1].all()


def test_the_width_comes_from_the_stop_angles_through_the_planar_kinematics(params):
    e = run_estimator(params, signals(closing_trace(params))).estimate
    design = GripperDesign()
    geom = FingerGeometry.from_design(design, 1)
    start, d, n, length = geom.link_frames(np.array([params.open_stop_rad[0], np.radians(20.0)]))[1]
    x1 = (start + 0.5 * length * d + 0.5 * design.link_thickness_mm * n)[0]
    assert e.width_mm == pytest.approx(2 * x1, abs=1e-6)
    assert e.position_mm[0] == pytest.approx(0.0, abs=1e-6)
    # a finger that stops 10° further in makes the estimate narrower
    narrower = run_estimator(params, signals(closing_trace(params, (30.0, 30.0)))).estimate
    assert narrower.width_mm < e.width_mm - 5.0


@pytest.mark.parametrize(("ratio", "held"), [(0.49, True), (0.51, False)])
def test_reading_noise_just_inside_the_still_band_keeps_the_contact_and_just_outside_loses_it(params, ratio, held):
    tr = closing_trace(params)
    after = tr["t"] > STOP_S
    wobble = np.where(np.arange(len(tr["t"])) % 2 == 0, 1.0, -1.0) * ratio * params.still_band_rad
    tr["q"][after, :, 1] += wobble[after, None]
    e = run_estimator(params, signals(tr)).estimate
    assert (e.outcome == "held") is held
    assert bool(e.contact_at_grasp[:, 1].all()) is held


def test_fingers_that_close_onto_each_other_are_an_empty_close_not_a_contact(parallel):
    run = run_estimator(parallel, signals(closing_trace(parallel, None, duration_s=1.5)))
    assert run.estimate.outcome == "empty"
    assert not run.contacts.any()


def test_a_proximal_pushed_back_onto_its_open_stop_is_not_a_contact_but_a_pressed_distal_there_is(params):
    tr = closing_trace(params, (0.0, 0.0))  # an object already against both distals at the start
    e = run_estimator(params, signals(tr)).estimate
    assert e.contact_at_grasp.tolist() == [[False, True], [False, True]]
    assert e.outcome == "held"


def test_the_open_stop_is_the_designs_a_proximal_pressed_between_a_splayed_stop_and_parallel_is_a_contact(params):
    assert params.open_stop_rad[0] == pytest.approx(math.radians(GripperDesign().proximal_open_stop_deg))
    assert params.open_stop_rad[0] < -params.open_band_rad  # the default splays: the stop is not at q = 0
    tr = closing_trace(params)
    stop_rad = math.radians(-5.0)  # an object against both proximals 15° in from the splayed stop
    tr["q"][:, :, 0] = np.clip(params.open_stop_rad[0] + (tr["t"] - MOTOR_ON_S)[:, None] * math.radians(100.0),
                               params.open_stop_rad[0], stop_rad)
    e = run_estimator(params, signals(tr)).estimate
    assert e.contact_at_grasp.tolist() == [[True, True], [True, True]]
    assert e.outcome == "held"
    # the spring is at its preload at the open stop, not at q = 0: it needs little tension there
    k, pre = params.spring_nmm_per_rad[0], params.spring_preload_rad[0]
    at_stop_n = params.free_tension_n(0, params.open_stop_rad[0])
    assert at_stop_n == pytest.approx(k * pre / params.tendon_torque_nmm_per_n[0])


def test_links_held_by_the_other_finger_are_no_contact_even_the_proximals(params):
    # an empty close from the splayed stops: the distals reach their flexion stops and the proximals
    # stop at 0°, held there by the other finger's distal (the library's too-tall box, lifted in the air)
    tr = closing_trace(params, (90.0, 90.0), duration_s=1.5)
    ramp = np.clip((tr["t"] - MOTOR_ON_S) / 0.9, 0.0, 1.0)
    tr["q"][:, :, 0] = (params.open_stop_rad[0] * (1.0 - ramp))[:, None]
    run = run_estimator(params, signals(tr))
    assert run.estimate.outcome == "empty"
    assert not run.contacts.any()


def test_a_distal_on_its_flexion_stop_is_on_the_object_when_its_proximal_is_pushed_back_under_load(params):
    # the distals wrap on to their flexion stops around a small object while the proximals stay on
    # the open stops: the object pushes the fingers open, so the distals press on it
    run = run_estimator(params, signals(closing_trace(params, (90.0, 90.0), duration_s=1.5)))
    assert run.estimate.outcome == "held"
    assert run.estimate.contact_at_grasp.tolist() == [[False, True], [False, True]]


def test_one_motor_dipping_while_the_other_stays_at_the_limit_is_the_object_rolling_not_a_slip(params):
    tr = closing_trace(params, duration_s=1.5)
    dip = (tr["t"] >= 1.0) & (tr["t"] < 1.3)
    tr["current"][dip, 1] = 0.3 * params.limit_current_a  # finger 1 winds on while the object rolls
    assert run_estimator(params, signals(tr)).estimate.outcome == "held"
    tr["current"][dip, 0] = 0.3 * params.limit_current_a  # both unloaded at once: the object left
    assert run_estimator(params, signals(tr)).estimate.outcome == "slipped"


def test_a_grasp_whose_tendons_go_slack_during_the_lift_has_slipped(params):
    tr = closing_trace(params, duration_s=1.5)
    drop = tr["t"] >= 1.0
    tr["current"][drop] = 0.02 * params.limit_current_a
    tr["q"][drop, :, 1] += np.radians(np.clip((tr["t"][drop, None] - 1.0) * 200.0, 0.0, 40.0))
    e = run_estimator(params, signals(tr)).estimate
    assert e.outcome == "slipped"
    assert 1.0 <= e.slip_t_s <= 1.0 + params.slip_confirm_s + DT
    assert "current" in e.reason


def test_both_spools_winding_on_is_a_slip_but_one_finger_winding_alone_is_the_object_rolling(params):
    tr = closing_trace(params, duration_s=1.5)
    late = tr["t"] >= 1.0
    ramp = np.clip((tr["t"] - 1.0) * 10.0, 0.0, 3.0)  # up to 3 mm of tendon, over 0.3 s
    rolled = {k: v.copy() for k, v in tr.items()}
    rolled["spool"][late, 1] += ramp[late] / params.spool_radius_mm
    rolled["spool"][late, 0] -= ramp[late] / params.spool_radius_mm
    assert run_estimator(params, signals(rolled)).estimate.outcome == "held"
    tr["spool"][late] += (ramp[late] / params.spool_radius_mm)[:, None]
    e = run_estimator(params, signals(tr)).estimate
    assert e.outcome == "slipped" and "spools" in e.reason
    assert e.slip_t_s == pytest.approx(1.0 + params.slip_travel_mm / 10.0, abs=2 * DT)


def test_contact_lost_during_closing_is_an_ejection(parallel):
    tr = closing_trace(parallel, duration_s=1.5)
    # the object is pushed out at 0.37 s, before the motors stall: both distals close on freely to
    # where the fingers meet, and only then do the currents rise to the limit
    push_s = 0.37
    late = tr["t"] >= push_s
    tr["q"][late, :, 1] = np.radians(np.clip(20.0 + (tr["t"][late, None] - push_s) * 100.0, 0.0, 78.0))
    free = 0.05 * parallel.limit_current_a
    t_meet = push_s + 58.0 / 100.0
    tr["current"][late] = (free + np.clip((tr["t"][late] - t_meet) / 0.1, 0.0, 1.0)
                           * (parallel.limit_current_a - free))[:, None]
    run = run_estimator(parallel, signals(tr))
    assert run.estimate.outcome == "ejected"
    assert run.contacts[int(round(0.36 / DT))].all(axis=0)[1] and not run.contacts[-1].any()


def test_the_stall_decides_the_grasp_once_both_motors_sit_at_the_current_limit(params):
    est = GraspEstimator(params)
    q = np.radians([[0.0, 20.0], [0.0, 20.0]])
    for k in range(40):
        est.step(k * DT, q, np.array([params.limit_current_a, 0.5 * params.limit_current_a]), np.zeros(2))
    assert est.phase == "closing"
    for k in range(40, 40 + params.window_ticks(params.stall_window_s)):
        est.step(k * DT, q, np.full(2, params.limit_current_a), np.zeros(2))
    assert est.phase == "holding" and est.estimate().outcome == "held"


def test_the_thresholds_follow_the_sensor_a_noisier_or_slower_encoder_widens_them():
    base = EstimatorParams.from_design(GripperDesign())
    noisy = EstimatorParams.from_design(GripperDesign(sensor_noise_deg=1.0))
    coarse = EstimatorParams.from_design(GripperDesign(sensor_resolution_bits=8, sensor_noise_deg=0.0))
    slow = EstimatorParams.from_design(GripperDesign(sensor_rate_hz=20.0))
    assert noisy.still_band_rad > 5 * base.still_band_rad
    assert coarse.still_band_rad == pytest.approx(2 * 2 * math.pi / 256)
    ideal = EstimatorParams.from_design(GripperDesign(sensor_resolution_bits=16, sensor_noise_deg=0.0))
    assert ideal.still_band_rad == pytest.approx(math.radians(0.5))  # the creep floor
    assert slow.still_window_s == pytest.approx(3 / 20.0) and base.still_window_s == pytest.approx(0.05)
    assert noisy.release_rad > base.release_rad


def test_signals_sampled_at_another_period_than_the_tick_are_refused(params):
    tr = closing_trace(params)
    tr["t"] = tr["t"] * 2
    with pytest.raises(SensingError, match="tick"):
        run_estimator(params, signals(tr))
    with pytest.raises(SensingError, match="motor_current_a"):
        GripperSignals(tr["t"], tr["q"], tr["current"][:-1], tr["spool"])
    with pytest.raises(SensingError, match="tick_s"):
        EstimatorParams.from_design(GripperDesign(), tick_s=0.0)
