"""The optimiser's objectives: a design's score from the grasp pool planned for it, computed on a runner."""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from objects.library import get_object, get_spec, object_names
from studio.design import GripperDesign
from studio.engine import InProcessRunner, Runner
from studio.errors import StudioError
from studio.grasp.planner import plan_grasps
from studio.grasp.quality import pool_quality
from studio.mechanism import FingerMechanism


class OptimiseError(StudioError, ValueError):
    """Bad optimiser settings (names the setting and what is allowed)."""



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



@contextmanager
def runner_or_local(runner: Runner | None) -> Iterator[Runner]:
    """The caller's runner as is, or a fresh in-process one that is closed afterwards."""
    if runner is not None:
        yield runner
        return
    with InProcessRunner() as local:
        yield local
