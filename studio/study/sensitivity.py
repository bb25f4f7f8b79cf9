"""Sensitivity of the conclusions to the assumed design values: every assumed field moved ±20 %, one at a time.

For every variant (`studio.study.variants`) one worker measures, on the moved design:

    (a) the Fig. 13 rates: ejected and held rate of `movable_pulley` and `sequential_equal_torque` on a
        small fixed study (`studio.study.run_study`, the budget's config, pooled per mass);
    (b) the hold rate over the library: lift trials on MuJoCo, every library object × the budget's seeds,
        the top preset (the cells of `studio compare --trial lift --engine mujoco`);
    (c) Q at the design: `GraspPoolObjective` (the paper's objective), the budget's grasps per object;
    (d) the annealing optimum: `studio.optimise.anneal` with the budget's iterations and grasps per object.
        When the pool planned for (c) is bit-identical to the baseline's (the planner does not read the
        field), the annealing would be the baseline's too; it is not rerun and the row says so.

Each finished variant is one JSON file in OUT/variants/ (written atomically); a rerun skips those. The
table, the conclusions and the tornado charts are `studio.study.sensitivity_table`.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from objects.library import object_names
from studio.design import GripperDesign
from studio.engine import InProcessRunner, Runner, make_runner
from studio.errors import StudioError
from studio.files import write_atomic
from studio.optimise import GraspPoolObjective, ObjectPool, anneal
from studio.study import StudyConfig, run_study
from studio.study.config import EQUAL_TORQUE
from studio.study.variants import BASELINE, SensitivityError, Variant, variants

#: The two networks whose rates the Fig. 13 claim compares.
FIG13_NETWORKS: tuple[str, ...] = ("movable_pulley", EQUAL_TORQUE)


@dataclass(frozen=True)
class Budget:
    """How much each variant measures (docs/sensitivity.md gives the measured cost of each)."""

    name: str
    study: dict[str, Any]  # StudyConfig fields of the small fixed Fig. 13 study
    lift_objects: tuple[str, ...]
    lift_seeds: int
    q_per_object: int
    anneal_iterations: int
    anneal_per_object: int
    fields: tuple[str, ...] | None = None  # None: every assumed numeric field

    def study_config(self, overrides: dict[str, Any]) -> StudyConfig:
        return StudyConfig(**self.study, design=overrides)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


#: The small fixed Fig. 13 study of every variant: two cylinders x two masses x two palm gaps x one seed
#: x two networks = 16 close trials on MuJoCo.
_SMALL_STUDY: dict[str, Any] = {"networks": FIG13_NETWORKS, "objects": (), "cylinders_mm": (50.0, 80.0),
                                "masses_g": (3.0, 300.0), "gaps": 2, "seeds": 1, "trial": "close",
                                "engine": "mujoco"}
#: The full analysis: every assumed field, the whole library for the hold rate. The annealing's budget
#: (5 proposals, 2 grasps per object) is what keeps the whole run near 15 min on two workers
#: (docs/sensitivity.md gives the measured cost per variant).
FULL = Budget("full", _SMALL_STUDY, tuple(object_names()), 1, q_per_object=3, anneal_iterations=5,
              anneal_per_object=2)
#: A smoke-sized analysis (a few minutes on two workers): four fields, five objects, a 3-step annealing.
QUICK = Budget("quick", {**_SMALL_STUDY, "cylinders_mm": (50.0,)},
               ("chips_can", "soda_can_empty", "mug", "tennis_ball", "pet_bottle_500ml_empty"), 1,
               q_per_object=2, anneal_iterations=3, anneal_per_object=1,
               fields=("finger_friction_ratio", "tendon_force_limit_n", "palm_width_mm", "proximal_spring_nmm_per_rad"))


@dataclass(frozen=True)
class VariantTask:
    """One variant to measure (plain data, pickles to a worker)."""

    variant: Variant
    budget: Budget
    out_dir: str


def pool_fingerprint(pools: Sequence[ObjectPool]) -> str:
    """A hash of everything the planner returned (volumes, force closure, final contact angles, reasons)."""
    h = hashlib.sha256()
    for p in pools:
        h.update(p.object_name.encode())
        for a in (p.volumes, p.force_closure, p.contact_q_rad):
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(json.dumps(dict(p.reasons), sort_keys=True).encode())
    return h.hexdigest()[:16]


def fig13_counts(summary: Sequence[dict[str, Any]], networks: Sequence[str] = FIG13_NETWORKS) -> dict[str, Any]:
    """The study's summary pooled over objects per network and mass: {network: {mass: {n, ejected, held}}}."""
    out: dict[str, Any] = {n: {} for n in networks}
    for r in summary:
        if r["network"] not in out:
            continue
        cell = out[r["network"]].setdefault(f"{float(r['mass_g']):g}", {"n": 0, "ejected": 0, "held": 0})
        for k in cell:
            cell[k] += int(r.get(k) or 0)
    return out


def _lift_hold(design: GripperDesign, budget: Budget) -> dict[str, Any]:
    from studio.sim.compare import Cell, run_cell

    rows = [run_cell(Cell(design.to_dict(), o, design.mechanism, "lift", s, "top", "mujoco"))
            for o in budget.lift_objects for s in range(budget.lift_seeds)]
    ran = [r for r in rows if r["outcome"] != "error"]
    return {"lift_n": len(ran), "lift_held": sum(r["outcome"] == "held" for r in ran),
            "lift_errors": len(rows) - len(ran), "lift_outcomes": {r["object"]: r["outcome"] for r in rows}}


def _quality(design: GripperDesign, budget: Budget) -> tuple[float, int, str]:
    objective = GraspPoolObjective("all", per_object=budget.q_per_object, seed=0)
    with InProcessRunner() as runner:
        pools = objective.pools(design, runner)
    score = objective.combine(design, pools)
    return score.quality, score.num_grasps, pool_fingerprint(pools)


def measure_trials(task: VariantTask) -> dict[str, Any]:
    """Measure one variant's (a)-(c) in this process: the row of `OUT/variants/<key>.json`, without (d).
    A variant the studio refuses or cannot simulate (a StudioError) becomes a failed row with the reason."""
    try:
        return _measure_trials(task)
    except StudioError as exc:
        v = task.variant
        return {**asdict(v), "key": v.key, "budget": task.budget.name, "not_run": True, "failed": True,
                "anneal": None, "note": "; ".join(filter(None, [v.note, f"failed: {exc}"]))}


def _measure_trials(task: VariantTask) -> dict[str, Any]:
    v, b = task.variant, task.budget
    design = GripperDesign().replace(**v.overrides())
    row: dict[str, Any] = {**asdict(v), "key": v.key, "budget": b.name}
    seconds: dict[str, float] = {}
    t = time.perf_counter()
    study = run_study(b.study_config(v.overrides()), Path(task.out_dir) / "fig13" / v.key, workers=0)
    row["fig13"] = fig13_counts(study.summary)
    seconds["fig13"], t = time.perf_counter() - t, time.perf_counter()
    row.update(_lift_hold(design, b))
    seconds["lift"], t = time.perf_counter() - t, time.perf_counter()
    row["q_design"], row["q_num_grasps"], row["q_fingerprint"] = _quality(design, b)
    seconds["q"] = time.perf_counter() - t
    row["seconds"] = {k: round(x, 2) for k, x in seconds.items()}
    return row


def measure_anneal(task: VariantTask) -> dict[str, Any]:
    """Measure one variant's (d) in this process: the short annealing from the moved design."""
    v, b = task.variant, task.budget
    t = time.perf_counter()
    with InProcessRunner() as runner:
        res = anneal(GripperDesign().replace(**v.overrides()), "all", b.anneal_iterations, 0, runner,
                     per_object=b.anneal_per_object)
    return {"key": v.key, "best_mm": list(res.best_mm), "fields": list(res.fields), "best_quality": res.best_quality,
            "seed_quality": res.seed_quality, "seconds": round(time.perf_counter() - t, 2)}


@dataclass
class SensitivityRun:
    """What `run_sensitivity` measured: every variant's row (baseline first), the skipped fields, the budget."""

    rows: list[dict[str, Any]]
    skipped_fields: list[str]
    budget: Budget
    out_dir: Path
    ran: int = 0
    seconds: float = 0.0
    files: dict[str, Path] = field(default_factory=dict)


def _row_path(out: Path, key: str) -> Path:
    return out / "variants" / f"{key}.json"


def _read_row(out: Path, key: str, budget: Budget) -> dict[str, Any] | None:
    p = _row_path(out, key)
    if not p.is_file():
        return None
    row = json.loads(p.read_text(encoding="utf-8"))
    if row.get("budget") != budget.name:
        raise SensitivityError(f"{p}: measured with budget {row.get('budget')!r}, not {budget.name!r}; "
                               "allowed: the same --quick setting as the run that made it, or another --out")
    return dict(row)


def _check_budget(out: Path, budget: Budget) -> None:
    """Refuse a folder measured with another budget (naming the setting that differs); else record this one."""
    path = out / "budget.json"
    mine = json.loads(json.dumps(budget.to_dict()))
    if path.is_file():
        theirs = json.loads(path.read_text(encoding="utf-8"))
        diff = sorted(k for k in set(mine) | set(theirs) if k != "fields" and mine.get(k) != theirs.get(k))
        if diff:
            raise SensitivityError(f"{path}: measured with budget {diff[0]}={theirs.get(diff[0])!r}, not "
                                   f"{mine.get(diff[0])!r}; allowed: the same --quick setting and version as the "
                                   "run that made it, or another --out")
    write_atomic(path, json.dumps(mine, indent=2) + "\n")


def _save(out: Path, row: dict[str, Any]) -> None:
    write_atomic(_row_path(out, row["key"]), json.dumps(row, indent=1) + "\n")


def _not_run(v: Variant, budget: Budget) -> dict[str, Any]:
    """A variant listed but not measured: no change after clamping (the baseline's metrics), or refused."""
    return {**asdict(v), "key": v.key, "budget": budget.name, "not_run": True, "anneal": None,
            "failed": "refused" in v.note}


def _phase(runner: Runner, fn: Callable[[VariantTask], dict[str, Any]], tasks: list[VariantTask],
           on_done: Callable[[dict[str, Any]], None]) -> None:
    for _, result in runner.imap(fn, tasks):
        on_done(result)


def run_sensitivity(out_dir: str | Path, *, quick: bool = False, fields: Sequence[str] | None = None,
                    workers: int | None = None, scheduler: str | None = None,
                    progress: Callable[[int, int], None] | None = None) -> SensitivityRun:
    """Measure the baseline and every variant not yet finished in `out_dir/variants/` (resumable).

    Two phases on the runner, one variant per task: the trials and Q of every variant (the baseline among
    them), then the annealing of the variants whose planned pool differs from the baseline's.

    Args:
        out_dir: the folder (created); finished variants found there are kept and not rerun.
        quick: the QUICK budget (its four fields unless `fields` is given) instead of FULL.
        fields: the fields to move (default: the budget's, FULL: every assumed numeric field).
        workers / scheduler: where the variants run (`studio.engine.make_runner`).
        progress: `progress(done, total)` after each finished task (trials and annealings count).
    """
    t0 = time.perf_counter()
    budget = QUICK if quick else FULL
    out = Path(out_dir)
    chosen = list(fields) if fields is not None else (list(budget.fields) if budget.fields else None)
    all_variants, skipped = variants(chosen)
    _check_budget(out, budget)
    rows: dict[str, dict[str, Any]] = {}
    for v in all_variants:
        found = _read_row(out, v.key, budget)
        if found is not None:
            rows[v.key] = found
        elif not v.runnable:
            rows[v.key] = _not_run(v, budget)
    todo = [VariantTask(v, budget, str(out)) for v in all_variants if v.key not in rows]
    by_key = {v.key: v for v in all_variants}
    state = {"done": 0, "ran": 0}
    total = len(todo) + sum(1 for v in all_variants if "anneal" not in rows.get(v.key, {}))

    def tick() -> None:
        state["done"] += 1
        if progress is not None:
            progress(state["done"], total)

    def trials_done(row: dict[str, Any]) -> None:
        rows[row["key"]] = row
        _save(out, row)
        state["ran"] += 1
        tick()

    def anneal_done(result: dict[str, Any]) -> None:
        row = rows[result.pop("key")]
        row["anneal"], row["anneal_note"] = result, ""
        row.setdefault("seconds", {})["anneal"] = result.pop("seconds")
        _save(out, row)
        tick()

    with make_runner(workers=workers, scheduler=scheduler) as runner:
        _phase(runner, measure_trials, todo, trials_done)
        base_fp = rows[BASELINE]["q_fingerprint"]
        pending = []
        for key, row in rows.items():
            if "anneal" in row:
                continue
            if key != BASELINE and row["q_fingerprint"] == base_fp:
                row["anneal"] = None
                row["anneal_note"] = "not rerun: the planner's pool at the design is bit-identical to the baseline's"
                _save(out, row)
                tick()
            else:
                pending.append(VariantTask(by_key[key], budget, str(out)))
        _phase(runner, measure_anneal, pending, anneal_done)
    ordered = [rows[v.key] for v in all_variants]
    return SensitivityRun(ordered, skipped, budget, out, state["ran"], time.perf_counter() - t0)
