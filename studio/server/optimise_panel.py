"""The Optimise tab: the paper's annealing of the link lengths (Q) with its convergence plot, or the physics
search (hold rate, or the Pareto front of hold rate, Q, mass, closing time and aperture) with its front drawn
live; the best design, or any front point picked from a dropdown, can be loaded into the tab."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import viser

from studio.errors import StudioError
from studio.optimise.physics import Evaluation
from studio.optimise.physopt import OBJECTIVES, choose, format_search, front_of, front_rgb, point_label
from studio.optimise.variables import VARY_GROUPS
from studio.server.simulate_panel import SimulatePanel
from studio.server.tab_config import TabHost
from studio.session import format_optimum

#: The objective dropdown's labels and the objective each stands for.
OBJECTIVE_LABELS: dict[str, str] = {"Q (paper, annealing)": "q", "hold rate (physics)": "hold",
                                    "Pareto front (physics)": "pareto"}
NO_FRONT = "(no physics run yet)"


class OptimisePanel:
    """The Optimise tab's controls; the run is a Session call queued on the tab's worker."""

    def __init__(self, tab: TabHost, gui: viser.GuiApi, sim: SimulatePanel) -> None:
        self.tab = tab
        self.sim = sim  # the Simulate tab: its progress bar, Cancel button, player and replay page
        self.opt_objective: Any = gui.add_dropdown("Objective", tuple(OBJECTIVE_LABELS), initial_value="Q (paper, "
                                                   "annealing)", hint="Q: the paper's wrench-space volume; hold and "
                                                   "Pareto: NSGA-II over lift trials from planned grasps (MuJoCo)")
        self.opt_iterations: Any = gui.add_slider("Iterations", min=1, max=200, step=1, initial_value=20,
                                                  hint="proposals after the seed (the paper: 200); physics: "
                                                  "evaluations, rounded up to whole generations")
        self.opt_scope: Any = gui.add_dropdown("Objects", ("this object", "the library"), initial_value="this object")
        self.opt_grasps: Any = gui.add_slider("Grasps per object and candidate", min=1, max=42, step=1,
                                              initial_value=10, hint="grasps planned for Q")
        self.opt_trials: Any = gui.add_slider("Lift trials per object", min=1, max=8, step=1, initial_value=1,
                                              hint="physics: planned grasps lifted per object and candidate")
        self.opt_population: Any = gui.add_slider("Population", min=2, max=20, step=1, initial_value=4,
                                                  hint="physics: NSGA-II trials per generation")
        self.opt_vary: dict[str, Any] = {
            group: gui.add_checkbox(f"Vary {group.replace('_', ' ')}", False, hint=", ".join(fields))
            for group, fields in VARY_GROUPS.items()}
        self.opt_button = gui.add_button("Optimise link lengths", icon=viser.Icon.CHART_LINE, color="orange")
        self.opt_button.on_click(lambda _e: tab.start_job("optimise", self._optimise))
        self.opt_progress: Any = gui.add_progress_bar(0.0, animated=True, visible=False)
        self.opt_plot: Any = gui.add_uplot(
            (np.zeros(1), np.zeros(1), np.zeros(1)),
            series=({"label": "iteration"}, {"label": "best Q", "stroke": "#e8743b", "width": 2},
                    {"label": "candidate Q", "stroke": "#3b7dd8", "width": 1}),
            scales={"x": {"time": False}}, axes=({"label": "iteration"}, {}), title="Convergence", height=180,
            visible=False)
        self.opt_front: Any = gui.add_image(np.full((2, 2, 3), 255, dtype=np.uint8), label="Front", format="png",
                                            visible=False)
        self.opt_info = gui.add_markdown("*Simulated annealing of knuckle, proximal and distal length "
                                         "(paper §III-B), maximising Q over the grasp pool.*")
        self.opt_use = gui.add_button("Use the best design", icon=viser.Icon.CHECK, disabled=True)
        self.opt_use.on_click(lambda _e: tab.submit(
            "history", lambda: tab.after_design_change(tab.session.use_optimum(), "Use the best design")))
        self.opt_point: Any = gui.add_dropdown("Front point", (NO_FRONT,), initial_value=NO_FRONT, disabled=True,
                                               hint="a point of the physics run's front (#trial: hold rate, Q, "
                                               "PLA mass, closing time, aperture)")
        self.opt_load = gui.add_button("Load this front point", icon=viser.Icon.UPLOAD, disabled=True)
        self.opt_load.on_click(lambda _e: tab.submit("history", self._load_point))
        self._front: list[int] = []

    @property
    def objective(self) -> str:
        return OBJECTIVE_LABELS[self.opt_objective.value]

    def vary(self) -> tuple[str, ...]:
        return tuple(g for g, box in self.opt_vary.items() if box.value)

    def _optimise(self) -> None:
        if self.objective != "q":
            self._optimise_physics()
            return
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

    def _show_front(self, history: Sequence[Evaluation], _generation: int = 0) -> None:
        """Draw the front so far and list its points in the dropdown (called after each generation)."""
        objective = self.objective
        front = list(front_of(history, OBJECTIVES[objective]))
        chosen = choose(history, front)
        self._front = sorted(front, key=lambda i: (i != chosen, i))  # the chosen point first
        self.opt_front.image = front_rgb(history, front, objective)
        self.opt_front.visible = True
        labels = tuple(point_label(i, history[i]) for i in self._front) or (NO_FRONT,)
        self.opt_point.options = labels
        self.opt_point.value = labels[0]
        self.opt_point.disabled = self.opt_load.disabled = not self._front

    def _optimise_physics(self) -> None:
        objective, library = self.objective, self.opt_scope.value == "the library"
        result = self.sim.run_with_progress(
            "optimising in simulation", lambda p, cancel: self.tab.session.optimise_physics(
                objective, vary=self.vary(), library=library, per_object=int(self.opt_trials.value),
                q_per_object=int(self.opt_grasps.value), population=int(self.opt_population.value),
                iterations=int(self.opt_iterations.value), on_generation=self._show_front,
                progress=lambda d, t: p(d / max(t, 1)), cancel=cancel),
            buttons=(self.opt_button,), bar=self.opt_progress, text=self.opt_info)
        self._show_front(result.history)
        self.opt_info.content = "```\n" + format_search(result) + "\n```"
        self.tab.notify("Optimisation done", f"{len(result.front)} designs on the front", color="green")

    def selected_point(self) -> int:
        """The evaluation index of the dropdown's front point."""
        labels = list(self.opt_point.options)
        if not self._front or self.opt_point.value not in labels:
            raise StudioError("no front point selected: run the physics optimiser first")
        return self._front[labels.index(self.opt_point.value)]

    def _load_point(self) -> None:
        index = self.selected_point()
        self.tab.after_design_change(self.tab.session.use_front_point(index), f"Load front point #{index}")
