"""The Grasps tab: plan grasps on the object or the library, show one, run it as a physics trial."""

from __future__ import annotations

from typing import Any

import viser

from studio.errors import StudioError
from studio.server.simulate_panel import SimulatePanel
from studio.server.tab_config import TabHost
from studio.session import format_comparison, format_grasp, format_outcome


class GraspsPanel:
    """The Grasps tab's controls; every action is a Session call queued on the tab's worker."""

    def __init__(self, tab: TabHost, gui: viser.GuiApi, sim: SimulatePanel) -> None:
        self.tab = tab
        self.sim = sim  # the Simulate tab: its progress bar, Cancel button, player and replay page
        self.grasps_per_object: Any = gui.add_slider("Grasps per object", min=1, max=100, step=1, initial_value=42)
        self.lying: Any = gui.add_checkbox("Lay elongated objects down", initial_value=False,
                                           hint="plan on each object as the top trial places it: a bottle, can "
                                           "or box with a long axis lies on its side (studio plan --lying)")
        self.plan_button = gui.add_button("Plan grasps on this object", icon=viser.Icon.HAND_GRAB)
        self.plan_button.on_click(lambda _e: tab.start_job("plan", lambda: self._plan(False)))
        self.pool_button = gui.add_button("Plan the library pool", icon=viser.Icon.DATABASE,
                                          hint="every library object (the paper's pool: 760 grasps over 18)")
        self.pool_button.on_click(lambda _e: tab.start_job("plan", lambda: self._plan(True)))
        self.grasp_progress: Any = gui.add_progress_bar(0.0, animated=True, visible=False)
        self.grasp_index: Any = gui.add_slider("Grasp", min=1, max=2, step=1, initial_value=1, disabled=True)
        self.grasp_index.on_update(lambda _e: tab.submit("grasp", self.show_grasp))
        self.grasp_trial: Any = gui.add_dropdown("Grasp trial", ("lift", "close"), initial_value="lift",
                                                 hint="close: motor to stall; lift: then lift 100 mm and shake")
        self.grasp_sim_button = gui.add_button("Simulate this grasp", icon=viser.Icon.PLAYER_PLAY, color="orange",
                                               disabled=True, hint="start the physics at this planned pose; "
                                               "the replay plays in the Simulate tab's player")
        self.grasp_sim_button.on_click(lambda _e: tab.start_job("simulate", lambda: self._simulate_grasp(False)))
        self.grasp_compare_button = gui.add_button("Compare mechanisms from this grasp",
                                                   icon=viser.Icon.LAYOUT_COLUMNS, disabled=True)
        self.grasp_compare_button.on_click(lambda _e: tab.start_job("compare", lambda: self._simulate_grasp(True)))
        self.grasp_outcome = gui.add_markdown("")
        back = gui.add_button("Show the design", icon=viser.Icon.PENCIL)
        back.on_click(lambda _e: tab.submit("object", tab.show_layout))
        self.grasp_info = gui.add_markdown("*Plan grasps to see each grasp's volume and epsilon and the pool's Q.*")

    def _plan(self, library: bool) -> None:
        n = int(self.grasps_per_object.value)
        pool = self.sim.run_with_progress(
            "planning grasps", lambda progress, cancel: self.tab.session.plan_grasps(
                n, library=library, lying=bool(self.lying.value), progress=progress, cancel=cancel),
            buttons=(self.plan_button, self.pool_button), bar=self.grasp_progress, text=self.grasp_info)
        if len(pool) == 0:
            self.grasp_info.content = "No feasible grasp: the object does not fit this gripper's aperture."
            self.grasp_index.disabled = True
            self.grasp_sim_button.disabled = self.grasp_compare_button.disabled = True
            return
        self.grasp_index.max = max(len(pool), 2)
        self.grasp_index.disabled = False
        self.grasp_sim_button.disabled = self.grasp_compare_button.disabled = False
        if self.grasp_index.value != 1:
            self.grasp_index.value = 1  # queues a "grasp" job
        else:
            self.show_grasp()
        self.tab.notify("Grasps planned", f"{len(pool)} grasps, Q = {pool.total_quality():.4g}", color="green")

    def show_grasp(self) -> None:
        """Pose the gripper and the object at the grasp the slider picks, with its contacts."""
        tab = self.tab
        pool = tab.session.pool
        if pool is None or len(pool) == 0:
            return
        index = min(int(self.grasp_index.value), len(pool)) - 1
        g = tab.session.grasp_view(index)
        tab.player.show_design()
        with tab.client.atomic():
            tab.view.show_grasp(g.world_T_gripper, g.poses, g.object_mesh, g.contact_points_mm, g.contact_normals)
        tab.grasp_mode = True
        self.grasp_info.content = format_grasp(g, pool)

    def _simulate_grasp(self, every_mechanism: bool) -> None:
        """Run the shown planned grasp as a trial (Session.simulate / compare with grasp=...) and replay it."""
        tab = self.tab
        pool = tab.session.pool
        if pool is None or len(pool) == 0:
            raise StudioError("no planned grasp to simulate: plan grasps first")
        index = min(int(self.grasp_index.value), len(pool)) - 1
        trial = self.grasp_trial.value
        buttons = (self.grasp_sim_button, self.grasp_compare_button, self.sim.simulate_button,
                   self.sim.compare_button)
        if every_mechanism:
            rows = self.sim.run_with_progress(
                f"running grasp {index + 1} ({trial}) with every mechanism",
                lambda progress, cancel: tab.session.compare(trial, progress=progress, cancel=cancel, grasp=index),
                buttons=buttons, bar=self.grasp_progress, text=self.grasp_outcome)
            self.grasp_outcome.content = format_comparison(rows)
            traj = tab.session.last_trajectory
            assert traj is not None
        else:
            traj = self.sim.run_with_progress(
                f"simulating grasp {index + 1} ({trial})",
                lambda progress, cancel: tab.session.simulate(trial, progress=progress, cancel=cancel, grasp=index),
                buttons=buttons, bar=self.grasp_progress, text=self.grasp_outcome)
            self.grasp_outcome.content = format_outcome(traj)
        self.sim.outcome.content = self.grasp_outcome.content
        with tab.client.atomic():
            tab.view.clear_grasp()
        tab.grasp_mode = False
        self.sim.show_replay(traj)
        tab.notify("Grasp simulated", f"grasp {index + 1}: {traj.outcome}", color="green")
