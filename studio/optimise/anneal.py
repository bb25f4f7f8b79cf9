"""Simulated annealing of the link lengths (the paper's §III-B first step); see `studio.optimise`."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from studio.design import FieldSpec, GripperDesign, design_to_text, optimisable_fields, write_atomic
from studio.engine import InProcessRunner, Runner
from studio.errors import JobCancelledError
from studio.optimise.objective import CandidateScore, GraspPoolObjective, Objective, OptimiseError, score_design
from studio.optimise.paper import PAPER_ITERATIONS, PAPER_LENGTHS_MM

# ---------------------------------------------------------------- schedule, acceptance, proposals


@dataclass(frozen=True)
class AnnealSchedule:
    """Temperature and step schedule of the annealing (see the module docstring).

    Attributes:
        t_start: T0, the first iteration's temperature (relative drop of Q).
        t_end: the last iteration's temperature.
        dimension: D in T_k = T0·exp(-c·k^(1/D)) (GraspIt!/Ingber); the number of variables.
        step_start_ratio: proposal σ as a fraction of each bound's span at T0.
        step_end_ratio: the same at T_end.
    """

    t_start: float = 0.45
    t_end: float = 0.02
    dimension: int = 3
    step_start_ratio: float = 0.15
    step_end_ratio: float = 0.02

    def __post_init__(self) -> None:
        if not (self.t_start > self.t_end > 0):
            raise OptimiseError(f"schedule t_start={self.t_start} and t_end={self.t_end}: need t_start > t_end > 0")
        if self.dimension < 1:
            raise OptimiseError(f"schedule dimension={self.dimension}: must be >= 1")
        if not (0 < self.step_end_ratio <= self.step_start_ratio <= 1):
            raise OptimiseError("schedule step ratios: need 0 < step_end_ratio <= step_start_ratio <= 1")

    def cooling_rate(self, iterations: int) -> float:
        """c such that the temperature reaches t_end at iteration `iterations - 1`."""
        last = max(iterations - 1, 1)
        return math.log(self.t_start / self.t_end) / last ** (1.0 / self.dimension)

    def temperature(self, k: int, iterations: int) -> float:
        """T_k = T0·exp(-c·k^(1/D)), k = 0..iterations-1."""
        return self.t_start * math.exp(-self.cooling_rate(iterations) * k ** (1.0 / self.dimension))

    def step_ratio(self, temperature: float) -> float:
        """Proposal σ / span: linear in the temperature between the start and end ratios."""
        frac = (temperature - self.t_end) / (self.t_start - self.t_end)
        frac = min(max(frac, 0.0), 1.0)
        return self.step_end_ratio + (self.step_start_ratio - self.step_end_ratio) * frac


def acceptance_probability(q_current: float, q_new: float, temperature: float, q_ref: float) -> float:
    """Probability of moving from a candidate scoring q_current to one scoring q_new (maximising Q).

    1 when q_new >= q_current or when no candidate has scored yet (q_ref <= 0); otherwise
    exp(-(q_current - q_new) / (temperature · q_ref)).
    """
    if q_new >= q_current or q_ref <= 0.0:
        return 1.0
    return math.exp(-(q_current - q_new) / (temperature * q_ref))


def reflect_into(value: float, lo: float, hi: float) -> float:
    """Mirror a value at the bounds until it lies in [lo, hi] (keeps a Gaussian step symmetric)."""
    span = hi - lo
    if span <= 0:
        return lo
    t = (value - lo) % (2 * span)
    return lo + (t if t <= span else 2 * span - t)


def snap_to_step(value: float, spec: FieldSpec) -> float:
    """Round to the field's step (0.1 mm for the links) and stay within its bounds."""
    assert spec.lo is not None and spec.hi is not None
    step = spec.step or 0.0
    if step > 0:
        value = spec.lo + round((value - spec.lo) / step) * step
    return round(min(max(value, spec.lo), spec.hi), 9)


def propose(current: Sequence[float], specs: Sequence[FieldSpec], step_ratio: float,
            normals: Sequence[float] | np.ndarray) -> tuple[float, ...]:
    """A Gaussian neighbour of `current` given standard-normal draws (one per variable)."""
    out = []
    for x, spec, z in zip(current, specs, normals, strict=True):
        assert spec.lo is not None and spec.hi is not None
        sigma = step_ratio * (spec.hi - spec.lo)
        out.append(snap_to_step(reflect_into(x + sigma * z, spec.lo, spec.hi), spec))
    return tuple(out)



# ---------------------------------------------------------------- the annealing


@dataclass(frozen=True)
class AnnealStep:
    """One row of the history (iteration 0 is the seed)."""

    iteration: int
    iterations: int
    candidate_mm: tuple[float, ...]
    quality: float
    accepted: bool
    temperature: float
    acceptance_probability: float
    current_mm: tuple[float, ...]
    current_quality: float
    best_mm: tuple[float, ...]
    best_quality: float
    num_grasps: int
    num_force_closure: int
    reasons: Mapping[str, int]
    cached: bool


@dataclass(frozen=True, eq=False)
class AnnealResult:
    """A finished annealing run: the best design, the history and the settings that made it."""

    fields: tuple[str, ...]
    seed_design: GripperDesign
    best_design: GripperDesign
    best_quality: float
    seed_quality: float
    history: tuple[AnnealStep, ...]
    seed: int
    iterations: int
    schedule: AnnealSchedule
    objective: Mapping[str, Any]
    num_evaluations: int
    reason_totals: Mapping[str, int]
    seconds: float
    runner: str

    @property
    def best_mm(self) -> tuple[float, ...]:
        return tuple(getattr(self.best_design, f) for f in self.fields)

    def comparison(self) -> list[dict[str, Any]]:
        """Our best link lengths beside the paper's 34.2 / 58.4 / 44.4 mm."""
        return [{"field": f, "ours_mm": getattr(self.best_design, f), "paper_mm": PAPER_LENGTHS_MM.get(f),
                 "seed_mm": getattr(self.seed_design, f)} for f in self.fields]

    def history_csv(self) -> str:
        """iteration, candidate (one column per field), Q, accepted, temperature and the rest."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["iteration", *self.fields, "Q", "accepted", "temperature", "acceptance_probability",
                    "current_Q", "best_Q", "num_grasps", "num_force_closure", "cached", "reasons"])
        for s in self.history:
            w.writerow([s.iteration, *(f"{v:.1f}" for v in s.candidate_mm), repr(s.quality), int(s.accepted),
                        f"{s.temperature:.6g}", f"{s.acceptance_probability:.6g}", repr(s.current_quality),
                        repr(s.best_quality), s.num_grasps, s.num_force_closure, int(s.cached),
                        json.dumps(dict(s.reasons), sort_keys=True)])
        return buf.getvalue()

    def to_dict(self) -> dict[str, Any]:
        return {
            "fields": list(self.fields), "best_mm": list(self.best_mm), "best_quality": self.best_quality,
            "seed_mm": [getattr(self.seed_design, f) for f in self.fields], "seed_quality": self.seed_quality,
            "paper_mm": [PAPER_LENGTHS_MM.get(f) for f in self.fields], "comparison": self.comparison(),
            "iterations": self.iterations, "seed": self.seed, "num_evaluations": self.num_evaluations,
            "num_accepted": sum(s.accepted for s in self.history[1:]),
            "reason_totals": dict(self.reason_totals), "schedule": vars(self.schedule),
            "objective": dict(self.objective), "seconds": self.seconds, "runner": self.runner,
        }

    def save(self, out_dir: str | os.PathLike[str], *, plot: bool = True) -> dict[str, Path]:
        """Write history.csv, best_design.toml, result.json and (with plot) convergence.png."""
        out = Path(out_dir)
        paths = {
            "history": write_atomic(out / "history.csv", self.history_csv()),
            "best_design": write_atomic(out / "best_design.toml", design_to_text(self.best_design, "toml")),
            "result": write_atomic(out / "result.json", json.dumps(self.to_dict(), indent=2) + "\n"),
        }
        if plot:
            paths["plot"] = write_atomic(out / "convergence.png", convergence_png(self))
        return paths


def anneal(
    design: GripperDesign | None = None,
    objects: Sequence[str] | str = "all",
    iterations: int = PAPER_ITERATIONS,
    seed: int = 0,
    runner: Runner | None = None,
    *,
    per_object: int = 42,
    objective: Objective | None = None,
    schedule: AnnealSchedule | None = None,
    progress: Callable[[AnnealStep], None] | None = None,
    cancel: Callable[[], bool] | None = None,
) -> AnnealResult:
    """Simulated annealing of knuckle, proximal and distal length (paper §III-B, §IV).

    Args:
        design: every other field (pulleys, springs, mechanism, …); its link lengths are replaced
            by the seed at the bounds' mean. Default: the built-in design.
        objects: object names, or "all" for the library (the paper's 18 objects).
        iterations: proposals after the seed (paper: 200).
        seed: seeds the proposals, the acceptance draws and the grasp planner.
        runner: where the grasp pools are planned (`studio.engine.make_runner`); default in-process.
        per_object: grasps planned per object (18 × 42 ≈ the paper's 760).
        objective: what to maximise; default `GraspPoolObjective(objects, per_object, seed)`.
        schedule: temperature and step schedule; default `AnnealSchedule()`.
        progress: called with each `AnnealStep` (iteration, best_quality, …) as it completes.
        cancel: polled before each candidate and between its tasks; True raises JobCancelledError.

    Returns:
        The best design found, its Q and the full history.

    Raises:
        JobCancelledError: `cancel` returned True.
        OptimiseError: bad settings.
    """
    if iterations < 0:
        raise OptimiseError(f"iterations={iterations} is not allowed; allowed: >= 0")
    t0 = time.perf_counter()
    base = design or GripperDesign()
    schedule = schedule or AnnealSchedule()
    own_runner = runner is None
    runner = runner or InProcessRunner()
    if objective is None:
        objective = GraspPoolObjective(objects, per_object=per_object, seed=seed)
    specs = optimisable_fields()
    scorer = _Scorer(objective, base, tuple(s.name for s in specs), runner, cancel)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5A]))
    try:
        history = _chain(scorer, specs, iterations, schedule, rng, progress)
    finally:
        if own_runner:
            runner.close()
    seed_step, last = history[0], history[-1]
    return AnnealResult(
        fields=scorer.names, seed_design=scorer.design(seed_step.candidate_mm),
        best_design=scorer.design(last.best_mm), best_quality=last.best_quality,
        seed_quality=seed_step.quality, history=tuple(history), seed=seed, iterations=iterations,
        schedule=schedule, objective=objective.describe(), num_evaluations=len(scorer.cache),
        reason_totals=dict(scorer.totals), seconds=time.perf_counter() - t0, runner=runner.description,
    )


class _Scorer:
    """Scores candidate link lengths once each (a revisited candidate comes from the cache)."""

    def __init__(self, objective: Objective, base: GripperDesign, names: tuple[str, ...], runner: Runner,
                 cancel: Callable[[], bool] | None) -> None:
        self.objective, self.base, self.names, self.runner, self.cancel = objective, base, names, runner, cancel
        self.cache: dict[tuple[float, ...], CandidateScore] = {}
        self.totals: Counter[str] = Counter()

    def check(self) -> None:
        if self.cancel is not None and self.cancel():
            raise JobCancelledError("optimisation cancelled")

    def design(self, x: tuple[float, ...]) -> GripperDesign:
        return self.base.replace(**dict(zip(self.names, x, strict=True)))

    def __call__(self, x: tuple[float, ...]) -> tuple[CandidateScore, bool]:
        if x in self.cache:
            return self.cache[x], True
        self.check()
        score = score_design(self.objective, self.design(x), self.runner, self.check)
        self.cache[x] = score
        self.totals.update(score.reasons)
        return score, False


def _chain(scorer: _Scorer, specs: Sequence[FieldSpec], iterations: int, schedule: AnnealSchedule,
           rng: np.random.Generator, progress: Callable[[AnnealStep], None] | None) -> list[AnnealStep]:
    """The Markov chain from the seed at the bounds' mean: one step per proposal, the seed first."""
    x0 = tuple(snap_to_step((s.lo + s.hi) / 2, s) for s in specs)  # type: ignore[operator]
    s0, _ = scorer(x0)
    current, q_cur = x0, s0.quality
    best, q_best = x0, s0.quality
    history = [AnnealStep(0, iterations, x0, s0.quality, True, schedule.temperature(0, max(iterations, 1)),
                          1.0, x0, q_cur, best, q_best, s0.num_grasps, s0.num_force_closure,
                          dict(s0.reasons), False)]
    if progress is not None:
        progress(history[0])
    for k in range(iterations):
        temperature = schedule.temperature(k, iterations)
        normals = rng.standard_normal(len(specs))
        u = float(rng.random())
        x = propose(current, specs, schedule.step_ratio(temperature), normals)
        score, cached = scorer(x)
        p = acceptance_probability(q_cur, score.quality, temperature, q_best)
        accepted = u < p
        if accepted:
            current, q_cur = x, score.quality
        if score.quality > q_best:
            best, q_best = x, score.quality
        step = AnnealStep(k + 1, iterations, x, score.quality, accepted, temperature, p, current, q_cur,
                          best, q_best, score.num_grasps, score.num_force_closure, dict(score.reasons), cached)
        history.append(step)
        if progress is not None:
            progress(step)
    return history


def convergence_png(result: AnnealResult) -> bytes:
    """The convergence plot (candidate Q, current Q, best Q and temperature per iteration) as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    it = [s.iteration for s in result.history]
    fig = Figure(figsize=(8, 4.5), dpi=100)
    ax = fig.add_subplot(1, 1, 1)
    ax.scatter(it, [s.quality for s in result.history], s=8, c=["tab:green" if s.accepted else "tab:gray"
                                                               for s in result.history], label="candidate Q")
    ax.plot(it, [s.current_quality for s in result.history], color="tab:blue", lw=1, label="current Q")
    ax.plot(it, [s.best_quality for s in result.history], color="tab:red", lw=2, label="best Q")
    ax.set_xlabel("iteration")
    ax.set_ylabel("Q (Σ wrench-space volume)")
    ax2 = ax.twinx()
    ax2.plot(it, [s.temperature for s in result.history], color="tab:orange", lw=1, ls="--", label="temperature")
    ax2.set_ylabel("temperature")
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="lower right", fontsize=8)
    best = ", ".join(f"{v:.1f}" for v in result.best_mm)
    ax.set_title(f"simulated annealing: best ({best}) mm, Q = {result.best_quality:.4g}", fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()
