"""Benchmark: the round trip of one draft part build through two worker processes, by transport.

Run: `python tests/bench/bench_cad_pool.py [--builds 40] [--rounds 3] [--busy 3]`. A script, not
a test (pytest does not collect it).

The CAD pool of `studio serve` sends each part a tab needs to a worker process and waits for its
mesh. This times that round trip for `studio.pipe_workers.PipeWorkers` (what the pool uses: the
asking thread writes to a worker's pipe and reads the answer) against
`studio.engine.ProcessPoolRunner` (concurrent.futures: helper threads carry the job and the result),
alternating, in one run: with the interpreter otherwise idle and with `--busy` threads that keep
the interpreter lock busy, as the tabs' threads of a busy server do. Every build is of a design no
worker has built before (a new proximal length each time), so each one is a real build.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import threading
import time

from cad.part import build_part_wire
from studio.design import GripperDesign
from studio.engine import ProcessPoolRunner
from studio.pipe_workers import PipeWorkers

_LENGTHS = (45.0 + 0.001 * k for k in itertools.count())


def _round_trips_ms(runner: ProcessPoolRunner | PipeWorkers, builds: int) -> list[float]:
    out = []
    for _ in range(builds):
        job = (GripperDesign(proximal_length_mm=round(next(_LENGTHS), 3)), "proximal", "draft")
        t0 = time.perf_counter()
        runner.map(build_part_wire, [job])
        out.append(1e3 * (time.perf_counter() - t0))
    return out


def _hold_the_interpreter(stop: threading.Event) -> None:
    x = 0
    while not stop.is_set():
        for i in range(1000):
            x += i


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--builds", type=int, default=40, help="builds per transport and round")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--busy", type=int, default=3, help="threads that hold the interpreter in the busy case")
    args = ap.parse_args()
    futures, pipes = ProcessPoolRunner(2), PipeWorkers(2)
    try:
        _round_trips_ms(futures, 4)
        _round_trips_ms(pipes, 4)  # start-up and imports
        print(f"draft proximal link built in one of 2 worker processes, {args.builds} builds x {args.rounds} rounds "
              "per transport (alternating); median round trip [ms]")
        for busy in (0, args.busy):
            stop = threading.Event()
            hogs = [threading.Thread(target=_hold_the_interpreter, args=(stop,), daemon=True) for _ in range(busy)]
            for t in hogs:
                t.start()
            times: dict[str, list[float]] = {"concurrent.futures": [], "pipes": []}
            for _ in range(args.rounds):
                times["concurrent.futures"] += _round_trips_ms(futures, args.builds)
                times["pipes"] += _round_trips_ms(pipes, args.builds)
            stop.set()
            for t in hogs:
                t.join()
            f, p = (statistics.median(times[k]) for k in ("concurrent.futures", "pipes"))
            print(f"  {busy} threads holding the interpreter: concurrent.futures {f:6.1f}, pipes {p:6.1f} "
                  f"(ratio {f / p:.2f})")
    finally:
        futures.close()
        pipes.close()


if __name__ == "__main__":
    main()
