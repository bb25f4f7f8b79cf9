"""The Session's optimisation: simulated annealing of the link lengths (studio.optimise.anneal)."""

from __future__ import annotations

from collections.abc import Callable

from studio.errors import StudioError
from studio.optimise import AnnealResult, AnnealStep, anneal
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
        objects: list[str] | str
        if library:
            objects = "all"
        else:
            obj = self._require_object("optimise")
            if obj.name in self._uploaded:
                raise StudioError("the optimiser plans on library objects; choose one of the library's objects")
            objects = [obj.name]
        self._optimum = anneal(self._design, objects, iterations, seed, per_object=per_object, progress=progress,
                               cancel=cancel)
        return self._optimum

    @property
    def optimum(self) -> AnnealResult | None:
        return self._optimum

    def use_optimum(self) -> Change:
        """Apply the last optimisation's best design (an undo step)."""
        if self._optimum is None:
            raise StudioError("nothing to apply: run the optimiser first")
        return self.set_design(self._optimum.best_design)
