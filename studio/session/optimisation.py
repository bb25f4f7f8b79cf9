"""The Session's optimisation: simulated annealing of the link lengths (studio.optimise.anneal), and the
physics search (studio.optimise.search: NSGA-II over lift trials, hold rate alone or a Pareto front)."""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Sequence

from studio.engine import InProcessRunner
from studio.errors import StudioError
from studio.optimise import AnnealResult, AnnealStep, OptimiseError, anneal
from studio.optimise.physics import Evaluation
from studio.optimise.search import SearchResult, SearchSettings, budget_for, search
from studio.session.history import HistoryPart
from studio.session.scene import ScenePart
from studio.session.state import Change


class OptimisationPart(HistoryPart, ScenePart):
    """An annealing run over the current object or the library, and applying its best design."""

    def optimise(self, iterations: int = 20, *, library: bool = False, per_object: int = 10, seed: int = 0,
                 progress: Callable[[AnnealStep], None] | None = None,
                 cancel: Callable[[], bool] | None = None) -> AnnealResult:
        """Simulated annealing of the link lengths (studio.optimise.anneal), maximising the pool's Q.

        Args:
            iterations: proposals after the seed (the paper: 200).
            library: optimise over every library object (the paper) instead of the current one.
            per_object: grasps planned per object and candidate.
            seed: proposals, acceptance draws and the planner.
            progress: called with each AnnealStep as it completes.
            cancel: polled before each candidate; True raises JobCancelledError.

        Returns:
            The AnnealResult (kept as `optimum`; `use_optimum()` applies its best design).
        """
        objects = self._optimise_objects(library)
        self._optimum = anneal(self._design, objects, iterations, seed, per_object=per_object, progress=progress,
                               cancel=cancel)
        return self._optimum

    def _optimise_objects(self, library: bool) -> list[str] | str:
        if library:
            return "all"
        obj = self._require_object("optimise")
        if obj.name in self._uploaded:
            raise StudioError("the optimiser plans on library objects; choose one of the library's objects")
        return [obj.name]

    def optimise_physics(self, objective: str = "pareto", *, vary: Sequence[str] = (), library: bool = False,
                         per_object: int = 1, q_per_object: int = 10, population: int = 4, iterations: int = 8,
                         seed: int = 0, engine: str = "mujoco", cross_check: bool = True,
                         on_generation: Callable[[Sequence[Evaluation], int], None] | None = None,
                         progress: Callable[[int, int], None] | None = None,
                         cancel: Callable[[], bool] | None = None) -> SearchResult:
        """NSGA-II over LIFT trials from planned grasps (studio.optimise.search), in this process.

        Args:
            objective: "hold" (the hold rate) or "pareto" (hold rate, Q, PLA mass, closing time, aperture).
            vary: extra fields or groups (studio.optimise.variables.VARY_GROUPS) beside the link lengths.
            library: every library object instead of the current one.
            per_object: grasps lifted per object and candidate; q_per_object: grasps planned for Q.
            population, iterations: trials per generation, and evaluations (rounded up to whole generations).
            engine: the trials' engine; with cross_check the chosen design is also run in the other.
            on_generation: called after each generation with the evaluations so far.

        Returns:
            The SearchResult (kept as `physics_result`; `use_front_point(i)` applies evaluation i's design).
        """
        if objective not in ("hold", "pareto"):
            raise OptimiseError(f"objective={objective!r} is not allowed here; allowed: hold, pareto")
        budget = budget_for(objective, self._optimise_objects(library), per_object, 1, engine, q_per_object)
        settings = SearchSettings(objective, budget, vary=tuple(vary), population=population,
                                  generations=max(1, math.ceil(iterations / max(population, 1))), seed=seed)
        with tempfile.TemporaryDirectory(prefix="studio-physopt-") as out, InProcessRunner() as runner:
            self._physics = search(settings, out, runner, self._design, on_generation=on_generation,
                                   progress=progress, cancel=cancel, cross_check_engine=cross_check)
        return self._physics

    @property
    def physics_result(self) -> SearchResult | None:
        return self._physics

    def use_front_point(self, index: int) -> Change:
        """Apply the design of evaluation `index` of the last physics search (an undo step)."""
        if self._physics is None:
            raise StudioError("nothing to apply: run the physics optimiser first")
        if not 0 <= index < len(self._physics.history):
            raise StudioError(f"evaluation {index} is not in the run; allowed: 0 to {len(self._physics.history) - 1}")
        return self.set_design(self._physics.design(index))

    @property
    def optimum(self) -> AnnealResult | None:
        return self._optimum

    def use_optimum(self) -> Change:
        """Apply the last optimisation's best design (an undo step)."""
        if self._optimum is None:
            raise StudioError("nothing to apply: run the optimiser first")
        return self.set_design(self._optimum.best_design)
