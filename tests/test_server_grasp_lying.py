"""The Grasps tab plans on objects laid down as the top trial lays them (the lying PET bottle), and runs one."""

from __future__ import annotations

import numpy as np
from studio_tabs import first_tab, plan_in_tab

from studio.sim.outcome import OUTCOME_CLASSES


def test_the_lying_pet_bottle_is_planned_in_the_browser_and_its_most_wrapping_grasp_replays(app, client):
    tab = first_tab(app)
    client.set_value("Lay elongated objects down", True)
    client.wait_for(lambda: tab.grasps.lying.value is True)
    pool = plan_in_tab(client, tab, "pet_bottle_500ml_empty", 6)
    assert pool is not None and len(pool) >= 1
    assert pool.metadata["object_poses"]["pet_bottle_500ml_empty"] == "on_side"
    # lying along the joint axes: the bottle's 205 mm length runs along the object frame's y
    ext = np.ptp(tab.session.grasp_view(0).object_mesh.vertices, axis=0)
    assert ext[1] > 180.0 and ext[2] < 80.0
    links = [int(n) for n in pool.num_contacts]
    k = int(np.argmax(links)) + 1
    if k > 1:
        client.set_value("Grasp", k)
        client.wait_for(lambda: f"Grasp {k} of {len(pool)}" in tab.grasps.grasp_info.content, timeout=60)
    client.wait_for(lambda: not tab.grasps.grasp_sim_button.disabled, timeout=60)
    client.click("Simulate this grasp")
    client.wait_for(lambda: tab.session.last_trajectory is not None, timeout=600)
    tab.worker.wait_idle()
    traj = tab.session.last_trajectory
    assert traj.metadata["grasp"]["index"] == k - 1 and traj.metadata["grasp"]["object"] == "pet_bottle_500ml_empty"
    assert traj.outcome in OUTCOME_CLASSES and tab.session.replay is not None
