"""Trials per second of the quick Fig. 13 study (`StudyConfig.quick()`, MuJoCo) on 1 and 2 local workers,
both measured in this one run (interleaved: 1, 2, 1, 2, ...), each in a fresh folder so that nothing
resumes. Prints every repeat, the median trials/s of each and the ratio 2 workers / 1 worker.

Usage: nice -n 10 .venv/bin/python tests/bench/bench_study.py [REPEATS (default 3)] [--quick-subset]
(--quick-subset: only the movable pulley and sequential networks, 48 trials instead of 120).
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

from studio.study import StudyConfig, run_study


def main(argv: list[str]) -> None:
    repeats = int(next((a for a in argv if a.isdigit()), "3"))
    config = StudyConfig.quick()
    if "--quick-subset" in argv:
        config = config.replace(networks=("movable_pulley", "sequential"))
    rates: dict[int, list[float]] = {1: [], 2: []}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(repeats):
            for workers in (1, 2):
                out = Path(tmp) / f"w{workers}-r{rep}"
                t0 = time.perf_counter()
                result = run_study(config, out, workers=workers)
                seconds = time.perf_counter() - t0
                assert result.ran == config.num_tasks()
                rates[workers].append(result.ran / seconds)
                print(f"repeat {rep}: {workers} worker(s): {result.ran} trials in {seconds:.1f} s = "
                      f"{rates[workers][-1]:.2f} trials/s", flush=True)
    m1, m2 = statistics.median(rates[1]), statistics.median(rates[2])
    print(f"median over {repeats} repeat(s): 1 worker {m1:.2f} trials/s, 2 workers {m2:.2f} trials/s, "
          f"ratio {m2 / m1:.2f}")


if __name__ == "__main__":
    main(sys.argv[1:])
