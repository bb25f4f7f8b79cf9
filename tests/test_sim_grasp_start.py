"""Any planned grasp as a trial: the simulator starts at the pool's pose, refuses starts in the table or object."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from objects.library import get_object
from studio.design import GripperDesign
from studio.errors import SimulationError
from studio.grasp.pool import build_pool
from studio.sim.grasp_start import GraspSpecError, GraspStart, parse_grasp_spec

pytest.importorskip("cad.urdf", reason="the gripper URDF generator (cad.urdf) has not landed yet")


def _T(p: np.ndarray, wxyz: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([wxyz[1], wxyz[2], wxyz[3], wxyz[0]]).as_matrix()
    T[:3, 3] = p
    return T


@pytest.fixture(scope="module")
def pool_file(tmp_path_factory):
    design = GripperDesign()
    lying = get_object("pet_bottle_500ml_empty").laid_on_side()
    pool = build_pool(design, [lying, "tennis_ball"], per_object=2, seed=0)
    assert len(pool) >= 3
    return pool.save(tmp_path_factory.mktemp("pool") / "pool.npz")


def test_a_pool_grasp_starts_the_simulator_at_the_planned_pose_within_1_mm_and_1_degree(pool_file):
    pool, indices, source = parse_grasp_spec(f"{pool_file}:all")
    assert indices == list(range(len(pool)))
    for k in indices:
        start = GraspStart.from_pool(pool, k, source=source)
        design = start.planned_design()
        assert design is not None
        scene = start.scene(design, start.obj())
        try:
            o_T_palm = np.linalg.inv(_T(*scene.object_pose())) @ _T(*scene.palm_pose())
        finally:
            scene.close_world()
        planned = pool.object_T_gripper[k]
        assert np.linalg.norm(o_T_palm[:3, 3] * 1e3 - planned[:3, 3]) < 1.0
        turn = Rotation.from_matrix(planned[:3, :3].T @ o_T_palm[:3, :3]).magnitude()
        assert np.degrees(turn) < 1.0


def test_the_lying_bottle_is_simulated_lying_as_the_pool_planned_it(pool_file):
    pool, _, source = parse_grasp_spec(f"{pool_file}:0")
    start = GraspStart.from_pool(pool, 0, source=source)
    assert start.object_name == "pet_bottle_500ml_empty" and start.object_pose == "on_side"
    b = start.obj().mesh.bounds
    assert (b[1] - b[0])[1] > 2 * (b[1] - b[0])[2]  # long axis along y, low on the table


def test_a_start_inside_the_table_or_the_object_is_refused_with_the_reason(pool_file):
    pool, _, source = parse_grasp_spec(f"{pool_file}:0")
    start = GraspStart.from_pool(pool, 0, source=source)
    design, obj = GripperDesign(), start.obj()
    sunk = start.object_T_gripper_mm.copy()
    sunk[2, 3] -= 300.0  # the palm far below the table
    with pytest.raises(SimulationError, match="below the table"):
        dataclasses.replace(start, object_T_gripper_mm=sunk).scene(design, obj)
    inside = start.object_T_gripper_mm.copy()
    centre = obj.mesh.bounds.mean(axis=0)
    inside[:3, 3] = centre - inside[:3, :3] @ np.array([0.0, 0.0, 40.0])  # the proximals through the bottle
    with pytest.raises(SimulationError, match="inside the object|below the table"):
        dataclasses.replace(start, object_T_gripper_mm=inside).scene(design, obj)


def test_grasp_specs_name_what_is_wrong(pool_file, tmp_path):
    with pytest.raises(GraspSpecError, match="POOL.npz:K"):
        parse_grasp_spec(str(pool_file))
    with pytest.raises(GraspSpecError, match="allowed: 0 to"):
        parse_grasp_spec(f"{pool_file}:999")
    with pytest.raises(GraspSpecError, match="neither a grasp index"):
        parse_grasp_spec(f"{pool_file}:first")


def test_the_session_simulates_a_planned_grasp_from_its_pose_and_replays_it(tmp_path):
    from studio.session import DesignStore, Session

    session = Session(store=DesignStore(tmp_path), autosave=False)
    session.select_object("tennis_ball")
    pool = session.plan_grasps(2, seed=0)
    assert len(pool) >= 1
    traj = session.simulate("close", grasp=0)
    assert traj.metadata["grasp"]["index"] == 0 and traj.metadata["approach"] == "planned"
    assert traj.metadata["verdict"]["outcome"] == traj.outcome
    assert session.replay is not None and session.last_trajectory is traj
    with pytest.raises(Exception, match="allowed: 0 to"):
        session.simulate("close", grasp=len(pool))
