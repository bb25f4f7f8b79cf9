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
from studio.sim.outcome import PRESS_FORCE_N, Evidence, classify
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
    # the object rests on the table and the fingers close on it: the engines see the same scene. With the
    # splayed open stops the ball is drawn toward the palm as it is gripped, which the taxonomy calls
    # pulled_in (it ranks before held); both fingers press on it at the end in both engines
    assert mj.outcome == both["pybullet"].outcome == "pulled_in"
    for traj in (mj, both["pybullet"]):
        assert min(traj.metrics["squeeze_n_finger_0"], traj.metrics["squeeze_n_finger_1"]) > PRESS_FORCE_N


def test_mujoco_closes_the_fingers_and_winds_the_tendon_to_the_driver_limit(both):
    mj = both["mujoco"]
    assert mj.q_rad[-1, :, 1].min() > 0.1  # the distals wrap the ball (the proximals may be pushed back)
    q_open = np.array(DESIGN.open_stops_rad)
    assert (mj.q_rad >= q_open - 0.02).all() and mj.metadata["max_joint_limit_violation_rad"] < 0.02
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
    def ev(squeeze, moved_mm, *, touched=True, lost=None, **lift):
        return Evidence(touched=touched, squeeze_n=squeeze, approach_displacement_mm=moved_mm,
                        displacement_mm=abs(moved_mm), contact_lost_s=lost, **lift)

    assert classify(ev((2.0, 1.5), 1.0)).outcome == "held"
    assert classify(ev((0.0, 0.0), 25.0, lost=0.4)).outcome == "ejected"
    assert classify(ev((2.0, 0.0), 2.0)).outcome == "caged"
    assert classify(ev((0.0, 0.0), 0.0, touched=False)).outcome == "missed"
    assert classify(ev((2.0, 1.5), 1.0, lifted_mm=99.0, lift_height_mm=100.0, slip_mm=0.5)).outcome == "held"
    dropped = classify(ev((0.0, 0.0), 1.0, lost=0.4, lifted_mm=3.0, lift_height_mm=100.0, slip_mm=40.0))
    assert dropped.outcome == "dropped" and "contact lost at 0.40 s" in dropped.reason


def test_the_mujoco_trial_reports_the_classifiers_verdict_and_numbers(both):
    traj = both["mujoco"]
    verdict = traj.metadata["verdict"]
    assert verdict["outcome"] == traj.outcome and verdict["reason"] == traj.reason
    assert verdict["numbers"]["squeeze_n_finger_0"] == pytest.approx(traj.metrics["squeeze_n_finger_0"], abs=1e-3)


def test_simulate_command_runs_in_mujoco(capsys):
    assert main(["simulate", "--engine", "mujoco", "--object", "tennis_ball", "--trial", "close", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["engine"] == "mujoco" and data["outcome"] == "pulled_in"  # kept, pressed, drawn to the palm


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


def test_records_grow_in_place_and_read_back_what_was_written():
    from studio.sim.mujoco_record import Records

    rec = Records({"t_s": (), "q_rad": (2, 2)}, rows=2)
    for k in range(5):
        i = rec.append()
        rec.buf["t_s"][i] = 0.1 * k
        rec.buf["q_rad"][i] = k
    assert len(rec) == 5 and rec.column("t_s") == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4])
    assert rec.last("q_rad").tolist() == [[4.0, 4.0], [4.0, 4.0]]
    with pytest.raises(ValueError):
        rec.column("t_s")[0] = 1.0  # a read-only view


def test_chunked_stepping_gives_the_same_state_as_stepping_one_by_one():
    """The fast path (`mj_step(nstep=…)`, records at 10 ms, a mount path) and a per-step Python loop are one physics."""
    from studio.sim.mujoco_scene import MjScene
    from studio.sim.trial import lift_mount_offset_m

    scenes = [MjScene(DESIGN, get_object("tennis_ball"), seed=1) for _ in range(2)]
    scenes[1].on_step = lambda s: None  # forces one mj_step call per step
    for s in scenes:
        s.set_motor(1.0)
        s.run(0.3)
    scenes[0].follow_mount(lift_mount_offset_m, scenes[0].t)
    base, t0 = scenes[1].mount_pos.copy(), scenes[1].t

    def mount(s):
        s.place_mount(base + np.array(lift_mount_offset_m(s.t + s.dt - t0)))
        s.t += s.dt

    scenes[1].on_step = mount
    for s in scenes:
        s.run(0.1)
    a, b = (s.trajectory("close", "held", "", {}) for s in scenes)
    assert a.same_as(b)
    assert np.array_equal(a.contact_force_n, b.contact_force_n) and len(a.t_s) == 40
    assert np.array_equal(a.first_contact_t_s, b.first_contact_t_s, equal_nan=True)


@pytest.fixture(scope="module")
def ball_pool(tmp_path_factory):
    from studio.grasp.pool import build_pool

    path = tmp_path_factory.mktemp("pool") / "pool.npz"
    build_pool(DESIGN, ["tennis_ball", "golf_ball"], 1, seed=0).save(path)
    return path


def test_a_planned_grasp_runs_in_mujoco_from_the_pools_pose(ball_pool):
    from studio.grasp.pool import GraspPool
    from studio.sim.grasp_start import GraspStart

    start = GraspStart.from_pool(GraspPool.load(ball_pool), 0, source=str(ball_pool))
    traj = run_trial(DESIGN, start.obj(), "close", start=start, engine="mujoco")
    assert traj.metadata["engine"] == "mujoco" and traj.metadata["grasp"]["index"] == 0
    assert traj.metadata["palm_start_m"] == pytest.approx(traj.positions_m[0, 0], abs=1e-4)


def test_the_cross_check_runs_over_planned_grasps_with_verify(ball_pool):
    result = cross_check(DESIGN, ["golf_ball"], ["movable_pulley"], trial="close", workers=0,
                         grasps=f"{ball_pool}:all", verify=True)
    assert sorted(r["engine"] for r in result.rows) == ["mujoco", "pybullet"]
    assert {r["object"] for r in result.rows} == {"golf_ball#1"} and {r["grasp"] for r in result.rows} == {1}
    assert all(len(r["verify_outcomes"].split(" / ")) == 2 for r in result.rows)  # both engines at half step too
    agree, total = result.agreement()
    assert total == 1 and agree + len(result.disagreements) == 1
    for d in result.disagreements:  # the half-step verdicts come from the verify runs
        assert set(d.halved) == {"pybullet", "mujoco"}


def test_compare_runs_every_mechanism_from_the_planned_grasps(ball_pool, capsys):
    argv = ["compare", "--engine", "mujoco", "--grasp", f"{ball_pool}:all", "--mechanisms", "movable_pulley",
            "--trial", "close", "--workers", "0", "--json"]
    assert main(argv) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["objects"] == ["tennis_ball#0", "golf_ball#1"]
    assert [(r["grasp"], r["approach"], r["engine"]) for r in data["rows"]] == [(0, "planned", "mujoco"),
                                                                                 (1, "planned", "mujoco")]


def test_a_diverged_mujoco_trial_is_the_verdict_diverged(monkeypatch):
    from studio.sim import mujoco_scene

    monkeypatch.setattr(mujoco_scene, "MAX_JOINT_SPEED_RAD_S", 0.5)  # any closing finger now "diverges"
    traj = run_trial(DESIGN, get_object("tennis_ball"), "lift", engine="mujoco")
    assert traj.outcome == "diverged" and "rad/s" in traj.reason


@pytest.mark.parametrize("cone", ["elliptic", "pyramidal"])
def test_contact_sums_are_mujocos_own_contact_forces_per_link(cone):
    """The per-link squeeze, its point and the palm force equal sums over `mj_contactForce` of every contact."""
    import dataclasses

    import mujoco

    from cad.mjcf import DEFAULT_RECIPE
    from studio.sim.mujoco_scene import MjScene
    from studio.sim.mujoco_trial import close_in_mujoco

    scene = MjScene(DESIGN, get_object("chips_can"), recipe=dataclasses.replace(DEFAULT_RECIPE, cone=cone))
    close_in_mujoco(scene)
    force, point, palm = scene.contact_forces()
    m, d = scene.model, scene.data
    names = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"finger_{i}_{link}"): (i, j)
             for i in (0, 1) for j, link in enumerate(("proximal", "distal"))}
    palm_bodies = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in ("palm", "finger_0_knuckle",
                                                                               "finger_1_knuckle")}
    ref, moment, ref_palm, buf = np.zeros((2, 2)), np.zeros((2, 2, 3)), 0.0, np.zeros(6)
    for k in range(d.ncon):
        b1, b2 = (int(m.geom_bodyid[g]) for g in d.contact.geom[k])
        if scene.object_body_id not in (b1, b2):
            continue
        other = b2 if b1 == scene.object_body_id else b1
        mujoco.mj_contactForce(m, d, k, buf)
        if other in names:
            ref[names[other]] += buf[0]
            moment[names[other]] += buf[0] * d.contact.pos[k]
        elif other in palm_bodies:
            ref_palm += buf[0]
    assert ref.sum() > 5.0  # the fingers squeeze the can
    np.testing.assert_allclose(force, ref, rtol=1e-12, atol=1e-12)
    pressed = ref > 0
    np.testing.assert_allclose(point[pressed], moment[pressed] / ref[pressed][:, None], rtol=1e-12)
    assert np.isnan(point[~pressed]).all()
    assert palm == pytest.approx(ref_palm, abs=1e-12)
    touched = np.isfinite(scene.first_t)
    assert touched[pressed].all() and (scene.first_t[touched] > 0).all()
