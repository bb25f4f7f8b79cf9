"""What `studio report` measures: every input of the claims' rules, read from given folders or computed
into OUT/runs/ (each part resumable: a finished part's file is read, not recomputed).

Parts, and where each comes from:
    design       the default design's r1/r2 and the springs' free-closing ratio (instant);
    pool         the grasp pool at the default design, ceil(760 / 18) = 43 asked per object (`studio plan
                 --objects all`'s share), OUT/runs/pool.json;
    sensing      the estimator scored against the simulator on library lift trials (`studio sensing`),
                 MuJoCo, 1 seed (quick) or 3, OUT/runs/sensing.json;
    study        the Fig. 13 study (`--study DIR`, or StudyConfig.quick()/full() into OUT/runs/study);
    anneal       the annealing over seeds (`--anneal DIR` read, or computed into OUT/runs/anneal);
    sensitivity  the ±20 % analysis (`--sensitivity DIR` read, or computed into OUT/runs/sensitivity).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from objects.library import object_names
from studio.design import GripperDesign
from studio.engine import make_runner
from studio.files import write_atomic
from studio.mechanism import FingerMechanism
from studio.optimise import PAPER_ITERATIONS, PAPER_POOL_SIZE, GraspPoolObjective
from studio.study import StudyConfig, load_study, run_study
from studio.study.anneal_seeds import (
    MIN_SEEDS,
    QUICK_ITERATIONS,
    QUICK_PER_OBJECT,
    add_paper_q,
    load_anneal_seeds,
    run_anneal_seeds,
    save_summary,
)
from studio.study.report import Gathered, Report, write_report
from studio.study.sensitivity import run_sensitivity
from studio.study.sensitivity_table import build_table, load_table, save_table

Say = Callable[[str], None]


def design_part() -> dict[str, Any]:
    d = GripperDesign()
    return {"pulley_ratio": d.pulley_ratio, "free_closing_ratio": FingerMechanism.from_design(d).free_closing_ratio()}


def _cached(path: Path, compute: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    if path.is_file():
        return dict(json.loads(path.read_text(encoding="utf-8")))
    data = compute()
    write_atomic(path, json.dumps(data, indent=1, default=str) + "\n")
    return data


def pool_part(runs: Path, workers: int | None) -> dict[str, Any]:
    names = object_names()
    per_object = math.ceil(PAPER_POOL_SIZE / len(names))

    def compute() -> dict[str, Any]:
        objective = GraspPoolObjective(names, per_object=per_object, seed=0)
        with make_runner(workers=workers) as runner:
            pools = objective.pools(GripperDesign(), runner)
        by = {p.object_name: p.num_grasps for p in pools}
        return {"num_grasps": sum(by.values()), "by_object": by, "per_object": per_object,
                "num_objects": len(names), "objects_with_grasps": sum(1 for v in by.values() if v), "seed": 0}

    return _cached(runs / "pool.json", compute)


def sensing_part(runs: Path, quick: bool, workers: int | None) -> dict[str, Any]:
    from studio.detection import run_trials, score_trial, summarise

    seeds = 1 if quick else 3

    def compute() -> dict[str, Any]:
        with make_runner(workers=workers) as runner:
            trajs, errors = run_trials(GripperDesign(), object_names(), range(seeds), runner, trial="lift",
                                       engine="mujoco")
        report = summarise([score_trial(t) for t in trajs]).to_dict()
        return {**report, "engine": "MuJoCo", "seeds": seeds, "errors": errors}

    return _cached(runs / f"sensing_seeds{seeds}.json", compute)


def study_part(runs: Path, quick: bool, study_dir: str | None, workers: int | None,
               g: Gathered) -> dict[str, Any]:
    if study_dir:
        result = load_study(study_dir)
        g.sources["study"] = f"read {study_dir}"
    else:
        config = StudyConfig.quick() if quick else StudyConfig.full()
        result = run_study(config, runs / "study", workers=workers)
        g.sources["study"] = f"computed into {runs / 'study'}"
    g.figure_files.update({f"study_{k}": Path(v) for k, v in result.figures.items()})
    return {"summary": list(result.summary), "map_rows": list(result.map_rows), "conclusion": result.conclusion,
            "config": result.config.to_dict()}


def anneal_part(runs: Path, quick: bool, anneal_dir: str | None, workers: int | None, g: Gathered) -> dict[str, Any]:
    summary_dir = runs / "anneal_summary"
    if anneal_dir:
        seeds = load_anneal_seeds(anneal_dir, summary_dir)
        with make_runner(workers=workers) as runner:
            add_paper_q(seeds, summary_dir, runner)
        save_summary(seeds, summary_dir)
        g.sources["anneal"] = f"read {anneal_dir} ({len(seeds.seeds)} finished seeds)"
    else:
        iterations, per_object = (QUICK_ITERATIONS, QUICK_PER_OBJECT) if quick else (PAPER_ITERATIONS, 42)
        seeds = run_anneal_seeds(runs / "anneal", seeds=MIN_SEEDS, iterations=iterations, per_object=per_object,
                                 workers=workers, summary_dir=summary_dir)
        g.sources["anneal"] = f"computed into {runs / 'anneal'} ({iterations} iterations, {per_object} per object)"
    if (summary_dir / "anneal_spread.png").is_file():
        g.figure_files["anneal_spread"] = summary_dir / "anneal_spread.png"
    return seeds.summary()


def sensitivity_part(runs: Path, quick: bool, sens_dir: str | None, workers: int | None,
                     g: Gathered) -> dict[str, Any]:
    if sens_dir:
        data = load_table(sens_dir)
        folder = Path(sens_dir)
        g.sources["sensitivity"] = f"read {sens_dir}"
    else:
        folder = runs / "sensitivity"
        run = run_sensitivity(folder, quick=quick, workers=workers)
        table = build_table(run.rows, run.skipped_fields, run.budget.to_dict())
        save_table(table, folder)
        data = table.to_dict()
        g.sources["sensitivity"] = f"computed into {folder} ({run.budget.name} budget)"
    for p in sorted(folder.glob("tornado_*.png")):
        g.figure_files[p.stem] = p
    return data


def gather(out: str | Path, *, quick: bool = False, study_dir: str | None = None, anneal_dir: str | None = None,
           sensitivity_dir: str | None = None, workers: int | None = None, say: Say | None = None) -> Gathered:
    """Every input of the report: the given folders read, the rest computed into OUT/runs/ (the seconds
    each part took are kept in `Gathered.sources`)."""
    runs = Path(out) / "runs"
    g = Gathered({"design": design_part()})
    tell = say or (lambda _: None)
    parts: list[tuple[str, str, Callable[[], dict[str, Any]]]] = [
        ("pool", "grasp pool at the default design", lambda: pool_part(runs, workers)),
        ("sensing", "sensing: estimator against the simulator", lambda: sensing_part(runs, quick, workers)),
        ("study", "Fig. 13 study", lambda: study_part(runs, quick, study_dir, workers, g)),
        ("anneal", "annealing over seeds", lambda: anneal_part(runs, quick, anneal_dir, workers, g)),
        ("sensitivity", "sensitivity to the assumed values",
         lambda: sensitivity_part(runs, quick, sensitivity_dir, workers, g)),
    ]
    for key, label, compute in parts:
        tell(label)
        t0 = time.perf_counter()
        g.inputs[key] = compute()
        where = g.sources.get(key, f"computed into {runs} (reused when there)")
        g.sources[key] = f"{where}; {time.perf_counter() - t0:.0f} s this time"
    return g


def build_report(out_dir: str | Path, *, quick: bool = False, study_dir: str | None = None,
                 anneal_dir: str | None = None, sensitivity_dir: str | None = None, workers: int | None = None,
                 static_dir: str | None = None, say: Callable[[str], None] | None = None) -> Report:
    """Gather (read the given folders, compute the rest into OUT/runs/) and write the report."""
    t0 = time.perf_counter()
    g = gather(out_dir, quick=quick, study_dir=study_dir, anneal_dir=anneal_dir, sensitivity_dir=sensitivity_dir,
               workers=workers, say=say)
    return write_report(out_dir, g, static_dir, time.perf_counter() - t0)
