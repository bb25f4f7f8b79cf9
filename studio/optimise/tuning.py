"""The §III-B second step: pulley radii and springs tuned for simultaneous contact."""

from __future__ import annotations

import csv
import io
import itertools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from studio.design import GripperDesign
from studio.engine import Runner
from studio.errors import DesignError, JobCancelledError
from studio.mechanism import FingerMechanism
from studio.optimise.objective import CONTACT_CLASSES, GraspPoolObjective, ObjectPool, PoolTask, runner_or_local

# ---------------------------------------------------------------- §III-B: pulleys and springs


#: The small search of the second step: pulley radii within what the default pin, clearance,
#: wall and 18 mm link thickness allow (3.75-8.6 mm), spring stiffness around the defaults.
DEFAULT_TUNING_GRID: dict[str, tuple[float, ...]] = {
    "proximal_pulley_radius_mm": (6.0, 7.0, 8.1),
    "distal_pulley_radius_mm": (4.5, 6.0, 7.5),
    "proximal_spring_nmm_per_rad": (10.0, 20.0, 40.0),
    "distal_spring_nmm_per_rad": (5.5, 11.0, 22.0),
}


@dataclass(frozen=True)
class TuningCandidate:
    """One pulley/spring combination and how the links of its grasps met the objects."""

    values: Mapping[str, float]
    free_closing_ratio: float
    num_grasps: int
    contact_classes: Mapping[str, int]
    quality: float
    mean_contact_lag_mm: float = math.nan  # see `contact_lag_mm`; over fingers touching with both links
    error: str | None = None

    @property
    def num_unbalanced(self) -> int:
        """Grasps where only the proximal or only the distal links touch."""
        return int(self.contact_classes.get("proximal_only", 0) + self.contact_classes.get("distal_only", 0))

    @property
    def unbalanced_ratio(self) -> float:
        return self.num_unbalanced / self.num_grasps if self.num_grasps else math.inf

    def rank_key(self) -> tuple[float, float, float]:
        """Fewest unbalanced grasps (as a fraction of the pool), then the links closest together in time
        (smallest mean contact lag), then the highest Q."""
        if self.error is not None or not self.num_grasps:
            return (math.inf, math.inf, 0.0)
        lag = self.mean_contact_lag_mm if math.isfinite(self.mean_contact_lag_mm) else math.inf
        return (self.unbalanced_ratio, lag, -self.quality)

    def to_dict(self) -> dict[str, Any]:
        return {**dict(self.values), "free_closing_ratio": self.free_closing_ratio, "num_grasps": self.num_grasps,
                **{c: self.contact_classes.get(c, 0) for c in CONTACT_CLASSES},
                "unbalanced_ratio": self.unbalanced_ratio, "mean_contact_lag_mm": self.mean_contact_lag_mm,
                "quality": self.quality, "error": self.error}


@dataclass(frozen=True, eq=False)
class MechanismTuning:
    """The result of the second step: every candidate, ranked, and the design it picks."""

    base_design: GripperDesign
    candidates: tuple[TuningCandidate, ...]  # in grid order
    best: TuningCandidate
    best_design: GripperDesign
    baseline: TuningCandidate  # the base design itself
    objective: Mapping[str, Any]
    seconds: float

    def ranked(self) -> list[TuningCandidate]:
        return sorted(self.candidates, key=lambda c: c.rank_key())

    def table_csv(self) -> str:
        rows = [c.to_dict() for c in self.ranked()]
        buf = io.StringIO()
        if rows:
            w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
            w.writeheader()
            w.writerows(rows)
        return buf.getvalue()

    def to_dict(self) -> dict[str, Any]:
        return {"best": self.best.to_dict(), "baseline": self.baseline.to_dict(),
                "num_candidates": len(self.candidates), "objective": dict(self.objective),
                "ranked": [c.to_dict() for c in self.ranked()], "seconds": self.seconds}


def tune_mechanism(
    design: GripperDesign,
    objects: Sequence[str] | str = "all",
    per_object: int = 42,
    seed: int = 0,
    runner: Runner | None = None,
    *,
    grid: Mapping[str, Sequence[float]] | None = None,
    progress: Callable[[int, int], None] | None = None,
    cancel: Callable[[], bool] | None = None,
) -> MechanismTuning:
    """Paper §III-B, second step: pick pulley radii and springs so that the links reach the object together.

    Every combination of the grid (default `DEFAULT_TUNING_GRID`) is planned over the objects
    with the design's link lengths; the pick has the smallest share of grasps where only the
    proximal or only the distal links touch (ties: more four-link grasps, then higher Q). A
    combination the design rules refuse becomes a candidate with its error. All (candidate,
    object) pools run as one batch on the runner.

    Raises:
        JobCancelledError: `cancel` returned True.
    """
    t0 = time.perf_counter()
    grid = dict(grid or DEFAULT_TUNING_GRID)
    names = list(grid)
    objective = GraspPoolObjective(objects, per_object=per_object, seed=seed)
    combos = [dict(zip(names, values, strict=True)) for values in itertools.product(*(grid[n] for n in names))]
    base_values = {n: float(getattr(design, n)) for n in names}
    if base_values not in combos:
        combos.append(base_values)
    designs: list[GripperDesign | None] = []
    errors: list[str | None] = []
    for values in combos:
        try:
            designs.append(design.replace(**values))
            errors.append(None)
        except DesignError as exc:
            designs.append(None)
            errors.append(str(exc))
    tasks: list[PoolTask] = []
    owner: list[int] = []
    for i, d in enumerate(designs):
        if d is not None:
            for t in objective.tasks(d):
                tasks.append(t)
                owner.append(i)

    def on_progress(done: int, total: int) -> None:
        if cancel is not None and cancel():
            raise JobCancelledError("mechanism tuning cancelled")
        if progress is not None:
            progress(done, total)

    with runner_or_local(runner) as run:
        results = run.map(objective.evaluate, tasks, progress=on_progress)
    per_design: dict[int, list[ObjectPool]] = {}
    for i, r in zip(owner, results, strict=True):
        per_design.setdefault(i, []).append(r)
    candidates = []
    for i, (values, d, err) in enumerate(zip(combos, designs, errors, strict=True)):
        if d is None:
            candidates.append(TuningCandidate(values, math.nan, 0, {}, 0.0, error=err))
            continue
        score = objective.combine(d, per_design[i])
        candidates.append(TuningCandidate(values, FingerMechanism.from_design(d).free_closing_ratio(),
                                          score.num_grasps, dict(score.extra["contact_classes"]), score.quality,
                                          score.extra["mean_contact_lag_mm"]))
    best = min(candidates, key=lambda c: c.rank_key())
    baseline = candidates[combos.index(base_values)]
    return MechanismTuning(design, tuple(candidates), best, design.replace(**best.values), baseline,
                           objective.describe(), time.perf_counter() - t0)
