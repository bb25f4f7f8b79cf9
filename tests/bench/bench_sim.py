"""Benchmark: wall time and real-time factor of a 2 s close+lift trial at the simulation recipe.

Run: `python tests/bench/bench_sim.py [--rounds N] [--object NAME] [--time-step-ms DT]
[--solver-iterations N]`. Not collected by pytest.
The trial is the library's empty PET bottle lying on the table, default design, movable pulley:
closing to stall, then lift and shake, truncated at 2 s of simulated time. Prints the median and
range over rounds, the time per physics step, and the setup cost (URDF load, object hulls).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from objects.library import get_object
from studio.design import GripperDesign
from studio.sim import trial as sim_trial
from studio.sim import world as sim_world


def one_round(design: GripperDesign, obj: object, sim_seconds: float, iterations: int,
              time_step_s: float = sim_world.TIME_STEP_S) -> tuple[float, float, float, int]:
    """(setup wall s, physics wall s, physics CPU s, physics steps) of one truncated close+lift."""
    t0 = time.perf_counter()
    scene = sim_trial.Scene(design, obj, seed=0, solver_iterations=iterations, time_step_s=time_step_s)
    t1 = time.perf_counter()
    c1 = time.process_time()
    try:
        sim_trial._close(scene, None, None)
        remaining = sim_seconds - scene.t
        if remaining > 0:
            # lift for the rest of the 2 s: the mount rises as in the lift trial
            base = scene.mount_pos.copy()
            t_lift = scene.t

            def mount(s: sim_trial.Scene) -> None:
                z = sim_trial.LIFT_HEIGHT_M * sim_trial._smooth((s.t - t_lift) / sim_trial.LIFT_S)
                s.world.move_anchor(s.mount, (base[0], base[1], base[2] + z), s.mount_wxyz,
                                    sim_trial.MOUNT_MAX_FORCE_N)

            scene.on_step = mount
            scene.run(remaining)
        t2 = time.perf_counter()
        return t1 - t0, t2 - t1, time.process_time() - c1, scene.steps
    finally:
        scene.close_world()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--object", default="pet_bottle_500ml_empty")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--solver-iterations", type=int, default=sim_world.SOLVER_ITERATIONS)
    ap.add_argument("--time-step-ms", type=float, default=sim_world.TIME_STEP_S * 1e3,
                    help="physics step (the recipe: 1 ms; see the README for what larger steps break)")
    args = ap.parse_args()
    dt = args.time_step_ms * 1e-3
    design, obj = GripperDesign(), get_object(args.object)
    one_round(design, obj, 0.2, args.solver_iterations, dt)  # warm caches: URDF file, object hulls
    setups, walls, cpus, steps = [], [], [], 0
    for _ in range(args.rounds):
        s, w, cpu, steps = one_round(design, obj, args.seconds, args.solver_iterations, dt)
        setups.append(s)
        walls.append(w)
        cpus.append(cpu)
    med = statistics.median(walls)
    cpu_med = statistics.median(cpus)
    print(f"close+lift {args.seconds:.1f} s of {args.object}, dt {dt * 1e3:g} ms, "
          f"{args.solver_iterations} solver iterations, {args.rounds} rounds")
    print(f"  physics wall {med:.3f} s (min {min(walls):.3f}, max {max(walls):.3f}) for {steps} steps: "
          f"{med / steps * 1e6:.0f} us/step")
    print(f"  real-time factor {args.seconds / med:.1f}x wall (best {args.seconds / min(walls):.1f}x); "
          f"{args.seconds / cpu_med:.1f}x per CPU-second of this process (machine load: {os.getloadavg()[0]:.1f})")
    print(f"  scene setup {statistics.median(setups) * 1e3:.0f} ms (URDF load, object, constraints)")


if __name__ == "__main__":
    main()
