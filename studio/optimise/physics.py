"""What a design is for, measured in simulation: the hold rate of planned grasps lifted in a physics engine,
with the design's printed mass, print-bed fit, closing time, aperture and Q beside it.

One candidate is evaluated as: the print checks (`cad.check`, one task), then for each library object
one task that plans the object's grasps for the candidate (`studio.grasp.planner`, the planner seed
s for seed s) and runs every planned grasp as a LIFT trial from its planned pose (`studio.sim.trial`,
the engine of the budget). Every task is a pure function of its plain-data input, so a driver that
maps them on any `studio.engine` runner in order gets the same numbers on 1, 2 workers or Dask.

Hold rate = held / trials asked (objects × per_object × seeds). A grasp the planner could not find
for the design ("not planned") and a planned start the simulator refuses (the gripper would start
inside the table or the object: "refused") both count as trials that did not hold, so a design that
fits fewer objects is not rewarded with a smaller denominator.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cad.check import check_parts, total_printed_mass_g
from objects.library import get_object
from studio.design import GripperDesign
from studio.engine import Runner
from studio.errors import DesignError, GeometryError, SimulationError
from studio.grasp.planner import FIT_CLEARANCE_MM, aperture_mm, plan_grasps
from studio.grasp.pool import GraspPool
from studio.grasp.quality import pool_quality
from studio.mechanism import FingerMechanism, MotorModel
from studio.optimise.objective import OptimiseError, resolve_object_names
from studio.sim.outcome import OUTCOME_CLASSES
from studio.study.stats import wilson_interval

#: Outcome columns of the per-object tables: the simulator's taxonomy, then the two ways a trial never ran.
REFUSED = "refused"
NOT_PLANNED = "not planned"
OUTCOME_COLUMNS: tuple[str, ...] = (*OUTCOME_CLASSES, REFUSED, NOT_PLANNED)
PHYSICS_ENGINES = ("mujoco", "pybullet")


@dataclass(frozen=True)
class PhysicsBudget:
    """How much physics one candidate gets: objects × per_object grasps × seeds LIFT trials on `engine`.

    `q_per_object` grasps are planned for Q (planner seed 0; the trials use the first `per_object`).
    """

    objects: tuple[str, ...]
    per_object: int = 4
    seeds: int = 1
    engine: str = "mujoco"
    q_per_object: int = 42
    #: the first planner (and trial) seed; the seeds are first_seed … first_seed + seeds − 1. A search
    #: uses 0; the held-out re-scoring of its chosen design uses the seeds after the search's.
    first_seed: int = 0

    def __post_init__(self) -> None:
        for name in ("per_object", "seeds", "q_per_object"):
            if getattr(self, name) < 1:
                raise OptimiseError(f"{name}={getattr(self, name)} is not allowed; allowed: >= 1")
        if self.first_seed < 0:
            raise OptimiseError(f"first_seed={self.first_seed} is not allowed; allowed: >= 0")
        if self.engine not in PHYSICS_ENGINES:
            raise OptimiseError(f"engine={self.engine!r} is not allowed; allowed: {', '.join(PHYSICS_ENGINES)}")

    @classmethod
    def of(cls, objects: Sequence[str] | str = "all", **kw: Any) -> PhysicsBudget:
        return cls(objects=resolve_object_names(objects), **kw)

    @property
    def num_trials(self) -> int:
        return len(self.objects) * self.per_object * self.seeds

    def other_engine(self) -> str:
        return "pybullet" if self.engine == "mujoco" else "mujoco"

    def to_dict(self) -> dict[str, Any]:
        out = {"objects": list(self.objects), "per_object": self.per_object, "seeds": self.seeds,
               "engine": self.engine, "q_per_object": self.q_per_object, "trials": self.num_trials}
        return {**out, "first_seed": self.first_seed} if self.first_seed else out  # a search's runs keep their key


# ---------------------------------------------------------------- worker tasks (plain data in, plain data out)


@dataclass(frozen=True)
class PrintTask:
    fields: Mapping[str, Any]


#: Printed mass [g] and bed overflow [mm] are kept to this many decimals (10 mg, 10 µm).
MASS_DECIMALS = 2


@dataclass(frozen=True)
class PrintCheck:
    """A design's print checks: PLA mass of one gripper, whether every part is a sound solid, bed overflow."""

    mass_g: float
    printable: bool
    bed_overflow_mm: float  # how far the worst part exceeds the bed (<= 0: every part fits)
    reason: str = ""


def print_check(task: PrintTask) -> PrintCheck:
    """`cad.check` of every printed part at draft resolution (the studio's printability check)."""
    design = GripperDesign(**task.fields)
    try:
        checks = check_parts(design, "draft")
    except GeometryError as e:
        return PrintCheck(math.nan, False, 0.0, str(e))
    bed = sorted((design.bed_x_mm, design.bed_y_mm))
    overflow = max(max(c.footprint_mm[0] - bed[0], c.footprint_mm[1] - bed[1], c.size_mm[2] - design.bed_z_mm)
                   for c in checks.values())
    unsound = [n for n, c in checks.items() if not (c.status == "NoError" and c.watertight and c.stl_watertight)]
    too_big = [n for n, c in checks.items() if not c.fits_bed]
    reasons = ([f"not a sound solid: {', '.join(unsound)}"] if unsound else []) + \
        ([f"does not fit the bed: {', '.join(too_big)}"] if too_big else [])
    # rounded: manifold's parallel volume sums change in the last digits with the number of threads (a worker
    # process runs with one, studio.engine.WORKER_THREAD_ENV), and the result must not depend on the runner
    return PrintCheck(round(total_printed_mass_g(checks), MASS_DECIMALS), not unsound,
                      round(float(overflow), MASS_DECIMALS), "; ".join(reasons))


@dataclass(frozen=True)
class ObjectTask:
    fields: Mapping[str, Any]
    object_name: str
    per_object: int
    seeds: int
    engine: str
    q_per_object: int
    first_seed: int = 0


@dataclass(frozen=True)
class ObjectTrials:
    """One object's share of a candidate: the outcome of every trial asked (in seed, grasp order) and Q."""

    object_name: str
    outcomes: tuple[str, ...]
    quality: float
    plan_s: float
    sim_s: float
    cpu_s: float = 0.0  # CPU time of the worker process for this task (wall time is inflated on a busy machine)
    seeds: tuple[int, ...] = ()  # the planner (and trial) seeds, in the order of `outcomes`


def trial_object(task: ObjectTask) -> ObjectTrials:
    """Plan the object's grasps for the design (one set per planner seed) and lift each from its planned pose."""
    from studio.sim.grasp_start import GraspStart
    from studio.sim.trial import run_trial

    cpu0 = time.process_time()
    design = GripperDesign(**task.fields)
    obj = get_object(task.object_name)
    outcomes: list[str] = []
    quality, plan_s, sim_s = 0.0, 0.0, 0.0
    for s in range(task.first_seed, task.first_seed + task.seeds):
        t0 = time.perf_counter()
        first = s == task.first_seed
        asked = max(task.per_object, task.q_per_object) if first else task.per_object
        grasps = plan_grasps(design, obj, num_grasps=asked, seed=s)
        if first:
            q_grasps = grasps[:task.q_per_object]
            quality = pool_quality(np.array([g.quality.volume for g in q_grasps], dtype=float),
                                   np.array([g.quality.force_closure for g in q_grasps], dtype=bool))
        grasps = grasps[:task.per_object]
        pool = GraspPool.from_grasps(grasps, [task.object_name], {"design": dict(task.fields), "seed": s})
        t1 = time.perf_counter()
        plan_s += t1 - t0
        for k in range(len(pool)):
            start = GraspStart.from_pool(pool, k, source=f"{task.object_name} seed {s}")
            try:
                outcomes.append(run_trial(design, start.obj(), "lift", engine=task.engine, start=start,
                                          seed=s).outcome)
            except SimulationError:
                outcomes.append(REFUSED)
        outcomes.extend([NOT_PLANNED] * (task.per_object - len(pool)))
        sim_s += time.perf_counter() - t1
    return ObjectTrials(task.object_name, tuple(outcomes), float(quality), plan_s, sim_s,
                        time.process_time() - cpu0, tuple(range(task.first_seed, task.first_seed + task.seeds)))


# ---------------------------------------------------------------- one candidate's evaluation


@dataclass(frozen=True)
class Evaluation:
    """Everything measured of one candidate design (NaN where not measured: an infeasible design is not simulated)."""

    values: Mapping[str, float]
    feasible: bool
    constraints: Mapping[str, float]  # <= 0 satisfied (Optuna's convention)
    reason: str
    held: int = 0
    trials: int = 0
    quality: float = math.nan
    mass_g: float = math.nan
    closing_time_s: float = math.nan
    aperture_mm: float = math.nan
    outcomes: Mapping[str, Mapping[str, int]] = field(default_factory=dict)  # object -> outcome -> count
    plan_s: float = 0.0
    sim_s: float = 0.0
    cpu_s: float = 0.0

    @property
    def hold_rate(self) -> float:
        return self.held / self.trials if self.trials else math.nan

    @property
    def hold_interval(self) -> tuple[float, float]:
        return wilson_interval(self.held, self.trials) if self.trials else (math.nan, math.nan)

    def to_dict(self) -> dict[str, Any]:
        lo, hi = self.hold_interval
        return {"values": dict(self.values), "feasible": self.feasible, "constraints": dict(self.constraints),
                "reason": self.reason, "held": self.held, "trials": self.trials, "hold_rate": self.hold_rate,
                "hold_low": lo, "hold_high": hi, "quality": self.quality, "mass_g": self.mass_g,
                "closing_time_s": self.closing_time_s, "aperture_mm": self.aperture_mm,
                "outcomes": {k: dict(v) for k, v in self.outcomes.items()}, "plan_s": self.plan_s,
                "sim_s": self.sim_s, "cpu_s": self.cpu_s}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Evaluation:
        keep = ("values", "feasible", "constraints", "reason", "held", "trials", "quality", "mass_g",
                "closing_time_s", "aperture_mm", "outcomes", "plan_s", "sim_s", "cpu_s")
        return cls(**{k: d[k] for k in keep if k in d})


#: The constraints of every candidate, in this order (each <= 0 when satisfied).
CONSTRAINTS = ("design_rules", "printable", "bed_overflow_mm")


def closing_time_s(design: GripperDesign) -> float:
    """Free closing time from the closing solver: full tendon travel at the motor's no-load tendon speed."""
    return FingerMechanism.from_design(design).full_closing_travel_mm() / \
        MotorModel.from_design(design).no_load_tendon_speed_mm_s


def evaluate_designs(base: GripperDesign, names: Sequence[str], points: Sequence[Sequence[float]],
                     budget: PhysicsBudget, runner: Runner,
                     progress: Callable[[int, int], None] | None = None) -> list[Evaluation]:
    """Evaluate candidate points (values of `names` on top of `base`) on the runner; results in point order.

    First every valid design's print checks (one map), then every feasible design's object tasks (a
    second map): a design the rules refuse, one that is not a sound solid or does not fit the bed is
    recorded infeasible with its reason and is not simulated.
    """
    designs: list[GripperDesign | None] = []
    errors: list[str] = []
    for x in points:
        values = dict(zip(names, (float(v) for v in x), strict=True))
        try:
            designs.append(base.replace(**values))
            errors.append("")
        except DesignError as e:
            designs.append(None)
            errors.append(str(e))
    valid = [i for i, d in enumerate(designs) if d is not None]
    prints = dict(zip(valid, runner.map(print_check, [PrintTask(designs[i].to_dict()) for i in valid]),  # type: ignore[union-attr]
                      strict=True))
    feasible = [i for i in valid if prints[i].printable and prints[i].bed_overflow_mm <= 0]
    tasks = [ObjectTask(designs[i].to_dict(), n, budget.per_object, budget.seeds, budget.engine,  # type: ignore[union-attr]
                        budget.q_per_object, budget.first_seed) for i in feasible for n in budget.objects]
    done = [0]

    def on_progress(d: int, total: int) -> None:
        done[0] = d
        if progress is not None:
            progress(d, total)

    results = runner.map(trial_object, tasks, progress=on_progress) if tasks else []
    per = len(budget.objects)
    by_candidate = {i: results[k * per:(k + 1) * per] for k, i in enumerate(feasible)}
    out = []
    for i, x in enumerate(points):
        values = dict(zip(names, (float(v) for v in x), strict=True))
        out.append(_evaluation(values, designs[i], errors[i], prints.get(i), by_candidate.get(i)))
    return out


def _evaluation(values: dict[str, float], design: GripperDesign | None, error: str, printed: PrintCheck | None,
                trials: Sequence[ObjectTrials] | None) -> Evaluation:
    if design is None or printed is None:
        cons = {"design_rules": 1.0, "printable": 1.0, "bed_overflow_mm": 1.0}
        return Evaluation(values, False, cons, f"refused by the design rules: {error}")
    cons = {"design_rules": 0.0, "printable": 0.0 if printed.printable else 1.0,
            "bed_overflow_mm": round(printed.bed_overflow_mm, 3)}
    common: dict[str, Any] = {"mass_g": printed.mass_g, "closing_time_s": closing_time_s(design),
              "aperture_mm": aperture_mm(design) - 2 * FIT_CLEARANCE_MM}
    if trials is None:
        return Evaluation(values, False, cons, printed.reason, **common)
    outcomes = {t.object_name: dict(Counter(t.outcomes)) for t in trials}
    held = sum(c.get("held", 0) for c in outcomes.values())
    return Evaluation(values, True, cons, "", held=held, trials=sum(len(t.outcomes) for t in trials),
                      quality=sum(t.quality for t in trials), outcomes=outcomes,
                      plan_s=sum(t.plan_s for t in trials), sim_s=sum(t.sim_s for t in trials),
                      cpu_s=sum(t.cpu_s for t in trials), **common)


def outcome_table(evaluations: Mapping[str, Evaluation], objects: Sequence[str]) -> list[dict[str, Any]]:
    """Rows (object, design label, one count per outcome column, held/trials) for designs side by side."""
    rows = []
    for name in objects:
        for label, ev in evaluations.items():
            counts = ev.outcomes.get(name, {})
            rows.append({"object": name, "design": label, **{c: int(counts.get(c, 0)) for c in OUTCOME_COLUMNS},
                         "trials": int(sum(counts.values()))})
    return rows
