"""The Grasps tab plans on objects laid down as the top trial lays them (the lying PET bottle), and runs
the grasp that wraps it from the top with all four links and carries it (the design of
examples/wrap_lying_bottle.toml, opened with Files → Open design file)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from studio_tabs import first_tab, plan_in_tab

from studio.design import load_design
from studio.sim.outcome import OUTCOME_CLASSES

WRAP_FILE = Path(__file__).resolve().parents[1] / "examples" / "wrap_lying_bottle.toml"
WRAP = load_design(WRAP_FILE)
#: the browser plans with seed 0; 100 grasps (the slider's most) hold two that touch with four
#: links, one of them from the top
PER_OBJECT = 100


def test_the_lying_pet_bottle_is_planned_in_the_browser_and_its_four_link_top_grasp_carries_it_and_replays(app, client):
    tab = first_tab(app)
    client.upload("Open design file", WRAP_FILE.name, WRAP_FILE.read_bytes())  # Files → Open design file
    client.wait_for(lambda: tab.session.design == WRAP, timeout=60)
    tab.worker.wait_idle(timeout=60)  # the design is set before the panels are refreshed from it
    # the panels show the file's values (the slider a user would see)
    assert tab.fields["proximal_pulley_radius_mm"].value == WRAP.proximal_pulley_radius_mm
    client.set_value("Lay elongated objects down", True)
    client.wait_for(lambda: tab.grasps.lying.value is True)
    pool = plan_in_tab(client, tab, "pet_bottle_500ml_empty", PER_OBJECT)
    assert pool is not None and len(pool) >= 1
    assert pool.metadata["object_poses"]["pet_bottle_500ml_empty"] == "on_side"
    # lying along the joint axes: the bottle's 205 mm length runs along the object frame's y
    ext = np.ptp(tab.session.grasp_view(0).object_mesh.vertices, axis=0)
    assert ext[1] > 180.0 and ext[2] < 80.0
    # the four-link grasp from the top: the fingers point down the world's z
    top = [i for i in range(len(pool)) if pool.num_contacts[i] == 4 and pool.object_T_gripper[i][2, 2] < -0.9]
    assert len(top) == 1, [int(n) for n in pool.num_contacts]
    k = top[0] + 1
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
    assert np.isfinite(traj.first_contact_t_s).all(), traj.first_contact_t_s  # all four links touch
    assert traj.outcome in ("held", "pulled_in"), (traj.outcome, traj.reason)  # and carry the bottle
    # the readout numbers the grasp as the Grasps tab does (from 1), with the pool's index for the CLI
    assert f"*from planned grasp {k}* (pool index {k - 1};" in tab.grasps.grasp_outcome.content
