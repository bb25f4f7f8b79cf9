"""Physics trials: determinism, adaptive versus coupled closing, the quasi-static closing ratio, outcomes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from objects.library import get_object
from studio.design import GripperDesign
from studio.errors import JobCancelledError, SimulationError
from studio.mechanism import FingerMechanism
from studio.sim.trajectory import Trajectory
from studio.sim.trial import Scene, run_trial

#: Gripper lying on its side: fingers along world +x, joint axes along world z, so that gravity
#: does not act on the flexion and free closing is set by tendon and springs alone.
SIDEWAYS_WXYZ = (0.5, 0.5, 0.5, 0.5)


def _sideways_scene(design: GripperDesign, mechanism: str) -> Scene:
    return Scene(design, None, mechanism=mechanism, gripper_pose=((0.0, 0.0, 0.3), SIDEWAYS_WXYZ))


def _q_series(scene: Scene) -> np.ndarray:
    return np.array(scene.q_full).reshape(-1, 2, 2)


def test_sideways_pose_puts_the_fingers_along_world_x_and_the_joint_axes_along_z():
    scene = _sideways_scene(GripperDesign(), "movable_pulley")
    try:
        scene.run(0.01)
        rec = scene.rec
        assert rec is not None
        tip_dir = rec.pos[-1][rec.names.index("finger_0_proximal")] - rec.pos[-1][rec.names.index("palm")]
        assert tip_dir[0] > 0.02 and abs(tip_dir[2]) < 1e-6
    finally:
        scene.close_world()


@pytest.mark.slow
def test_same_seed_gives_a_bit_identical_trajectory():
    design, obj = GripperDesign(), get_object("soda_can_empty")
    a = run_trial(design, obj, "close", seed=7)
    b = run_trial(design, obj, "close", seed=7)
    c = run_trial(design, obj, "close", seed=8)
    assert a.same_as(b)
    assert not a.same_as(c)  # the seed does matter (placement jitter, sensor noise)


@pytest.mark.parametrize("mechanism", ["movable_pulley", "coupled"])
def test_free_closing_ratio_matches_the_quasi_static_mechanism_model(mechanism):
    """Tolerance: 5 % on dq2/dq1 while both links close freely (dynamic effects: damping, inertia).

    The widest palm keeps the two fingertips from meeting in the middle inside the window.
    """
    design = GripperDesign(palm_width_mm=140.0)
    mech = FingerMechanism.from_design(design, mechanism)
    scene = _sideways_scene(design, mechanism)
    try:
        scene.set_motor(1.0)
        scene.run(0.6)
        q = _q_series(scene)[:, 0] - design.open_stops_rad  # finger 0, flexion from the open stops
    finally:
        scene.close_world()
    # both links free: flexed (0.1, 0.45) rad from the open stops, past the preloads, before any stop or
    # finger contact
    free = (q[:, 0] > 0.1) & (q[:, 1] > 0.1) & (q[:, 0] < 0.45) & (q[:, 1] < 0.45)
    assert free.sum() > 50
    slope = np.polyfit(q[free, 0], q[free, 1], 1)[0]
    assert slope == pytest.approx(mech.free_closing_ratio(), rel=0.05)


def _blocked_scene(mechanism: str) -> tuple[Scene, float]:
    """Both proximal links run into fixed stops a little way into their closing (open stops at parallel, so
    that both joints start from q = 0 and the stop angle is gap / lever)."""
    design = GripperDesign(proximal_open_stop_deg=0.0)
    scene = _sideways_scene(design, mechanism)
    # In the sideways pose gripper x is world y; finger 0's inner face is at y = -(palm - t)/2.
    inner = (design.palm_width_mm - design.link_thickness_mm) / 2 * 1e-3
    along = (design.knuckle_length_mm + 20.0) * 1e-3  # 20 mm past the proximal joint
    gap = 0.005
    for side in (-1.0, 1.0):
        scene.world.add_static_box((0.004, 0.004, 0.03), (along, side * (inner - gap - 0.004), 0.3))
    return scene, gap / 0.02  # stop angle ≈ gap / lever


@pytest.mark.slow
def test_a_blocked_proximal_lets_the_distal_keep_closing_under_movable_pulley_but_stops_both_under_coupled():
    results = {}
    for mechanism in ("movable_pulley", "coupled"):
        scene, q_stop = _blocked_scene(mechanism)
        try:
            scene.set_motor(1.0)
            scene.run(2.5)
            results[mechanism] = (_q_series(scene)[-1], q_stop, scene.drives[0].tendon_force_n)
        finally:
            scene.close_world()
    q_mp, q_stop, f_mp = results["movable_pulley"]
    q_c, _, f_c = results["coupled"]
    for finger in range(2):
        assert q_mp[finger, 0] < 1.6 * q_stop  # the proximal is held by the stop
        assert q_mp[finger, 1] > 1.2  # the distal took the travel and wrapped on
        assert q_c[finger, 0] < 1.6 * q_stop
        assert q_c[finger, 1] < 0.6  # one link blocked stops both (eq. 4)
    assert f_mp == pytest.approx(40.0, rel=0.05) and f_c == pytest.approx(40.0, rel=0.05)


@pytest.mark.slow
def test_a_light_object_is_held_through_lift_and_shake_by_fingers_that_open_to_parallel():
    """From the top preset. With the default open stop (-20°) the splayed distals swing under the lying
    bottle and cradle it (pulled_in, then dropped in the lift): docs/verdicts.md."""
    obj = get_object("pet_bottle_500ml_empty")
    traj = run_trial(GripperDesign(proximal_open_stop_deg=0.0), obj, "lift", seed=0)
    assert obj.mass_g <= 60
    assert traj.outcome == "held", traj.reason
    assert traj.metrics["slip_mm"] < 5.0
    assert traj.metrics["lifted_mm"] > 90.0
    # the motor stalled at the force limit and the fingers press on the object
    assert traj.tendon_force_n[-1] == pytest.approx(40.0, rel=0.05)
    assert (traj.contact_force_n[-1].sum(axis=1) > 0.05).all()
    assert np.isfinite(traj.first_contact_t_s).any()


def test_a_lying_cylinder_does_not_roll_by_itself_on_the_table():
    """A cylinder lying on pybullet_data's plane.urdf rolled 8.5 mm in 2 s by itself; on the true plane it must stay."""
    obj = get_object("pet_bottle_500ml_empty")
    scene = Scene(GripperDesign(), obj, gripper_pose=((0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0)))
    try:
        scene.run(0.05)
        p0, _ = scene.object_pose()
        scene.run(2.0)
        p1, _ = scene.object_pose()
    finally:
        scene.close_world()
    assert float(np.linalg.norm(p1 - p0)) < 0.5e-3


def test_absurd_settings_raise_a_simulation_error_instead_of_returning_a_result():
    design = GripperDesign(tendon_stiffness_n_per_mm=500.0)
    scene = Scene(design, None, time_step_s=0.01, gripper_pose=((0.0, 0.0, 0.3), SIDEWAYS_WXYZ))
    try:
        scene.set_motor(1.0)
        with pytest.raises(SimulationError, match="diverged"):
            scene.run(3.0)
    finally:
        scene.close_world()


def test_trial_names_and_mechanisms_are_checked():
    obj = get_object("golf_ball")
    with pytest.raises(SimulationError, match="trial 'squeeze' is unknown"):
        run_trial(GripperDesign(), obj, "squeeze")
    with pytest.raises(SimulationError, match="mechanism 'gears' is unknown"):
        run_trial(GripperDesign(), obj, "close", mechanism="gears")


def test_cancel_raises_job_cancelled_and_progress_reaches_the_caller():
    seen: list[float] = []
    with pytest.raises(JobCancelledError):
        run_trial(GripperDesign(), get_object("golf_ball"), "close", progress=seen.append,
                  cancel=lambda: len(seen) > 3)
    assert seen and all(0.0 <= f <= 1.0 for f in seen)


@pytest.mark.slow
def test_close_trial_records_poses_contacts_sensors_and_round_trips_through_npz(tmp_path):
    traj = run_trial(GripperDesign(), get_object("soda_can_empty"), "close", seed=1)
    T = traj.num_samples
    assert traj.body_names[:6] == ["palm", "finger_0_knuckle", "finger_0_proximal", "finger_0_distal",
                                   "finger_0_carriage", "finger_0_spool"]
    assert "object" in traj.body_names
    assert traj.positions_m.shape == (T, len(traj.body_names), 3)
    assert np.allclose(np.linalg.norm(traj.wxyz, axis=-1), 1.0)
    assert traj.q_rad.shape == traj.sensor_q_rad.shape == (T, 2, 2)
    # the hall readings follow the joints within noise and quantisation
    assert np.abs(traj.sensor_q_rad - traj.q_rad).max() < math.radians(2.0)
    assert traj.carriage_mm[-1].min() > 0.0 and traj.outcome in ("held", "caged", "ejected", "pulled_in", "missed")
    path = traj.save(tmp_path / "close.npz")
    back = Trajectory.load(path)
    assert back.same_as(traj)
    assert back.summary()["outcome"] == traj.outcome


def test_loading_a_file_that_is_not_a_trajectory_names_the_file(tmp_path):
    bad = tmp_path / "junk.npz"
    bad.write_bytes(b"not an npz")
    with pytest.raises(SimulationError, match="junk.npz"):
        Trajectory.load(bad)


@pytest.mark.slow
def test_pick_and_place_with_the_arm_puts_the_empty_bottle_down_at_the_target():
    # open stops at parallel: the top preset's pinch of the lying bottle (see the lift test above)
    traj = run_trial(GripperDesign(proximal_open_stop_deg=0.0), get_object("pet_bottle_500ml_empty"), "pick_place",
                     seed=0)
    assert traj.outcome == "placed", traj.reason
    assert traj.metrics["placement_error_mm"] < 30.0
    assert traj.metrics["carried_mm"] > 250.0
    assert "xArm6" in traj.metadata["arm"]
    assert [n for n in traj.body_names if n.startswith("arm_")][-1] == "arm_link6"
