"""MuJoCo as the second engine: the same Trajectory, the same verdict rules, the same replay."""

from __future__ import annotations

import json

import numpy as np
import pytest

from objects.library import get_object
from studio.cli import main
from studio.design import GripperDesign
from studio.errors import SimulationError, StudioError
from studio.session import Session
from studio.sim.crosscheck import cross_check
from studio.sim.outcome import CloseEvidence, LiftEvidence, classify_close, classify_lift
from studio.sim.trajectory import Trajectory
from studio.sim.trial import run_trial

DESIGN = GripperDesign()
ARRAYS = ("t_s", "positions_m", "wxyz", "q_rad", "tendon_force_n", "carriage_mm", "motor_speed_rad_s",
          "motor_current_a", "contact_force_n", "contact_point_m", "palm_contact_force_n", "sensor_q_rad",
          "first_contact_t_s", "first_contact_m")


@pytest.fixture(scope="module")
def both():
    ball = get_object("tennis_ball")
    return {e: run_trial(DESIGN, ball, "close", engine=e) for e in ("pybullet", "mujoco")}


def test_both_engines_give_the_same_trajectory_format(both):
    pb, mj = both["pybullet"], both["mujoco"]
    assert pb.body_names == mj.body_names
    for name in ARRAYS:
        a, b = getattr(pb, name), getattr(mj, name)
        assert a.shape[1:] == b.shape[1:], name
        assert a.dtype == b.dtype, name
    assert set(pb.summary()) == set(mj.summary())
    assert set(pb.metrics) <= set(mj.metrics)
    assert (pb.metadata["engine"], mj.metadata["engine"]) == ("pybullet", "mujoco")


def test_a_mujoco_trajectory_round_trips_through_npz_and_poses_unit_quaternions(both, tmp_path):
    mj = both["mujoco"]
    again = Trajectory.load(mj.save(tmp_path / "mj.npz"))
    assert again.same_as(mj)
    assert np.allclose(np.linalg.norm(mj.wxyz, axis=-1), 1.0)
    # the object rests on the table and the fingers close on it: the engines see the same scene
    assert mj.outcome == both["pybullet"].outcome == "held"


def test_mujoco_closes_the_fingers_and_winds_the_tendon_to_the_driver_limit(both):
    mj = both["mujoco"]
    assert mj.q_rad[-1, :, 1].min() > 0.1  # the distals wrap the ball (the proximals may be pushed back)
    assert mj.q_rad.min() > -0.02 and mj.metadata["max_joint_limit_violation_rad"] < 0.02
    assert mj.tendon_force_n[-1] == pytest.approx([DESIGN.tendon_force_limit_n] * 2, rel=0.05)
    assert (mj.carriage_mm[-1] > 0).all()
    assert np.isfinite(mj.first_contact_t_s).any()


def test_the_session_replays_a_mujoco_trial_like_a_pybullet_one():
    s = Session()
    s.engine = "mujoco"
    s.select_object("tennis_ball")
    traj = s.simulate("close")
    assert traj.metadata["engine"] == "mujoco"
    assert s.replay is not None
    with pytest.raises(StudioError, match="engine 'bullet' is unknown"):
        s.engine = "bullet"


def test_engine_and_trial_are_checked():
    ball = get_object("tennis_ball")
    with pytest.raises(SimulationError, match="engine 'ode' is unknown"):
        run_trial(DESIGN, ball, "close", engine="ode")
    with pytest.raises(SimulationError, match="pick_place"):
        run_trial(DESIGN, ball, "pick_place", engine="mujoco")


def test_one_classifier_decides_from_engine_neutral_evidence():
    never = np.full((2, 2), np.nan)
    touched = np.array([[0.3, np.nan], [0.35, np.nan]])
    pressing = np.array([[2.0, 0.0], [1.5, 0.0]])
    one_side = np.array([[2.0, 0.0], [0.0, 0.0]])
    assert classify_close(CloseEvidence(pressing, touched, 1.0, 0.2))[0] == "held"
    assert classify_close(CloseEvidence(one_side, touched, 25.0, 0.2))[0] == "ejected"
    assert classify_close(CloseEvidence(one_side, touched, 2.0, 0.2))[0] == "caged"
    assert classify_close(CloseEvidence(np.zeros((2, 2)), never, 0.0, 0.2))[0] == "missed"
    assert classify_lift(LiftEvidence(99.0, 100.0, 0.5, (True, True), None))[0] == "held"
    outcome, reason = classify_lift(LiftEvidence(3.0, 100.0, 40.0, (False, False), 0.4))
    assert outcome == "dropped" and "0.40 s into the lift" in reason


def test_simulate_command_runs_in_mujoco(capsys):
    assert main(["simulate", "--engine", "mujoco", "--object", "tennis_ball", "--trial", "close", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["engine"] == "mujoco" and data["outcome"] == "held"


def test_cross_check_pairs_every_trial_of_both_engines():
    result = cross_check(DESIGN, ["tennis_ball"], ["movable_pulley"], trial="close", workers=0)
    assert sorted(r["engine"] for r in result.rows) == ["mujoco", "pybullet"]
    agree, total = result.agreement()
    assert total == 1 and agree + len(result.disagreements) == 1
    assert "verdicts agree in" in result.summary()


def test_compare_with_both_engines_prints_the_agreement(capsys):
    argv = ["compare", "--engine", "both", "--objects", "tennis_ball", "--mechanisms", "movable_pulley",
            "--trial", "close", "--workers", "0", "--json"]
    assert main(argv) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["engine"] == "both" and data["total"] == 1
    assert len(data["disagreements"]) == data["total"] - data["agree"]
    assert main(["compare", "--engine", "both", "--objects", "tennis_ball", "--trial", "pick_place"]) == 2
