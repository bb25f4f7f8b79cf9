"""The planner's contact prediction against pybullet close trials: frames, rows, summary counts, the CLI flag."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from objects.library import get_object
from studio.design import GripperDesign
from studio.grasp.planner import plan_grasps
from studio.sim.layout import start_layout
from studio.sim.planner_check import LINKS, check_planner, grasp_scene, world_T_gripper, world_T_object

BOTTLE = "pet_bottle_500ml_empty"


@pytest.fixture(scope="module")
def bottle_check():
    return check_planner(GripperDesign(), [BOTTLE], grasps_per_object=2, seed=0)


def _pose_matrix(pos, xyzw) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(xyzw).as_matrix()
    T[:3, 3] = pos
    return T


def test_at_t0_the_simulated_palm_and_links_sit_where_the_planner_put_them():
    """World link frames at t = 0: positions world_T_object(layout) @ object_T_gripper @ the CAD joint
    positions (`cad.assembly.link_poses`, within 1 mm); orientations the gripper's (every URDF link
    frame is aligned with the gripper frame at q = 0, `cad.urdf`)."""
    from cad.assembly import link_poses

    design = GripperDesign()
    obj = get_object(BOTTLE)
    layout = start_layout(design, obj)
    assert layout.placed.pose == "on_side"  # the frames only agree if the plan is on the object as placed
    grasp = plan_grasps(design, layout.placed, num_grasps=6, seed=0)[0]
    wTg = world_T_gripper(layout, grasp)
    q_open = design.open_stops_rad
    expected = link_poses(design, np.broadcast_to(q_open, (2, 2)))
    scene = grasp_scene(design, obj, layout, grasp)
    try:
        frames = scene.world.link_frames(scene.gripper_id, scene.body_links)
        for name, (pos, xyzw) in zip(scene.body_names, frames, strict=True):
            want = wTg @ np.r_[expected[name][:3, 3] * 1e-3, 1.0]
            got = _pose_matrix(pos, xyzw)
            assert np.linalg.norm(got[:3, 3] - want[:3]) < 1e-3, name
            # URDF link frames: the gripper's, turned about the joint axis (0, ±1, 0) by the open stops
            i = 1 if name.startswith("finger_1") else 0
            turn = {"proximal": q_open[0], "distal": q_open[0] + q_open[1]}.get(name.rsplit("_", 1)[-1], 0.0)
            want_R = wTg[:3, :3] @ Rotation.from_rotvec([0.0, (1.0, -1.0)[i] * turn, 0.0]).as_matrix()
            assert np.abs(got[:3, :3] - want_R).max() < 1e-3, name
        p, q = scene.object_pose()
        wTo = world_T_object(layout)
        assert np.linalg.norm(p - wTo[:3, 3]) < 1e-6
        # the planner's contact points, taken to the world, lie on the simulated object's surface
        pts = (wTo @ np.c_[grasp.contact_points_mm * 1e-3, np.ones(grasp.num_contacts)].T).T[:, :3]
        lo, hi = layout.object_model.bounds_m()
        local = (np.linalg.inv(wTo) @ np.c_[pts, np.ones(len(pts))].T).T[:, :3]
        assert np.all(local >= lo - 2e-3) and np.all(local <= hi + 2e-3)
    finally:
        scene.close_world()


def test_every_row_has_both_predictions(bottle_check):
    assert len(bottle_check.rows) == 2
    for r in bottle_check.rows:
        assert r.object == BOTTLE
        assert r.planner_links and set(r.planner_links) <= set(LINKS)
        assert set(r.sim_links) <= set(LINKS) and set(r.sim_touched) <= set(LINKS)
        assert r.q_planner_rad.shape == (2, 2) and r.q_sim_rad.shape == (2, 2)
        assert np.all(np.isfinite(r.q_planner_rad)) and np.all(np.isfinite(r.q_sim_rad))
        # the planner touches with both fingers; first touch comes before (or at) the end of closing
        assert np.all(np.isfinite(r.q_planner_contact_rad))
        assert np.all(r.q_planner_contact_rad <= r.q_planner_rad + 1e-9)
        for f in range(2):
            touched = any(name.startswith(f"finger_{f}_") for name in r.sim_touched)
            assert np.isfinite(r.q_sim_contact_rad[f]).all() == touched
        assert r.outcome in ("held", "caged", "ejected", "pulled_in", "missed")
        assert np.isfinite(r.object_displacement_mm) and r.object_displacement_mm >= 0
        assert set(r.contact_error_mm) <= set(r.planner_links) & set(r.sim_links)
    for s in bottle_check.skipped:
        assert s.reason


def test_the_summary_counts_add_up(bottle_check):
    s = bottle_check.summary()
    n = s["num_compared"]
    assert n == len(bottle_check.rows)
    assert s["num_skipped"] == len(bottle_check.skipped) == sum(s["skipped_reasons"].values())
    assert sum(s["outcomes"].values()) == n
    for key in ("links_at_stall", "links_ever_touched"):
        for name in LINKS:
            c = s[key]["per_link"][name]
            assert c["both"] + c["planner_only"] + c["sim_only"] + c["neither"] == n
            assert c["agreement"] == pytest.approx((c["both"] + c["neither"]) / n)
    planner_touches = sum(len(r.planner_links) for r in bottle_check.rows)
    assert planner_touches == sum(s["links_at_stall"]["per_link"][k]["both"] + s["links_at_stall"]["per_link"][k][
        "planner_only"] for k in LINKS)
    assert set(s["dq_deg"]) == set(LINKS)
    md = bottle_check.markdown()
    assert "| finger_0_distal |" in md and "Object moved" in md and "first touch" in md
    json.dumps(bottle_check.to_dict(), allow_nan=False)


def test_a_sample_is_deterministic_and_no_planned_gripper_starts_inside_the_table():
    """The planner checks the CAD palm and knuckles against the table, so none of its grasps of
    small objects (pinched from above) or of the foam brick start inside the table in pybullet;
    a skipped grasp is replaced while planned ones remain."""
    from studio.sim.planner_check import _sample

    assert _sample(list(range(9)), 0, "foam_brick") == _sample(list(range(9)), 0, "foam_brick")
    assert _sample(list(range(9)), 0, "foam_brick") != _sample(list(range(9)), 1, "foam_brick")
    a = check_planner(GripperDesign(), ["foam_brick", "golf_ball"], grasps_per_object=2, seed=0, planned_per_object=6)
    assert not [s for s in a.skipped if "below the table" in s.reason]
    assert len(a.rows) + len([s for s in a.skipped if s.grasp_index >= 0]) >= 4
    assert len({(r.object, r.grasp_index) for r in a.rows}) == len(a.rows)
    s = a.summary()
    assert s["num_compared"] == len(a.rows) and s["num_skipped"] == len(a.skipped)
    assert set(s["dq_contact_deg"]) == set(LINKS)
    json.dumps(a.to_dict(), allow_nan=False)


def test_cli_check_sim_prints_the_agreement_as_json(capsys):
    from studio.cli import main

    rc = main(["plan", "--objects", BOTTLE, "--per-object", "4", "--check-sim", "1", "--json"])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    chk = data["sim_check"]
    assert chk["summary"]["num_compared"] == len(chk["rows"]) == 1
    row = chk["rows"][0]
    assert row["planner_links"] and "q_sim_deg" in row and "object_displacement_mm" in row
    assert data["num_grasps"] == 4  # the pool itself is unchanged by the flag
    # the pool planned the upright bottle first; the check's grasps are still those of the bottle as
    # placed (laid on its side), not the upright slices served by the rotation-invariant slice cache
    from studio.grasp.planner import plan_grasps

    design = GripperDesign()
    obj = get_object(BOTTLE)
    placed = start_layout(design, obj).placed
    fresh = plan_grasps(design, placed, num_grasps=4, seed=0, mechanism=design.mechanism)[row["grasp_index"]]
    assert np.allclose(row["q_planner_deg"], np.degrees(fresh.q_final_rad).round(2), atol=0.01)


@pytest.mark.slow
def test_plan_without_the_flag_does_not_import_pybullet():
    code = ("import sys; from studio.cli import main; "
            "rc = main(['plan', '--objects', 'golf_ball', '--per-object', '1', '--json']); "
            "assert rc == 0; assert 'pybullet' not in sys.modules, 'pybullet imported'")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr


def test_the_check_runs_in_mujoco_from_the_same_planned_pose(bottle_check):
    """engine="mujoco": the same sampled grasp, the palm at the same planned pose, the same row format."""
    from studio.sim.mujoco_planned import planned_scene, start_refusal

    mj = check_planner(GripperDesign(), [BOTTLE], grasps_per_object=1, seed=0, engine="mujoco")
    assert mj.engine == "mujoco" and "Planner vs mujoco close" in mj.markdown()
    assert len(mj.rows) == 1
    row, ref = mj.rows[0], bottle_check.rows[0]
    assert (row.grasp_index, row.planner_links) == (ref.grasp_index, ref.planner_links)
    assert set(row.to_dict()) == set(ref.to_dict())
    design, obj = GripperDesign(), get_object(BOTTLE)
    layout = start_layout(design, obj, rng=None)
    grasp = plan_grasps(design, layout.placed, num_grasps=42, seed=0, mechanism=design.mechanism)[row.grasp_index]
    scene = planned_scene(design, obj, layout, grasp, approach="top")
    assert start_refusal(scene) is None
    assert np.allclose(scene.data.xpos[scene.gripper_body_ids[0]], world_T_gripper(layout, grasp)[:3, 3], atol=1e-6)


def test_a_mujoco_start_in_the_table_or_the_object_is_refused():
    from studio.sim.mujoco_planned import penetration_m, planned_scene, start_refusal

    design, obj = GripperDesign(), get_object("tennis_ball")
    layout = start_layout(design, obj, rng=None, approach="planned")
    inside = np.eye(4)
    inside[:3, 3] = (0.0, 0.0, 30.0)  # the palm at the ball's middle, the fingers pointing up through it
    scene = planned_scene(design, obj, layout, inside)
    assert penetration_m(scene, "object") > 0.01 and penetration_m(scene, "table") > 0.001
    assert "gripper starts below the table" in start_refusal(scene)
