"""The browser path of a planned grasp: plan in the Grasps tab, pick a grasp, "Simulate this grasp" (lift), replay."""

from __future__ import annotations

import numpy as np
from studio_tabs import first_tab, plan_in_tab

from studio.sim.outcome import OUTCOME_CLASSES


def test_a_selected_planned_grasp_runs_as_a_lift_from_its_pose_and_replays(app, client):
    tab = first_tab(app)
    pool = plan_in_tab(client, tab, "tennis_ball", 3)
    assert pool is not None and len(pool) >= 1
    k = len(pool)  # the last grasp (the slider counts from 1)
    if k > 1:
        client.set_value("Grasp", k)
        client.wait_for(lambda: f"Grasp {k} of {len(pool)}" in tab.grasps.grasp_info.content, timeout=60)
    client.wait_for(lambda: not tab.grasps.grasp_sim_button.disabled, timeout=60)
    assert tab.grasps.grasp_trial.value == "lift"
    client.click("Simulate this grasp")
    client.wait_for(lambda: tab.session.last_trajectory is not None, timeout=600)
    tab.worker.wait_idle()
    traj = tab.session.last_trajectory
    assert traj.metadata["trial"] == "lift" and traj.metadata["approach"] == "planned"
    assert traj.metadata["grasp"]["index"] == k - 1
    assert traj.outcome in OUTCOME_CLASSES and traj.outcome in tab.grasps.grasp_outcome.content
    # the physics started at the planned pose: the palm in the object frame as the pool has it
    planned = pool.object_T_gripper[k - 1]
    assert np.allclose(np.array(traj.metadata["grasp"]["object_T_gripper_mm"]), planned, atol=1e-3)
    palm, obj = traj.body_names.index("palm"), traj.body_names.index("object")
    start_mm = (traj.positions_m[0, palm] - traj.positions_m[0, obj]) * 1e3
    assert np.linalg.norm(start_mm - planned[:3, 3]) < 1.0  # the ball starts unturned (planned frame)
    assert tab.session.replay is not None and not tab.grasp_mode
