"""Benchmark of the parametric CAD: medians of a full rebuild (draft, print) and of a one-slider rebuild.

Run: `python tests/bench/bench_cad.py [--rounds N]`. A script, not a test (pytest does not collect it).
Targets (issue 3, this 2-core machine): all parts at draft <= 50 ms, one-part change <= 15 ms,
print resolution <= 500 ms.

`--threads` instead builds every part at draft in two fresh processes, one with manifold3d's
default thread pool and one with `STUDIO_GEOMETRY_THREADS=1` (what pool workers get), and prints
the median wall and CPU time of each part in both, and their ratios, in one run.

`--live` builds each part at draft and at the view-only "live" resolution, alternating, every
round a design no cache holds (a new proximal length, palm width and so on), and prints the
median CPU time of each and their ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

from cad.part import PART_NAMES, build_parts, clear_cache
from studio.design import GripperDesign

#: One slider per part-touching field, cycled so every round is a cache miss for that part only.
ONE_SLIDER = (("distal_length_mm", 40.0, 44.4), ("proximal_length_mm", 60.0, 58.4),
              ("knuckle_length_mm", 30.0, 34.2))


def _median_ms(samples: list[float]) -> float:
    return 1e3 * statistics.median(samples)


def _part_times(rounds: int) -> dict[str, tuple[float, float]]:
    """(median wall, median CPU of the whole process) [ms] of each part's draft build in this process."""
    from cad.part import BUILDERS

    design = GripperDesign()
    out = {}
    for name in PART_NAMES:
        BUILDERS[name](design, "draft")  # warm-up
        wall, cpu = [], []
        for _ in range(rounds):
            t0, c0 = time.perf_counter(), time.process_time()
            BUILDERS[name](design, "draft")
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        out[name] = (_median_ms(wall), _median_ms(cpu))
    return out


def _threads(rounds: int) -> int:
    runs = {}
    for label, value in (("default pool", "0"), ("one thread", "1")):
        env = {**os.environ, "STUDIO_GEOMETRY_THREADS": value}
        done = subprocess.run([sys.executable, __file__, "--child", str(rounds)], env=env, check=True,
                              capture_output=True, text=True)
        runs[label] = json.loads(done.stdout.strip().splitlines()[-1])
    print(f"draft part builds, {rounds} rounds each, median wall / CPU ms ({os.cpu_count()} CPUs)")
    print(f"  {'part':10s} {'default pool':>18s} {'one thread':>18s}   wall ratio  CPU ratio")
    for name in PART_NAMES:
        (w0, c0), (w1, c1) = runs["default pool"][name], runs["one thread"][name]
        print(f"  {name:10s} {w0:8.1f} / {c0:7.1f} {w1:8.1f} / {c1:7.1f}   {w1 / w0:9.2f}  {c1 / c0:9.2f}")
    tot = {k: [sum(v[n][i] for n in PART_NAMES) for i in (0, 1)] for k, v in runs.items()}
    print(f"  {'all parts':10s} {tot['default pool'][0]:8.1f} / {tot['default pool'][1]:7.1f} "
          f"{tot['one thread'][0]:8.1f} / {tot['one thread'][1]:7.1f}   "
          f"{tot['one thread'][0] / tot['default pool'][0]:9.2f}  {tot['one thread'][1] / tot['default pool'][1]:9.2f}")
    return 0


def _live(rounds: int) -> int:
    from cad.part import BUILDERS

    base = GripperDesign()
    cpu: dict[tuple[str, str], list[float]] = {}
    for k in range(rounds):
        # every field a part reads moves a little, so every build is a real one
        design = base.replace(proximal_length_mm=50.0 + 0.01 * k, distal_length_mm=40.0 + 0.01 * k,
                              knuckle_length_mm=30.0 + 0.01 * k, palm_width_mm=70.0 + 0.01 * k,
                              spool_radius_mm=base.spool_radius_mm + 0.001 * k,
                              link_thickness_mm=base.link_thickness_mm + 0.001 * k)
        for name in PART_NAMES:
            for res in ("draft", "live") if k % 2 else ("live", "draft"):
                c0 = time.process_time()
                BUILDERS[name](design, res)
                cpu.setdefault((name, res), []).append(time.process_time() - c0)
    print(f"part builds at draft and live resolution, {rounds} rounds alternated, median CPU ms")
    print(f"  {'part':10s} {'draft':>8s} {'live':>8s}  live/draft")
    total = {"draft": 0.0, "live": 0.0}
    for name in PART_NAMES:
        d, v = (_median_ms(cpu[(name, r)]) for r in ("draft", "live"))
        total["draft"] += d
        total["live"] += v
        print(f"  {name:10s} {d:8.1f} {v:8.1f}  {v / d:9.2f}")
    print(f"  {'all parts':10s} {total['draft']:8.1f} {total['live']:8.1f}  {total['live'] / total['draft']:9.2f}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=9)
    parser.add_argument("--threads", action="store_true", help="default thread pool against one thread")
    parser.add_argument("--live", action="store_true", help="draft against the view-only live resolution")
    parser.add_argument("--child", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(_part_times(args.child)))
        return 0
    if args.threads:
        return _threads(args.rounds)
    if args.live:
        from cad.primitive import one_geometry_thread

        one_geometry_thread()  # as in a CAD worker process
        return _live(args.rounds)
    design = GripperDesign()
    build_parts(design, "draft")  # import and first-call warm-up
    results: dict[str, list[float]] = {"draft": [], "print": [], **{f: [] for f, _, _ in ONE_SLIDER}}
    per_part: dict[str, list[float]] = {n: [] for n in PART_NAMES}
    for _ in range(args.rounds):
        for res in ("draft", "print"):
            clear_cache()
            t0 = time.perf_counter()
            build_parts(design, res)
            results[res].append(time.perf_counter() - t0)
        clear_cache()
        build_parts(design, "draft")
        for name, value, _ in ONE_SLIDER:
            moved = design.replace(**{name: value})
            t0 = time.perf_counter()
            build_parts(moved, "draft")
            results[name].append(time.perf_counter() - t0)
        from cad.part import BUILDERS

        for n in PART_NAMES:
            t0 = time.perf_counter()
            BUILDERS[n](design, "draft")
            per_part[n].append(time.perf_counter() - t0)
    print(f"cad benchmark, {args.rounds} rounds, median [min..max] ms")
    for key, samples in results.items():
        label = {"draft": "full rebuild, draft", "print": "full rebuild, print"}.get(key, f"one slider: {key}")
        print(f"  {label:36s} {_median_ms(samples):7.1f}  [{1e3 * min(samples):.1f}..{1e3 * max(samples):.1f}]")
    print("  per part, draft: " + ", ".join(f"{n} {_median_ms(s):.1f}" for n, s in per_part.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
