"""The Optimise tab: the paper's annealing of the link lengths, its convergence plot, and the best design."""

from __future__ import annotations

from typing import Any

import numpy as np
import viser

from studio.server.simulate_panel import SimulatePanel
from studio.server.tab_config import TabHost
from studio.session import format_optimum


class OptimisePanel:
    """The Optimise tab's controls; the run is a Session call queued on the tab's worker."""

    def __init__(self, tab: TabHost, gui: viser.GuiApi, sim: SimulatePanel) -> None:
        self.tab = tab
        self.sim = sim  # the Simulate tab: its progress bar, Cancel button, player and replay page
        self.opt_iterations: Any = gui.add_slider("Iterations", min=1, max=200, step=1, initial_value=20,
                                                  hint="proposals after the seed (the paper: 200)")
        self.opt_scope: Any = gui.add_dropdown("Objects", ("this object", "the library"), initial_value="this object")
        self.opt_grasps: Any = gui.add_slider("Grasps per object and candidate", min=1, max=42, step=1,
                                              initial_value=10)
        self.opt_button = gui.add_button("Optimise link lengths", icon=viser.Icon.CHART_LINE, color="orange")
        self.opt_button.on_click(lambda _e: tab.start_job("optimise", self._optimise))
        self.opt_progress: Any = gui.add_progress_bar(0.0, animated=True, visible=False)
        self.opt_plot: Any = gui.add_uplot(
            (np.zeros(1), np.zeros(1), np.zeros(1)),
            series=({"label": "iteration"}, {"label": "best Q", "stroke": "#e8743b", "width": 2},
                    {"label": "candidate Q", "stroke": "#3b7dd8", "width": 1}),
            scales={"x": {"time": False}}, axes=({"label": "iteration"}, {}), title="Convergence", height=180,
            visible=False)
        self.opt_info = gui.add_markdown("*Simulated annealing of knuckle, proximal and distal length "
                                         "(paper §III-B), maximising Q over the grasp pool.*")
        self.opt_use = gui.add_button("Use the best design", icon=viser.Icon.CHECK, disabled=True)
        self.opt_use.on_click(lambda _e: tab.submit(
            "history", lambda: tab.after_design_change(tab.session.use_optimum(), "Use the best design")))

    def _optimise(self) -> None:
        history: list[Any] = []

        def step(st: Any) -> None:
            history.append(st)
            self.opt_progress.value = round(100.0 * (st.iteration + 1) / (st.iterations + 1), 1)
            it = np.array([h.iteration for h in history], dtype=float)
            self.opt_plot.data = (it, np.array([h.best_quality for h in history]),
                                  np.array([h.quality for h in history]))
            self.opt_plot.visible = True

        library = self.opt_scope.value == "the library"
        result = self.sim.run_with_progress(
            "optimising", lambda _p, cancel: self.tab.session.optimise(
                int(self.opt_iterations.value), library=library, per_object=int(self.opt_grasps.value),
                progress=step, cancel=cancel),
            buttons=(self.opt_button,), bar=self.opt_progress, text=self.opt_info)
        self.opt_info.content = format_optimum(result)
        self.opt_use.disabled = False
        self.tab.notify("Optimisation done", f"best Q {result.best_quality:.4g}", color="green")
