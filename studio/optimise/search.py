"""Design by physics: Optuna NSGA-II over the link lengths (and the `--vary` fields), maximising the simulated
hold rate alone (`hold`) or with Q, mass, closing time and aperture (`pareto`). The only module that imports optuna.

The driver asks a whole generation (the population) of trials, evaluates them with one
`studio.physics.evaluate_designs` call on the runner (results in item order), and tells them in
trial order; the sampler is re-created before every ask with a seed drawn from (seed, trial
number), and NSGA-II keeps its generations and parents in the storage. So a trial's parameters
are a function of the seed and what the storage holds, nothing else: the same seed gives the
same history on 1 or 2 workers or Dask, and a run interrupted anywhere (while asking, evaluating
or telling) and rerun on the same directory re-evaluates the trials it had asked and ends where
the uninterrupted run ends. The storage is a JournalStorage on `study.journal` in the run directory.

Constraints (`Trial.set_constraint`, which Optuna 5 reads in place of the deprecated
`constraints_func`; each <= 0 when met): the design rules (the design can
be built), printability (every part a sound, watertight solid) and the print bed (the worst part's
overflow in mm). NSGA-II ranks infeasible trials behind feasible ones by their violation; they
stay in the history with their reason and are never chosen.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import optuna
from optuna.distributions import BaseDistribution, FloatDistribution
from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend
from optuna.trial import FrozenTrial, TrialState

from studio.design import GripperDesign
from studio.engine import Runner
from studio.errors import JobCancelledError
from studio.files import prepare_output_dir
from studio.jsonable import finite_or_none
from studio.optimise.objective import OptimiseError
from studio.optimise.physics import CONSTRAINTS, Evaluation, PhysicsBudget, evaluate_designs
from studio.optimise.physopt import OBJECTIVES, SearchResult, check_holdout_seeds, cross_check, format_search

__all__ = ["JOURNAL", "QuickRun", "SearchResult", "SearchSettings", "budget_for", "format_search", "open_study",
           "search"]
from studio.optimise.variables import parse_vary, variable_specs

STUDY_NAME = "physopt"
JOURNAL = "study.journal"
SEARCH_OBJECTIVES = ("hold", "pareto")


@dataclass(frozen=True)
class SearchSettings:
    """A physics optimisation: what to maximise, over which fields, with which budget, for how long."""

    objective: str
    budget: PhysicsBudget
    vary: tuple[str, ...] = ()
    population: int = 10
    generations: int = 20
    seed: int = 0

    def __post_init__(self) -> None:
        if self.objective not in SEARCH_OBJECTIVES:
            allowed = ", ".join(SEARCH_OBJECTIVES)
            raise OptimiseError(f"objective={self.objective!r} is not allowed here; allowed: {allowed}")
        if self.population < 2:
            raise OptimiseError(f"population={self.population} is not allowed; allowed: >= 2")
        if self.generations < 1:
            raise OptimiseError(f"generations={self.generations} is not allowed; allowed: >= 1")
        object.__setattr__(self, "vary", parse_vary(self.vary))

    @property
    def objectives(self) -> tuple[tuple[str, str], ...]:
        """(Evaluation attribute, "maximize"|"minimize") per objective."""
        return OBJECTIVES[self.objective]

    @property
    def evaluations(self) -> int:
        return self.population * self.generations

    def to_dict(self) -> dict[str, Any]:
        return {"objective": self.objective, "budget": self.budget.to_dict(), "vary": list(self.vary),
                "population": self.population, "generations": self.generations, "seed": self.seed,
                "variables": [s.name for s in variable_specs(self.vary)],
                "objectives": [list(o) for o in self.objectives], "constraints": list(CONSTRAINTS)}


#: called after each generation with the evaluations so far (trial order) and the generation index.
GenerationFn = Callable[[Sequence[Evaluation], int], None]


def _sampler(settings: SearchSettings, number: int) -> optuna.samplers.BaseSampler:
    seed = int(np.random.SeedSequence([settings.seed, number, 0x0B7]).generate_state(1)[0])
    return optuna.samplers.NSGAIISampler(population_size=settings.population, seed=seed)


def open_study(settings: SearchSettings, out_dir: Path, base: GripperDesign) -> optuna.Study:
    """Create the run's study, or load it to resume; a run directory made with other settings is refused."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    out_dir = prepare_output_dir(out_dir, "--out folder")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        storage = JournalStorage(JournalFileBackend(str(out_dir / JOURNAL)))
    directions = [optuna.study.StudyDirection.MAXIMIZE if d == "maximize" else optuna.study.StudyDirection.MINIMIZE
                  for _, d in settings.objectives]
    study = optuna.create_study(study_name=STUDY_NAME, storage=storage, directions=directions,
                                load_if_exists=True, sampler=_sampler(settings, 0))
    run = {k: v for k, v in settings.to_dict().items() if k != "generations"}  # more generations extend a run
    wanted = json.loads(json.dumps({"settings": run, "base": base.to_dict()}))
    stored = study.user_attrs.get("run")
    if stored is None:
        study.set_user_attr("run", wanted)
    elif stored != wanted:
        diff = sorted(k for k in {**stored["settings"], **wanted["settings"]}
                      if stored["settings"].get(k) != wanted["settings"].get(k))
        what = ", ".join(diff) if diff else "the base design"
        raise OptimiseError(f"--out {out_dir}: holds a run with other settings ({what}); allowed: the same "
                            "settings to resume it, or another --out")
    return study


def _distributions(settings: SearchSettings) -> dict[str, BaseDistribution]:
    out: dict[str, BaseDistribution] = {}
    for s in variable_specs(settings.vary):
        assert s.lo is not None and s.hi is not None
        out[s.name] = FloatDistribution(s.lo, s.hi, step=s.step) if s.step else FloatDistribution(s.lo, s.hi)
    return out


def _told_values(settings: SearchSettings, ev: Evaluation) -> list[float]:
    """The objective values told to Optuna: measured values, or the worst of each for what was not measured."""
    out = []
    for name, direction in settings.objectives:
        v = float(getattr(ev, name))
        out.append(v if math.isfinite(v) else (0.0 if direction == "maximize" else 1e9))
    return out


def _unjson(x: Any) -> Any:
    if x is None:
        return math.nan
    if isinstance(x, dict):
        return {k: _unjson(v) for k, v in x.items()}
    return x


def evaluations_of(study: optuna.Study) -> list[Evaluation]:
    """The study's told trials as Evaluations, in trial order."""
    return [Evaluation.from_dict(_unjson(t.user_attrs["evaluation"]))
            for t in sorted(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)), key=lambda t: t.number)]


def _ask_generation(study: optuna.Study, settings: SearchSettings, end: int) -> list[FrozenTrial]:
    dists = _distributions(settings)
    while len(study.get_trials(deepcopy=False)) < end:
        number = len(study.get_trials(deepcopy=False))
        study.sampler = _sampler(settings, number)
        trial = study.ask(fixed_distributions=dists)
        if trial.number != number:  # pragma: no cover - another process writes to the same journal
            raise OptimiseError(f"the study in {JOURNAL} is being written by another run; allowed: one run per --out")
    return sorted((t for t in study.get_trials(deepcopy=False) if t.state == TrialState.RUNNING),
                  key=lambda t: t.number)


def search(settings: SearchSettings, out_dir: str | Path, runner: Runner, base: GripperDesign | None = None, *,
           on_generation: GenerationFn | None = None, progress: Callable[[int, int], None] | None = None,
           cancel: Callable[[], bool] | None = None, cross_check_engine: bool = True,
           holdout_seeds: int = 0) -> SearchResult:
    """Run (or resume) the NSGA-II search in `out_dir`; then cross-check the chosen design in the other engine.

    Args:
        settings: objective, budget, variables, population, generations and seed.
        out_dir: the run directory (the study's journal lives there; the same directory resumes).
        runner: where the evaluations run (`studio.engine.make_runner`).
        base: every field that is not varied (default: the built-in design).
        on_generation: called after each generation with all evaluations so far.
        progress: `progress(done, total)` over the run's evaluations (tasks within a generation included).
        cancel: polled between tasks; True raises JobCancelledError (the study keeps what was told).
        cross_check_engine: evaluate the chosen and the paper's design in the other engine too.
        holdout_seeds: with the cross-check, also score the chosen and the paper's design on this many
            planner seeds after the search's own (`physopt.cross_check`); it does not enter the run's
            settings, so a finished run can be re-scored with more seeds.
    """
    t0 = time.perf_counter()
    check_holdout_seeds(holdout_seeds)  # before the run, not after it
    base = base or GripperDesign()
    out = prepare_output_dir(out_dir, "--out folder")
    study = open_study(settings, out, base)
    names = [s.name for s in variable_specs(settings.vary)]
    total = settings.evaluations
    for g in range(settings.generations):
        pending = _ask_generation(study, settings, (g + 1) * settings.population)
        if not pending:
            continue
        _evaluate_and_tell(study, settings, base, names, pending, runner, _task_progress(
            len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))), len(pending), total, progress,
            cancel))
        if on_generation is not None:
            on_generation(evaluations_of(study), g)
    history = evaluations_of(study)[:total]
    result = SearchResult.build(settings, base, names, history, runner.description, time.perf_counter() - t0)
    if cross_check_engine and result.chosen is not None:
        result = replace(result, cross=cross_check(result, runner, holdout_seeds))
    return result


def _task_progress(done_before: int, size: int, total: int, progress: Callable[[int, int], None] | None,
                   cancel: Callable[[], bool] | None) -> Callable[[int, int], None]:
    """The runner's per-task progress as evaluations of the run; raises JobCancelledError when asked to stop."""

    def on_task(d: int, n: int) -> None:
        if cancel is not None and cancel():
            raise JobCancelledError("optimisation cancelled")
        if progress is not None:
            progress(done_before + size * d // max(n, 1), total)

    return on_task


#: The user attribute of a trial whose design had been evaluated before: the number of the trial it copies.
REUSED_FROM = "reused_from"


def _evaluate_and_tell(study: optuna.Study, settings: SearchSettings, base: GripperDesign, names: Sequence[str],
                       pending: Sequence[FrozenTrial], runner: Runner, on_task: Callable[[int, int], None]) -> None:
    """Evaluate a generation's asked trials in one map and tell them in trial order.

    An evaluation is deterministic, so a design that was evaluated before (an earlier told trial, or an
    earlier trial of this generation with the same values) is not simulated again: its evaluation is
    copied, with no time of its own. NSGA-II proposes such copies once its population has converged."""

    def key_of(t: FrozenTrial) -> tuple[float, ...]:
        return tuple(float(t.params[n]) for n in names)

    earlier: dict[tuple[float, ...], FrozenTrial] = {}
    for t in sorted(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)), key=lambda t: t.number):
        earlier.setdefault(key_of(t), t)
    keys = [key_of(t) for t in pending]
    fresh = list(dict.fromkeys(k for k in keys if k not in earlier))
    evaluated = dict(zip(fresh, evaluate_designs(base, names, [list(k) for k in fresh], settings.budget, runner,
                                                 progress=on_task) if fresh else [], strict=True))
    first_in_generation: dict[tuple[float, ...], int] = {}
    for t, key in zip(pending, keys, strict=True):
        if key in earlier:
            source = earlier[key].number
            ev = Evaluation.from_dict(_unjson(earlier[key].user_attrs["evaluation"]))
        else:
            source, ev = first_in_generation.setdefault(key, t.number), evaluated[key]
        trial = optuna.trial.Trial(study, t._trial_id)
        if source != t.number:
            ev = replace(ev, plan_s=0.0, sim_s=0.0, cpu_s=0.0)
            trial.set_user_attr(REUSED_FROM, source)
        trial.set_user_attr("evaluation", finite_or_none(ev.to_dict()))
        with warnings.catch_warnings():  # a resumed trial may hold its (identical) constraints already
            warnings.simplefilter("ignore")
            for c in CONSTRAINTS:
                trial.set_constraint(c, float(ev.constraints[c]))
        study.tell(t.number, _told_values(settings, ev))


def budget_for(objective: str, objects: Sequence[str] | str, per_object: int, seeds: int, engine: str,
               q_per_object: int = 42) -> PhysicsBudget:
    """The physics budget of a run (q_per_object only matters to `pareto`, whose Q is an objective)."""
    return PhysicsBudget.of(objects, per_object=per_object, seeds=seeds, engine=engine,
                            q_per_object=q_per_object if objective == "pareto" else per_object)


@dataclass(frozen=True)
class QuickRun:
    """`--quick`: a run that finishes in a few minutes on a laptop, to see the whole pipeline."""

    objects: tuple[str, ...] = ("chips_can", "mug", "pet_bottle_500ml_empty")
    per_object: int = 1
    population: int = 4
    generations: int = 2
    q_per_object: int = 8
