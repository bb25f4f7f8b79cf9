"""A planned grasp of the lying PET bottle touching with all four links runs as a lift trial from its
planned pose, touches with all four links in the physics too, and gets a verdict."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from objects.library import get_object
from studio.design import GripperDesign, load_design
from studio.grasp.pool import build_pool
from studio.sim.grasp_start import GraspStart
from studio.sim.outcome import OUTCOME_CLASSES
from studio.sim.trial import run_trial

pytest.importorskip("cad.urdf", reason="the gripper URDF generator (cad.urdf) has not landed yet")

#: The design that wraps the lying bottle (a pulley ratio of 3.2, the distal opening past straight)
WRAP = Path(__file__).resolve().parents[1] / "examples" / "wrap_lying_bottle.toml"
#: A small pool of the lying bottle in which the planner finds a grasp touching with four links (seed 2).
PER_OBJECT, SEED = 6, 2
#: The pool of docs/verdicts.md: 200 grasps at seed 0, four of them touching with four links
CARRIED_POOL = 200


def _T(p: np.ndarray, wxyz: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([wxyz[1], wxyz[2], wxyz[3], wxyz[0]]).as_matrix()
    T[:3, 3] = p
    return T


def test_the_default_design_plans_no_four_link_grasp_of_the_lying_bottle_in_the_same_pool():
    lying = get_object("pet_bottle_500ml_empty").laid_on_side()
    pool = build_pool(GripperDesign(), [lying], per_object=PER_OBJECT, seed=SEED)
    assert int(np.max(pool.num_contacts)) < 4  # what the wrap design's ratio and distal stop change


def test_the_lying_bottles_four_link_planned_grasp_lifts_from_its_planned_pose(tmp_path):
    lying = get_object("pet_bottle_500ml_empty").laid_on_side()
    pool = build_pool(load_design(WRAP), [lying], per_object=PER_OBJECT, seed=SEED)
    path = pool.save(tmp_path / "pet.npz")
    starts = [GraspStart.from_pool(pool, k, source=str(path)) for k in range(len(pool))]
    best = max(starts, key=lambda s: len(s.planned_links))
    assert len(best.planned_links) == 4, [s.planned_links for s in starts]
    design = best.planned_design()
    assert design == load_design(WRAP)
    traj = run_trial(design, best.obj(), "lift", start=best)
    assert traj.outcome in OUTCOME_CLASSES
    assert traj.metadata["verdict"]["outcome"] == traj.outcome
    assert traj.metadata["approach"] == "planned" and traj.metadata["grasp"]["index"] == best.index
    palm, obj = traj.body_names.index("palm"), traj.body_names.index("object")
    o_T_palm = np.linalg.inv(_T(traj.positions_m[0, obj], traj.wxyz[0, obj])) @ _T(
        traj.positions_m[0, palm], traj.wxyz[0, palm])
    planned = best.object_T_gripper_mm
    assert np.linalg.norm(o_T_palm[:3, 3] * 1e3 - planned[:3, 3]) < 1.0
    assert np.degrees(Rotation.from_matrix(planned[:3, :3].T @ o_T_palm[:3, :3]).magnitude()) < 1.0
    # the physics touches the bottle with all four links too (docs/verdicts.md)
    assert np.isfinite(traj.first_contact_t_s).all(), traj.first_contact_t_s


def test_the_wrap_designs_four_link_grasp_from_the_top_carries_the_lying_bottle():
    lying = get_object("pet_bottle_500ml_empty").laid_on_side()
    design = load_design(WRAP)
    pool = build_pool(design, [lying], per_object=CARRIED_POOL, seed=0)
    starts = [GraspStart.from_pool(pool, k) for k in range(len(pool)) if int(pool.num_contacts[k]) == 4]
    # from the top: the fingers point down the world's z (the object lies as the top trial lays it)
    top = [s for s in starts if s.object_T_gripper_mm[2, 2] < -0.9]
    assert len(starts) >= 2 and len(top) == 1, [s.object_T_gripper_mm[:3, 2] for s in starts]
    traj = run_trial(design, top[0].obj(), "lift", start=top[0])
    assert traj.outcome in ("held", "pulled_in"), (traj.outcome, traj.reason)
    assert traj.metrics["lifted_mm"] > 90.0 and np.isfinite(traj.first_contact_t_s).all()
