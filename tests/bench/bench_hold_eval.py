"""Benchmark: where the CPU of one `hold` evaluation goes, and the floor MuJoCo's stepping sets.

Run: python tests/bench/bench_hold_eval.py [--per-object 4] [--designs 2]

Not collected by pytest. Runs the object tasks of one evaluation of `studio optimise --objective
hold` at the default budget (every library object, `--per-object` planned grasps, 1 seed, MuJoCo)
in this process, for `--designs` designs in a row (the first pays the process's warm-up: object
meshes, slice caches, MJCF exports; the last is the default design). `mujoco.mj_step` is timed
around each call, so it prints, per design, the CPU time, MuJoCo's own stepping within it, the
steps and what is left (planning, scene setup and the Python between steps). The last line is
the floor: 200 evaluations at that stepping time on two cores, with everything else free.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import mujoco  # noqa: E402

from objects.library import object_names  # noqa: E402
from studio.design import GripperDesign  # noqa: E402
from studio.optimise.physics import ObjectTask, trial_object  # noqa: E402

_STEP = mujoco.mj_step
_ACC = {"s": 0.0, "steps": 0}


def _timed_step(model: object, data: object, nstep: int = 1) -> None:
    t = time.perf_counter()
    _STEP(model, data, nstep=nstep)
    _ACC["s"] += time.perf_counter() - t
    _ACC["steps"] += nstep


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--per-object", type=int, default=4)
    ap.add_argument("--designs", type=int, default=2, help="designs in a row; the last is the default design")
    args = ap.parse_args()
    mujoco.mj_step = _timed_step  # the scenes call mujoco.mj_step through the module
    names = object_names()
    designs = [GripperDesign().replace(proximal_length_mm=60.0 + k) for k in range(args.designs - 1)]
    designs.append(GripperDesign())
    trials = len(names) * args.per_object
    step_s = 0.0
    for k, design in enumerate(designs):
        _ACC.update(s=0.0, steps=0)
        c = time.process_time()
        for name in names:
            trial_object(ObjectTask(design.to_dict(), name, args.per_object, 1, "mujoco", 42, 0))
        cpu = time.process_time() - c
        step_s = _ACC["s"]
        steps = int(_ACC["steps"])
        print(f"design {k + 1} of {len(designs)}: {trials} lift trials, CPU {cpu:.1f} s; mj_step {step_s:.1f} s "
              f"({step_s / cpu:.0%}) over {steps} steps ({step_s / steps * 1e6:.0f} us a step, {steps / trials:.0f} "
              f"a trial); planning, setup and the Python between steps {cpu - step_s:.1f} s", flush=True)
    print(f"floor: 200 evaluations x {step_s:.1f} s of stepping / 2 cores = {200 * step_s / 2 / 60:.1f} min "
          f"(everything but mj_step free), against the 15 min target")


if __name__ == "__main__":
    main()
