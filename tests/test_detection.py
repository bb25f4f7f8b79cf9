"""Scoring the grasp-state estimator against a trajectory's truth, the sweep, and the CLI around it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from studio.cli import main
from studio.design import GripperDesign
from studio.detection import close_end_index, score_trial, summarise, sweep_sensors
from studio.planar import FingerGeometry
from studio.sensing import EstimatorParams
from studio.sim.signals import MOTOR_ENCODER_COUNTS_PER_TURN, spool_angle_rad
from studio.sim.trajectory import Trajectory

DT = 0.01
BODIES = ["palm", "object"]


def synthetic_trial(outcome: str = "held", touch_s: float = 0.3, truth_links: tuple[bool, bool] = (False, True),
                    lift_s: float = 0.6, duration_s: float = 1.0) -> Trajectory:
    """Two distal links close at 100°/s from 0.1 s and stop at 20° at `touch_s`; the palm rises from
    `lift_s`. The truth says the links in `truth_links` touch from `touch_s`, at mid-link."""
    design = GripperDesign()
    p = EstimatorParams.from_design(design)
    t = np.arange(DT, duration_s + 1e-9, DT)
    T = len(t)
    q = np.zeros((T, 2, 2))
    q[:, :, 0] = p.open_stop_rad[0]  # the proximals rest on their open stops
    q[:, :, 1] = np.radians(np.clip((t - 0.1) * 100.0, 0.0, 20.0))[:, None]
    current = np.where(t < 0.1, 0.0, 0.01 + np.clip((t - touch_s) / 0.1, 0.0, 1.0) * p.limit_current_a)
    current = np.repeat(current[:, None], 2, axis=1)
    force = current * p.tendon_n_per_a
    carriage = 0.5 * design.distal_pulley_radius_mm * q[:, :, 1]
    positions = np.zeros((T, 2, 3))
    positions[:, 0, 2] = np.where(t > lift_s, (t - lift_s) * 0.1, 0.0)
    wxyz = np.zeros((T, 2, 4))
    wxyz[..., 0] = 1.0
    cforce = np.zeros((T, 2, 2))
    cpoint = np.full((T, 2, 2, 3), np.nan)
    for i in range(2):
        geom = FingerGeometry.from_design(design, i)
        for j in range(2):
            if truth_links[j]:
                cforce[t >= touch_s, i, j] = 3.0
                start, d, n, length = geom.link_frames(q[-1, i])[j]
                pt = start + 0.5 * length * d + 0.5 * design.link_thickness_mm * n
                cpoint[:, i, j] = np.array([pt[0], 0.0, pt[1]]) * 1e-3 + positions[:, 0]
    return Trajectory(
        t_s=t, body_names=BODIES, positions_m=positions, wxyz=wxyz, q_rad=q, tendon_force_n=force,
        carriage_mm=carriage, motor_speed_rad_s=np.zeros((T, 2)), motor_current_a=current,
        contact_force_n=cforce, contact_point_m=cpoint, palm_contact_force_n=np.zeros(T), sensor_q_rad=q.copy(),
        first_contact_t_s=np.full((2, 2), np.nan), first_contact_m=np.full((2, 2, 3), np.nan), outcome=outcome,
        reason="synthetic", metadata={"design": design.to_dict(), "mechanism": design.mechanism, "seed": 0,
                                      "object": "synthetic", "trial": "lift", "record_period_s": DT})


def test_a_trial_the_estimator_reads_right_scores_full_precision_recall_and_a_one_window_delay():
    traj = synthetic_trial()
    s = score_trial(traj)
    assert s.agrees and s.estimated == "held"
    assert s.close_end_t_s == pytest.approx(0.6)
    assert s.event[:, 1].tolist() == [[1, 0, 0], [1, 0, 0]] and s.event[:, 0].sum() == 0
    assert np.all(s.delay_ms[:, 1] > 0) and np.all(s.delay_ms[:, 1] <= 1e3 * (0.05 + 2 * DT))
    # the truth's contact points are where the estimator assumes them: no width error
    assert s.width_error_mm == pytest.approx(0.0, abs=1e-6)


def test_a_contact_the_estimator_misses_lowers_recall_and_a_wrong_outcome_enters_the_confusion_matrix():
    traj = synthetic_trial(outcome="dropped", truth_links=(True, True))
    rep = summarise([score_trial(traj), score_trial(synthetic_trial())])
    assert rep.links["finger_0_proximal"]["recall"] == 0.0
    assert rep.links["finger_0_distal"]["precision"] == 1.0
    assert rep.confusion["slipped"]["held"] == 1 and rep.confusion["held"]["held"] == 1
    assert rep.agreement_ratio == 0.5 and rep.held_agreement_ratio == 0.5  # slipped is not held
    assert rep.disagreements[0]["simulator"] == "dropped"


def test_closing_ends_where_the_palm_starts_to_rise():
    assert close_end_index(synthetic_trial(lift_s=0.45)) == 44
    assert close_end_index(synthetic_trial(lift_s=5.0)) == 99


def test_the_spool_angle_is_the_wound_tendon_over_the_spool_radius_in_motor_encoder_counts():
    traj = synthetic_trial()
    d = GripperDesign()
    angle = spool_angle_rad(traj, d)
    exact = (traj.carriage_mm + traj.tendon_force_n / d.tendon_stiffness_n_per_mm) / d.spool_radius_mm
    count = 2 * math.pi / (MOTOR_ENCODER_COUNTS_PER_TURN * d.motor_gear_ratio)
    assert np.max(np.abs(angle - exact)) <= count / 2 + 1e-12
    assert np.allclose(np.round(angle / count), angle / count)


def test_a_slower_encoder_in_the_sweep_detects_the_same_contacts_later():
    rows = sweep_sensors([synthetic_trial(lift_s=1.2, duration_s=1.5)], values={"sensor_rate_hz": (200.0, 10.0)})
    fast, slow = rows
    assert fast["agreement_ratio"] == 1.0 and fast["contact_recall"] == 1.0
    assert slow["contact_recall"] == 1.0
    assert slow["delay_median_ms"] >= fast["delay_median_ms"] + 100.0


@pytest.mark.slow
def test_studio_sensing_scores_a_real_close_trial_and_simulate_json_carries_the_estimator(capsys):
    # at the default (splayed) open stops: the ball rolls between the distals, one of them runs on to its
    # flexion stop while it still presses the ball (its proximal stays pushed back on the open stop)
    assert main(["sensing", "--objects", "tennis_ball", "--trial", "close", "--workers", "0", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["num_trials"] == 1 and data["confusion"]["held"]["held"] == 1
    assert data["links"]["finger_0_distal"]["recall"] == 1.0
    assert main(["simulate", "--object", "tennis_ball", "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    assert sim["estimator"]["simulator_outcome"] == sim["outcome"] and sim["estimator"]["agrees"] is True


def test_the_sweep_draws_as_a_png_with_a_column_per_encoder_field():
    from studio.sensing_plot import sweep_png

    rows = sweep_sensors([synthetic_trial(lift_s=1.2, duration_s=1.5)],
                         values={"sensor_rate_hz": (200.0, 10.0), "sensor_noise_deg": (0.1, 2.0)})
    png = sweep_png(rows, {"sensor_rate_hz": 200.0, "sensor_noise_deg": 0.1}, "title")
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    width = int.from_bytes(png[16:20], "big")
    assert width == 2 * 420  # two fields, 4.2 in at 100 dpi each


def test_studio_sensing_plot_needs_the_sweep_and_a_png_name(capsys, tmp_path):
    assert main(["sensing", "--plot", str(tmp_path / "s.png"), "--workers", "0"]) == 2
    assert "--sweep" in capsys.readouterr().err
    assert main(["sensing", "--sweep", "--plot", str(tmp_path / "s.svg"), "--workers", "0"]) == 2
    assert ".png" in capsys.readouterr().err


def test_studio_sensing_refuses_an_unknown_object_and_zero_seeds_with_exit_2(capsys):
    assert main(["sensing", "--objects", "anvil", "--workers", "0"]) == 2
    assert "anvil" in capsys.readouterr().err
    assert main(["sensing", "--seeds", "0", "--workers", "0"]) == 2
    assert "--seeds" in capsys.readouterr().err


def test_the_replay_plots_and_outcome_show_the_sensors_view_beside_the_simulators():
    from studio.session import format_outcome, trajectory_series

    traj = synthetic_trial()
    labels, values = trajectory_series(traj)["Contacts: simulator vs sensors"]
    assert labels[2:4] == ["finger 0 distal simulator", "finger 0 distal sensors"]
    assert values.shape == (len(traj.t_s), 8)
    assert values[-1, 2] == 1.0 and values[-1, 3] == 1.0 and values[0].sum() == 0.0
    assert "Sensors say **held** (agrees with the simulator" in format_outcome(traj)
    wrong = synthetic_trial(outcome="dropped")
    assert "**disagrees**" in format_outcome(wrong)
