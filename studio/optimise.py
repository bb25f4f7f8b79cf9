"""The paper's design optimisation (§III-B, §IV): simulated annealing of the link lengths, the
pulley-ratio regression, and the second step that tunes pulleys and springs for simultaneous contact.

Units: mm for lengths, rad for joint angles, Q is dimensionless (the GraspIt! wrench-space volume
with torques divided by the object's radius). Pure numpy; candidate evaluations run on a
`studio.engine` runner and are pure functions of their inputs, so the driver's one random stream
makes a run reproducible whatever the number of workers.

Simulated annealing (`anneal`)
    Variables: knuckle, proximal and distal length within the paper's Table 1 (25-35, 45-75,
    25-45 mm), from `studio.design.optimisable_fields()`. Seed: the bounds' mean (30, 60, 35 mm).
    Objective: maximise Q = Σ wrench-space volume of the force-closed grasps of a grasp pool that
    is re-planned for every candidate (the contacts depend on the link lengths); the planner's
    seed is the same for every candidate (common random numbers), so Q differences come from the
    design. A candidate whose grasps are rejected (fingers collide, the object does not fit, the
    fingers cannot wrap) scores the volumes of the grasps that remain, and the rejection reasons
    are counted in the history.

    Temperature schedule (GraspIt!'s Ingber schedule, `simAnn.cpp`): T_k = T0·exp(-c·k^(1/D)),
    k = 0..K-1, D = 3 variables, c chosen so that T_{K-1} = T_end; defaults T0 = 0.45, T_end = 0.02.
    The temperature is dimensionless: it is compared with relative drops of Q.

    Acceptance (Metropolis on the relative drop): a candidate at least as good as the current one
    is accepted; a worse one with probability exp(-(Q_cur - Q_new) / (T_k · Q_ref)), where Q_ref is
    the best Q found so far. So at the start a 10 % drop is accepted with p ≈ 0.80, at the end with
    p ≈ 0.007. Before any candidate scores above 0, every candidate is accepted (a random walk).

    Proposals: Gaussian around the current point, σ_i = s_k·(hi_i - lo_i) with the step ratio
    s_k falling linearly with the temperature from 0.15 to 0.02; reflected into the bounds and
    rounded to the field's 0.1 mm step (so a repeated candidate is looked up, not re-planned).

Pulley-ratio regression (`fit_pulley_ratio`)
    ρ̂ = ΣΔq1Δq2 / ΣΔq1² through the origin over free-motion increments (both samples before any
    link of that finger is blocked), with the uncentred R² = 1 - Σ(Δq2 - ρ̂Δq1)² / ΣΔq2² that
    belongs to a no-intercept fit. Physics, stated honestly: with a floating pulley and the
    quasi-static closing law, free closing obeys r_j·f/2 = k_j·(q_j + preload_j), so
    dq2/dq1 = (r2·k1)/(r1·k2) exactly; the regression over free motion recovers what the design's
    springs and pulleys impose (`FingerMechanism.free_closing_ratio`), not an independent fact.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import os
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from studio.design import FieldSpec, GripperDesign, design_to_text, optimisable_fields, write_atomic
from studio.engine import InProcessRunner, Runner
from studio.errors import JobCancelledError, StudioError
from studio.mechanism import FingerMechanism

#: The paper's optimum (§IV) and pulley ratio, printed beside our results.
PAPER_LENGTHS_MM: dict[str, float] = {"knuckle_length_mm": 34.2, "proximal_length_mm": 58.4,
                                      "distal_length_mm": 44.4}
PAPER_PULLEY_RATIO = 1.35
PAPER_POOL_SIZE = 760
PAPER_ITERATIONS = 200


class OptimiseError(StudioError, ValueError):
    """Bad optimiser settings (names the setting and what is allowed)."""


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


# ---------------------------------------------------------------- objectives


@dataclass(frozen=True)
class CandidateScore:
    """The objective's verdict on one candidate: Q and what the pool looked like."""

    quality: float
    num_grasps: int = 0
    num_force_closure: int = 0
    reasons: Mapping[str, int] = field(default_factory=dict)  # rejected or zero-volume grasps, by reason
    extra: Mapping[str, Any] = field(default_factory=dict)


class Objective(Protocol):
    """How to score a candidate: split it into independent tasks, evaluate them, combine.

    `evaluate` must be a picklable, module-level function so that any runner can ship it; it
    must be a pure function of the task.
    """

    def tasks(self, design: GripperDesign) -> list[Any]: ...

    @property
    def evaluate(self) -> Callable[[Any], Any]: ...

    def combine(self, design: GripperDesign, results: Sequence[Any]) -> CandidateScore: ...

    def describe(self) -> dict[str, Any]: ...


def score_design(objective: Objective, design: GripperDesign, runner: Runner,
                 check: Callable[[], None] | None = None) -> CandidateScore:
    """Evaluate one design's tasks on the runner (in task order) and combine them."""
    tasks = objective.tasks(design)

    def on_progress(done: int, total: int) -> None:
        if check is not None:
            check()

    results = runner.map(objective.evaluate, tasks, progress=on_progress)
    return objective.combine(design, results)


# ---------------------------------------------------------------- the grasp-pool objective


@dataclass(frozen=True)
class PoolTask:
    """Plan one object's share of a candidate's grasp pool (plain data for any worker)."""

    fields: Mapping[str, Any]  # the candidate design
    object_name: str
    per_object: int
    seed: int
    keep_histories: bool = False


@dataclass(frozen=True, eq=False)
class ObjectPool:
    """One object's planned grasps, reduced to what the optimiser needs."""

    object_name: str
    num_requested: int
    volumes: np.ndarray  # (n,) wrench-space volume per grasp
    force_closure: np.ndarray  # (n,) bool
    contact_classes: Mapping[str, int]  # see CONTACT_CLASSES
    reasons: Mapping[str, int]
    histories: tuple[tuple[np.ndarray, np.ndarray], ...]  # per grasp and finger (q (H, 2), free (H,))
    contact_q_rad: np.ndarray  # (m, 2) final angles of the fingers whose both links touch
    contact_lag_mm: np.ndarray  # (m,) tendon travel between those fingers' first and second link contact
    seconds: float

    @property
    def num_grasps(self) -> int:
        return len(self.volumes)


#: How the links of a grasp meet the object: both proximal and distal links touch; only
#: proximal links (paper Fig. 10 left's failure: the contact forces push the object out); only
#: distal links (Fig. 10 right: a weak fingertip grasp). "all_four" counts the grasps where both
#: links of both fingers touch (a subset of "both").
CONTACT_CLASSES: tuple[str, ...] = ("both", "proximal_only", "distal_only", "all_four")

REASON_SHORTFALL = "no feasible grasp in the planner's budget (fingers collide, cannot wrap, or hit the table)"


def classify_contacts(links: set[tuple[int, str]]) -> list[str]:
    """The CONTACT_CLASSES a grasp with these (finger, link) contacts belongs to."""
    kinds = {link for _, link in links}
    out = []
    if kinds == {"proximal", "distal"}:
        out.append("both")
    elif kinds == {"proximal"}:
        out.append("proximal_only")
    elif kinds == {"distal"}:
        out.append("distal_only")
    if len(links) == 4:
        out.append("all_four")
    return out


def contact_lag_mm(mech: FingerMechanism, q_history_rad: np.ndarray, free_mask: np.ndarray,
                   q_final_rad: np.ndarray) -> float:
    """Tendon travel [mm] from a finger's first link contact to its second (0 = both links together).

    The first contact is taken at the last free-motion sample of the history (to its sampling);
    the second at the final angles. Travel is the mechanism's actuator-side take-up.
    """
    free = np.flatnonzero(np.asarray(free_mask, dtype=bool))
    q_first = q_history_rad[free[-1]] if len(free) else q_history_rad[0]
    return float(max(mech.tendon_travel_mm(q_final_rad) - mech.tendon_travel_mm(q_first), 0.0))


def plan_object(task: PoolTask) -> ObjectPool:
    """Plan one object's grasps for a candidate design (pure: the same task gives the same pool)."""
    from objects.library import get_object
    from studio.grasp.planner import plan_grasps

    t0 = time.perf_counter()
    design = GripperDesign(**task.fields)
    rejected: Counter[str] = Counter()
    grasps = plan_grasps(design, get_object(task.object_name), num_grasps=task.per_object, seed=task.seed,
                         rejections=rejected)
    classes: Counter[str] = Counter({c: 0 for c in CONTACT_CLASSES})
    reasons: Counter[str] = Counter({f"rejected: {r}": n for r, n in rejected.items() if n})
    for g in grasps:
        classes.update(classify_contacts(g.contact_links()))
        if not g.quality.force_closure:
            reason = g.quality.reason
            reasons[reason if reason.startswith("not force closure") else f"not force closure: {reason}"] += 1
    if len(grasps) < task.per_object:
        reasons[REASON_SHORTFALL] += task.per_object - len(grasps)
    mech = FingerMechanism.from_design(design)
    both_q, lags = [], []
    for g in grasps:
        for f in (0, 1):
            if {(f, "proximal"), (f, "distal")} <= g.contact_links():
                both_q.append(g.q_final_rad[f])
                lags.append(contact_lag_mm(mech, g.q_history_rad[:, f, :], g.free_mask[:, f], g.q_final_rad[f]))
    histories: tuple[tuple[np.ndarray, np.ndarray], ...] = ()
    if task.keep_histories:
        histories = tuple((g.q_history_rad[:, f, :], g.free_mask[:, f]) for g in grasps for f in (0, 1))
    return ObjectPool(
        object_name=task.object_name, num_requested=task.per_object,
        volumes=np.array([g.quality.volume for g in grasps], dtype=float),
        force_closure=np.array([g.quality.force_closure for g in grasps], dtype=bool),
        contact_classes=dict(classes), reasons=dict(reasons), histories=histories,
        contact_q_rad=np.array(both_q, dtype=float).reshape(-1, 2), contact_lag_mm=np.array(lags, dtype=float),
        seconds=time.perf_counter() - t0,
    )


def resolve_object_names(objects: Sequence[str] | str) -> tuple[str, ...]:
    """"all" (or ["all"]) -> the library's 18 names; other names are checked against the library."""
    from objects.library import get_spec, object_names

    if isinstance(objects, str):
        objects = [objects] if objects == "all" else [o.strip() for o in objects.split(",") if o.strip()]
    names = list(objects)
    if names == ["all"]:
        return tuple(object_names())
    if not names:
        raise OptimiseError("objects: the list is empty; give object names or 'all'")
    for n in names:
        get_spec(n)  # raises ObjectError naming the known objects
    return tuple(names)


class GraspPoolObjective:
    """Q of a grasp pool re-planned for each candidate: one task per object.

    Objects are submitted longest-first by their last measured planning time (so two workers
    stay busy to the end); results are combined in library order, so Q is bit-identical for any
    number of workers.

    Args:
        objects: object names or "all".
        per_object: grasps requested per object.
        seed: the planner's seed, the same for every candidate (common random numbers).
    """

    def __init__(self, objects: Sequence[str] | str = "all", per_object: int = 42, seed: int = 0) -> None:
        if per_object < 1:
            raise OptimiseError(f"per_object={per_object} is not allowed; allowed: >= 1")
        self.objects = resolve_object_names(objects)
        self.per_object = per_object
        self.seed = seed
        self._cost: dict[str, float] = {}

    evaluate = staticmethod(plan_object)

    def tasks(self, design: GripperDesign, keep_histories: bool = False) -> list[PoolTask]:
        fields = design.to_dict()
        order = sorted(self.objects, key=lambda n: -self._cost.get(n, 0.0))
        return [PoolTask(fields, n, self.per_object, self.seed, keep_histories) for n in order]

    def pools(self, design: GripperDesign, runner: Runner, check: Callable[[], None] | None = None,
              keep_histories: bool = False) -> list[ObjectPool]:
        """Every object's pool for one design, in library order (with the joint histories if asked)."""

        def on_progress(done: int, total: int) -> None:
            if check is not None:
                check()

        results = runner.map(self.evaluate, self.tasks(design, keep_histories), progress=on_progress)
        for r in results:
            self._cost[r.object_name] = r.seconds
        by_name = {r.object_name: r for r in results}
        return [by_name[n] for n in self.objects]

    def combine(self, design: GripperDesign, results: Sequence[ObjectPool]) -> CandidateScore:
        by_name = {r.object_name: r for r in results}
        ordered = [by_name[n] for n in self.objects]
        for r in ordered:
            self._cost[r.object_name] = r.seconds
        from studio.grasp.quality import pool_quality

        q = 0.0
        reasons: Counter[str] = Counter()
        classes: Counter[str] = Counter()
        for r in ordered:
            q += pool_quality(r.volumes, r.force_closure)
            reasons.update(r.reasons)
            classes.update(r.contact_classes)
        lags = np.concatenate([r.contact_lag_mm for r in ordered]) if ordered else np.zeros(0)
        return CandidateScore(
            quality=q, num_grasps=sum(r.num_grasps for r in ordered),
            num_force_closure=int(sum(int(r.force_closure.sum()) for r in ordered)),
            reasons=dict(reasons),
            extra={"contact_classes": dict(classes),
                   "mean_contact_lag_mm": float(lags.mean()) if len(lags) else math.nan},
        )

    def describe(self) -> dict[str, Any]:
        return {"name": "grasp pool Q (Σ wrench-space volume of force-closed grasps)",
                "objects": list(self.objects), "per_object": self.per_object, "planner_seed": self.seed}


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
    names = tuple(s.name for s in specs)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5A]))

    def check() -> None:
        if cancel is not None and cancel():
            raise JobCancelledError("optimisation cancelled")

    cache: dict[tuple[float, ...], CandidateScore] = {}
    totals: Counter[str] = Counter()

    def evaluate(x: tuple[float, ...]) -> tuple[CandidateScore, bool]:
        if x in cache:
            return cache[x], True
        check()
        score = score_design(objective, base.replace(**dict(zip(names, x, strict=True))), runner, check)
        cache[x] = score
        totals.update(score.reasons)
        return score, False

    try:
        x0 = tuple(snap_to_step((s.lo + s.hi) / 2, s) for s in specs)  # type: ignore[operator]
        s0, _ = evaluate(x0)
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
            score, cached = evaluate(x)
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
    finally:
        if own_runner:
            runner.close()
    return AnnealResult(
        fields=names, seed_design=base.replace(**dict(zip(names, x0, strict=True))),
        best_design=base.replace(**dict(zip(names, best, strict=True))), best_quality=q_best,
        seed_quality=s0.quality, history=tuple(history), seed=seed, iterations=iterations, schedule=schedule,
        objective=objective.describe(), num_evaluations=len(cache), reason_totals=dict(totals),
        seconds=time.perf_counter() - t0, runner=runner.description,
    )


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


# ---------------------------------------------------------------- pulley-ratio regression


@dataclass(frozen=True)
class PulleyRatioFit:
    """ρ̂ = ΣΔq1Δq2/ΣΔq1² over free-motion increments, with the uncentred R² and the counts."""

    ratio: float
    r_squared: float
    num_used: int  # histories (finger closings) that gave at least one sample
    num_histories: int  # histories offered (two per grasp: one per finger)
    num_samples: int  # free-motion increments used
    num_excluded: int  # increments excluded (a link blocked at either end, or no motion)

    def to_dict(self) -> dict[str, Any]:
        return dict(vars(self))


def fit_pulley_ratio(histories: Iterable[tuple[np.ndarray, np.ndarray]],
                     joint_limits_rad: Sequence[float] | None = None,
                     open_stops_rad: Sequence[float] = (0.0, 0.0)) -> PulleyRatioFit:
    """Regress distal on proximal joint displacement through the origin over free motion.

    Args:
        histories: per finger closing, `(q, free)`: q (T, 2) proximal and distal angles [rad] in
            time order, free (T,) True while neither link of that finger is blocked by contact.
        joint_limits_rad: the joints' flexion stops. When given, an increment that starts or
            ends with a joint at one of its stops (the open stop `open_stops_rad`, where the spring
            preload holds it until the tendon force overcomes it, or the flexion stop) is excluded
            too: a stop blocks that link as a contact does. None: the contact masks only.
        open_stops_rad: the joints' open stops.

    Returns:
        The fit; ratio and R² are NaN when no free-motion increment exists.
    """
    x_parts: list[np.ndarray] = []
    y_parts: list[np.ndarray] = []
    num_h = num_g = excluded = 0
    limits = None if joint_limits_rad is None else np.asarray(joint_limits_rad, dtype=float) - 1e-9
    opens = np.asarray(open_stops_rad, dtype=float) + 1e-9
    for q, free in histories:
        q = np.asarray(q, dtype=float)
        free = np.asarray(free, dtype=bool)
        num_h += 1
        if len(q) < 2:
            continue
        d = np.diff(q, axis=0)
        ok = free[1:] & free[:-1] & (np.abs(d).sum(axis=1) > 0)
        if limits is not None:
            at_stop = (q <= opens) | (q >= limits)
            ok &= ~at_stop[1:].any(axis=1) & ~at_stop[:-1].any(axis=1)
        excluded += int((~ok).sum())
        if ok.any():
            num_g += 1
            x_parts.append(d[ok, 0])
            y_parts.append(d[ok, 1])
    if not x_parts:
        return PulleyRatioFit(math.nan, math.nan, 0, num_h, 0, excluded)
    return _fit_through_origin(np.concatenate(x_parts), np.concatenate(y_parts), num_g, num_h, excluded)


def fit_contact_ratio(contact_q_rad: np.ndarray) -> PulleyRatioFit:
    """q2 on q1 through the origin over the final angles of fingers whose both links touch.

    The closing ratio at which both links of those fingers would have reached the object
    together (springs' preload aside): a figure about the objects, not about the springs. Only
    fingers where both links touched are seen, so it leans towards ratios above the design's.
    """
    q = np.asarray(contact_q_rad, dtype=float).reshape(-1, 2)
    if not len(q):
        return PulleyRatioFit(math.nan, math.nan, 0, 0, 0, 0)
    return _fit_through_origin(q[:, 0], q[:, 1], len(q), len(q), 0)


def _fit_through_origin(x: np.ndarray, y: np.ndarray, num_g: int, num_h: int, excluded: int) -> PulleyRatioFit:
    sxx, sxy, syy = float(x @ x), float(x @ y), float(y @ y)
    if sxx <= 0:
        return PulleyRatioFit(math.nan, math.nan, num_g, num_h, len(x), excluded)
    ratio = sxy / sxx
    ss_res = float(((y - ratio * x) ** 2).sum())
    r2 = 1.0 - ss_res / syy if syy > 0 else math.nan
    return PulleyRatioFit(ratio, r2, num_g, num_h, len(x), excluded)


def histories_of(pools: Iterable[ObjectPool]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every finger closing of every grasp, for `fit_pulley_ratio`."""
    return [h for p in pools for h in p.histories]


# ---------------------------------------------------------------- analysing one design's pool


@dataclass(frozen=True)
class PoolAnalysis:
    """One design's grasp pool: Q, contact classes and the pulley-ratio regression beside theory."""

    design: GripperDesign
    quality: float
    num_grasps: int
    num_force_closure: int
    contact_classes: Mapping[str, int]
    mean_contact_lag_mm: float
    reasons: Mapping[str, int]
    fit: PulleyRatioFit  # free motion: no contact, no joint at a stop
    fit_with_stops: PulleyRatioFit  # the contact masks only (keeps the preload onset and stop phases)
    contact_fit: PulleyRatioFit
    pulley_ratio: float  # r1 / r2
    free_closing_ratio: float  # what the springs and pulleys impose on free closing

    def to_dict(self) -> dict[str, Any]:
        return {
            "quality": self.quality, "num_grasps": self.num_grasps, "num_force_closure": self.num_force_closure,
            "contact_classes": dict(self.contact_classes), "mean_contact_lag_mm": self.mean_contact_lag_mm,
            "reasons": dict(self.reasons),
            "regression": self.fit.to_dict(), "regression_with_stops": self.fit_with_stops.to_dict(),
            "contact_regression": self.contact_fit.to_dict(),
            "pulley_ratio_r1_over_r2": self.pulley_ratio,
            "free_closing_ratio": self.free_closing_ratio, "paper_pulley_ratio": PAPER_PULLEY_RATIO,
            "paper_pool_size": PAPER_POOL_SIZE,
        }


def analyse_pool(design: GripperDesign, objects: Sequence[str] | str = "all", per_object: int = 42,
                 seed: int = 0, runner: Runner | None = None) -> PoolAnalysis:
    """Plan the design's pool once, with joint histories, and regress the pulley ratio over it."""
    objective = GraspPoolObjective(objects, per_object=per_object, seed=seed)
    with _runner_or_local(runner) as run:
        pools = objective.pools(design, run, keep_histories=True)
    score = objective.combine(design, pools)
    return PoolAnalysis(
        design=design, quality=score.quality, num_grasps=score.num_grasps,
        num_force_closure=score.num_force_closure, contact_classes=dict(score.extra["contact_classes"]),
        mean_contact_lag_mm=score.extra["mean_contact_lag_mm"],
        reasons=dict(score.reasons), fit=fit_pulley_ratio(histories_of(pools), design.joint_limits_rad,
                                                          design.open_stops_rad),
        fit_with_stops=fit_pulley_ratio(histories_of(pools)),
        contact_fit=fit_contact_ratio(np.concatenate([p.contact_q_rad for p in pools]) - design.open_stops_rad),
        pulley_ratio=design.pulley_ratio, free_closing_ratio=FingerMechanism.from_design(design).free_closing_ratio(),
    )


@contextmanager
def _runner_or_local(runner: Runner | None) -> Iterator[Runner]:
    """The caller's runner as is, or a fresh in-process one that is closed afterwards."""
    if runner is not None:
        yield runner
        return
    with InProcessRunner() as local:
        yield local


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
    from studio.errors import DesignError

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

    with _runner_or_local(runner) as run:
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
