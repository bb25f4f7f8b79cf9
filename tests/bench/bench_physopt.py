"""Benchmark: evaluations per minute of `studio optimise --objective hold` at the default budget
(18 objects x 4 planned grasps x 1 seed = 72 LIFT trials per candidate, MuJoCo), on 1 and 2 local
workers and on a two-worker Dask LocalCluster, in one run.

A script, not a test (pytest does not collect it). For each runner it runs one NSGA-II generation
of `--population` candidates (`studio.optimise.search.search`, no cross-check) `--repeats` times,
each in a fresh run directory, and prints the median wall time, evaluations per minute, the ratio
to one worker, whether the histories are identical, and the projection for 200 evaluations.
Where the time of an evaluation goes is taken from the evaluations themselves (planning vs the
lift trials, summed over the objects) and, with --profile, from cProfile of one object task.

    python tests/bench/bench_physopt.py                         # population 4, 1 repeat, 1/2 workers, Dask
    python tests/bench/bench_physopt.py --population 2 --objects tennis_ball,mug --profile
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import statistics
import tempfile
import time
from collections import defaultdict

from studio.design import GripperDesign
from studio.engine import make_runner
from studio.optimise.physics import ObjectTask, trial_object
from studio.optimise.search import SearchSettings, budget_for, search


def run_once(settings: SearchSettings, workers: int | None, scheduler: str | None) -> tuple[float, str, list]:
    with tempfile.TemporaryDirectory(prefix="bench-physopt-") as out, \
            make_runner(workers=workers, scheduler=scheduler) as runner:
        t0 = time.perf_counter()
        result = search(settings, out, runner, cross_check_engine=False)
        return time.perf_counter() - t0, result.history_csv(), list(result.history)


def profile_task(objects: tuple[str, ...], per_object: int) -> None:
    design = GripperDesign()
    task = ObjectTask(design.to_dict(), objects[0], per_object, 1, "mujoco", per_object)
    trial_object(task)  # warm-up: imports, meshes, the MJCF export cache
    prof = cProfile.Profile()
    prof.enable()
    trial_object(task)
    prof.disable()
    stats = pstats.Stats(prof)
    by_module: dict[str, float] = defaultdict(float)
    for (file, _line, _fn), (_cc, _nc, tt, _ct, _callers) in stats.stats.items():  # type: ignore[attr-defined]
        key = file.split("site-packages/")[-1].split("/")[0] if "site-packages" in file else \
            "/".join(file.split("/")[-2:])
        by_module[key] += tt
    total = sum(by_module.values())
    print(f"\ncProfile of one object task ({objects[0]}, {per_object} grasps, own time by module, {total:.2f} s):")
    for k, v in sorted(by_module.items(), key=lambda kv: -kv[1])[:12]:
        print(f"  {v:7.2f} s  {100 * v / total:5.1f} %  {k}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--objects", default="all")
    ap.add_argument("--per-object", type=int, default=4)
    ap.add_argument("--population", type=int, default=4, help="candidates per measured generation")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args()
    budget = budget_for("hold", args.objects, args.per_object, 1, "mujoco")
    settings = SearchSettings("hold", budget, population=args.population, generations=1, seed=0)
    print(f"hold objective: {len(budget.objects)} objects x {budget.per_object} grasps x {budget.seeds} seed = "
          f"{budget.num_trials} lift trials per evaluation on {budget.engine}; {args.population} evaluations per "
          f"measurement, {args.repeats} repeat(s), fresh workers each time (their start-up included)")
    runs: dict[str, tuple[int | None, str | None]] = {"1 worker": (0, None), "2 workers": (2, None)}
    cluster = None
    if not args.no_dask:
        import distributed

        t0 = time.perf_counter()
        cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                           dashboard_address=None, silence_logs=40)
        print(f"Dask LocalCluster with 2 workers started in {time.perf_counter() - t0:.1f} s")
        runs["Dask (2 workers)"] = (None, cluster.scheduler_address)
    medians: dict[str, float] = {}
    histories: dict[str, str] = {}
    evaluations = []
    try:
        for label, (workers, scheduler) in runs.items():
            times = []
            for _ in range(args.repeats):
                wall, hist, evs = run_once(settings, workers, scheduler)
                times.append(wall)
                histories.setdefault(label, hist)
                evaluations.extend(evs)
            medians[label] = statistics.median(times)
    finally:
        if cluster is not None:
            cluster.close()
    base = medians["1 worker"]
    print(f"\n{'runner':18s} {'median s':>9s} {'s/eval':>8s} {'eval/min':>9s} {'speed-up':>9s} {'200 evals':>10s}")
    for label, t in medians.items():
        per = t / args.population
        print(f"{label:18s} {t:9.1f} {per:8.1f} {60 / per:9.2f} {base / t:8.2f}x {200 * per / 60:8.1f} min")
    same = len(set(histories.values())) == 1
    print(f"histories identical across runners: {same}")
    plan = statistics.median(e.plan_s for e in evaluations)
    sim = statistics.median(e.sim_s for e in evaluations)
    trials = statistics.median(e.trials for e in evaluations)
    cpu = statistics.median(e.cpu_s for e in evaluations)
    print(f"\nper evaluation (median over {len(evaluations)}, summed over the objects, as measured in the workers): "
          f"wall: planning {plan:.1f} s, {trials:.0f} lift trials {sim:.1f} s ({sim / max(trials, 1):.2f} s per "
          f"trial); CPU {cpu:.1f} s, so {60 / cpu:.2f} evaluations/min per fully available core")
    print(f"load average during the run (2 cores): {os.getloadavg()[0]:.1f}")
    print("target: 200 evaluations in <= 15 min on 2 workers, i.e. >= 13.3 evaluations/min")
    if args.profile:
        profile_task(budget.objects, budget.per_object)


if __name__ == "__main__":
    main()
