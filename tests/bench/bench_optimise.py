"""Benchmark: the paper's optimisation end to end (200 iterations over a ≈760-grasp pool), 1 vs 2 workers.

A script, not a test (pytest does not collect it). It prints:

* the wall time of `studio.optimise.anneal` with each worker count, the pools planned (cache
  hits excluded), the time per pool and the speed-up, and whether the histories are identical;
* the best link lengths beside the paper's 34.2 / 58.4 / 44.4 mm, Q, and the pulley-ratio
  regression over the best design's pool beside the paper's 1.35 over 760 grasps;
* where the time of one pool goes (cProfile, grouped by module), with --profile.

    python tests/bench/bench_optimise.py                      # 200 iterations, 18 objects x 42, 1 and 2 workers
    python tests/bench/bench_optimise.py --iterations 20 --workers 2 --profile
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import statistics
import sys
import time
from collections import defaultdict

from studio.design import GripperDesign
from studio.engine import make_runner
from studio.optimise import PAPER_LENGTHS_MM, GraspPoolObjective, analyse_pool, anneal, score_design


def time_pools(objects: str, per_object: int, seed: int, workers: int, repeats: int) -> list[float]:
    """Wall time of `repeats` pool evaluations of the seed design (after one warm-up)."""
    objective = GraspPoolObjective(objects, per_object=per_object, seed=seed)
    design = GripperDesign().replace(knuckle_length_mm=30.0, proximal_length_mm=60.0, distal_length_mm=35.0)
    out = []
    with make_runner(workers) as runner:
        score_design(objective, design, runner)  # warm-up: workers start, slices get cached
        for _ in range(repeats):
            t0 = time.perf_counter()
            score_design(objective, design, runner)
            out.append(time.perf_counter() - t0)
    return out


def profile_pool(objects: str, per_object: int, seed: int) -> None:
    objective = GraspPoolObjective(objects, per_object=per_object, seed=seed)
    design = GripperDesign().replace(knuckle_length_mm=30.0, proximal_length_mm=60.0, distal_length_mm=35.0)
    with make_runner(0) as runner:
        score_design(objective, design, runner)  # slices cached, as in every iteration after the first
        prof = cProfile.Profile()
        prof.enable()
        t0 = time.perf_counter()
        score_design(objective, design.replace(proximal_length_mm=60.1), runner)
        wall = time.perf_counter() - t0
        prof.disable()
    stats = pstats.Stats(prof)
    by_module: dict[str, float] = defaultdict(float)
    for (filename, _, _), (_, _, tottime, _, _) in stats.stats.items():  # type: ignore[attr-defined]
        key = filename.split("/site-packages/")[-1] if "site-packages" in filename else filename.split("/main/")[-1]
        by_module[key.split("/")[0] if "site-packages" in filename else key] += tottime
    total = sum(by_module.values())
    print(f"\none pool, in-process, warm: {wall:.2f} s; own time by module:")
    for mod, t in sorted(by_module.items(), key=lambda kv: -kv[1])[:12]:
        print(f"  {t:7.2f} s  {100 * t / total:5.1f} %  {mod}")
    print("\ntop functions by cumulative time:")
    stats.sort_stats("cumulative").print_stats(14)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--per-object", type=int, default=42)
    ap.add_argument("--objects", default="all")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", default="1,2", help="comma-separated worker counts to compare")
    ap.add_argument("--pool-repeats", type=int, default=3, help="timed pool evaluations per worker count")
    ap.add_argument("--profile", action="store_true", help="profile one pool evaluation")
    args = ap.parse_args(argv)
    counts = [int(w) for w in args.workers.split(",")]

    print(f"pool: objects={args.objects}, {args.per_object} grasps asked per object, planner seed {args.seed}")
    pool_medians = {}
    for w in counts:
        times = time_pools(args.objects, args.per_object, args.seed, w, args.pool_repeats)
        pool_medians[w] = statistics.median(times)
        print(f"  one pool with {w} worker(s): median {pool_medians[w]:.2f} s of {[round(t, 2) for t in times]}")
    if args.profile:
        profile_pool(args.objects, args.per_object, args.seed)

    results = {}
    for w in counts:
        with make_runner(w) as runner:
            t0 = time.perf_counter()
            r = anneal(GripperDesign(), args.objects, args.iterations, args.seed, runner, per_object=args.per_object)
            wall = time.perf_counter() - t0
        results[w] = (r, wall)
        print(f"\nanneal, {args.iterations} iterations, {w} worker(s) [{runner.description}]: {wall:.1f} s "
              f"({wall / 60:.2f} min), {r.num_evaluations} pools planned, {wall / r.num_evaluations:.2f} s per pool")
    base = counts[0]
    for w in counts[1:]:
        same = results[w][0].history == results[base][0].history
        print(f"speed-up {w} vs {base} worker(s): {results[base][1] / results[w][1]:.2f}x "
              f"(one pool: {pool_medians[base] / pool_medians[w]:.2f}x); identical history: {same}")

    r = results[counts[-1]][0]
    print("\nbest link lengths (mm):  ours  paper")
    for row in r.comparison():
        print(f"  {row['field']:20s} {row['ours_mm']:5.1f}  {PAPER_LENGTHS_MM[row['field']]:5.1f}")
    best_step = max(r.history, key=lambda s: s.quality)
    print(f"Q: seed {r.seed_quality:.4f} -> best {r.best_quality:.4f}; {best_step.num_force_closure} force-closed "
          f"of {best_step.num_grasps} grasps; accepted {sum(s.accepted for s in r.history[1:])} of {r.iterations}")
    with make_runner(counts[-1]) as runner:
        a = analyse_pool(r.best_design, args.objects, args.per_object, args.seed, runner)
    f, wide, c = a.fit, a.fit_with_stops, a.contact_fit
    print(f"pulley ratio over the best design's pool of {a.num_grasps} grasps (paper: 1.35 over 760):")
    print(f"  free motion:         {f.ratio:.4f}  R² {f.r_squared:.4f}  {f.num_samples} samples, "
          f"{f.num_used}/{f.num_histories} finger closings")
    print(f"  springs impose:      {a.free_closing_ratio:.4f}  (r1/r2 = {a.pulley_ratio:.4f})")
    print(f"  with stop phases:    {wide.ratio:.4f}  R² {wide.r_squared:.4f}  {wide.num_samples} samples")
    print(f"  contact angles:      {c.ratio:.4f}  R² {c.r_squared:.4f}  {c.num_samples} fingers with both links")
    print(f"  contact classes:     {dict(a.contact_classes)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
