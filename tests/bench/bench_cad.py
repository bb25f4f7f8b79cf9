"""Benchmark of the parametric CAD: medians of a full rebuild (draft, print) and of a one-slider rebuild.

Run: `python tests/bench/bench_cad.py [--rounds N]`. A script, not a test (pytest does not collect it).
Targets (issue 3, this 2-core machine): all parts at draft <= 50 ms, one-part change <= 15 ms,
print resolution <= 500 ms.
"""

from __future__ import annotations

import argparse
import statistics
import time

from cad.part import PART_NAMES, build_parts, clear_cache
from studio.design import GripperDesign

#: One slider per part-touching field, cycled so every round is a cache miss for that part only.
ONE_SLIDER = (("distal_length_mm", 40.0, 44.4), ("proximal_length_mm", 60.0, 58.4),
              ("knuckle_length_mm", 30.0, 34.2))


def _median_ms(samples: list[float]) -> float:
    return 1e3 * statistics.median(samples)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=9)
    args = parser.parse_args(argv)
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
