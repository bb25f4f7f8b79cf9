"""Benchmark: wall time and real-time factor of a 2 s close+lift trial in pybullet and in MuJoCo.

Run: `python tests/bench/bench_sim.py [--rounds N] [--object NAME] [--time-step-ms DT]
[--solver-iterations N] [--mujoco-time-step-ms DT] [--engine both|pybullet|mujoco] [--floors]`. Not
collected by pytest. The trial is the library's empty PET bottle lying on the table, default design, movable
pulley: closing to stall, then lift, truncated at 2 s of simulated time. Each engine runs at its
own recipe; rounds alternate between the engines so that machine load hits both alike. Prints
the median and range over rounds, the time per physics step, the setup cost, and the ratio; for
MuJoCo, where the time went by MuJoCo's own timers. `--floors` adds two floors of MuJoCo's cost:
the same scene stepped for the same time in one C call (the motor on, the mount still), with its
contacts and without them.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from cad.mjcf import DEFAULT_RECIPE
from objects.library import get_object
from studio.design import GripperDesign
from studio.sim import world as sim_world
from studio.sim.phases import close_phase
from studio.sim.scene import MOUNT_MAX_FORCE_N, Scene
from studio.sim.sequence import LIFT_HEIGHT_M, LIFT_S, lift_mount_offset_m, smooth


def one_round(design: GripperDesign, obj: object, sim_seconds: float, iterations: int,
              time_step_s: float = sim_world.TIME_STEP_S) -> tuple[float, float, float, int]:
    """(setup wall s, physics wall s, physics CPU s, physics steps) of one truncated close+lift."""
    t0 = time.perf_counter()
    scene = Scene(design, obj, seed=0, solver_iterations=iterations, time_step_s=time_step_s)
    t1 = time.perf_counter()
    c1 = time.process_time()
    try:
        close_phase(scene, None, None)
        remaining = sim_seconds - scene.t
        if remaining > 0:
            # lift for the rest of the 2 s: the mount rises as in the lift trial
            base = scene.mount_pos.copy()
            t_lift = scene.t

            def mount(s: Scene) -> None:
                z = LIFT_HEIGHT_M * smooth((s.t - t_lift) / LIFT_S)
                s.world.move_anchor(s.mount, (base[0], base[1], base[2] + z), s.mount_wxyz,
                                    MOUNT_MAX_FORCE_N)

            scene.on_step = mount
            scene.run(remaining)
        t2 = time.perf_counter()
        return t1 - t0, t2 - t1, time.process_time() - c1, scene.steps
    finally:
        scene.close_world()


def one_mujoco_round(design: GripperDesign, obj: object, sim_seconds: float, time_step_s: float,
                     scenes: list[object] | None = None) -> tuple[float, float, float, int]:
    """The same truncated close+lift in MuJoCo (the mount rises as in the lift trial); the scene is
    appended to `scenes` if given (for its MuJoCo timers)."""
    from studio.sim import mujoco_trial as mj_trial
    from studio.sim.mujoco_scene import MjScene

    t0 = time.perf_counter()
    scene = MjScene(design, obj, seed=0, time_step_s=time_step_s)
    if scenes is not None:
        scenes.append(scene)
    t1 = time.perf_counter()
    c1 = time.process_time()
    mj_trial.close_in_mujoco(scene)
    remaining = sim_seconds - scene.t
    if remaining > 0:  # the mount rises as in the lift trial
        scene.follow_mount(lambda tau: (0.0, 0.0, lift_mount_offset_m(tau)[2]), scene.t)
        scene.run(remaining)
    t2 = time.perf_counter()
    return t1 - t0, t2 - t1, time.process_time() - c1, scene.steps


def _report(name: str, seconds: float, rounds: list[tuple[float, float, float, int]]) -> float:
    setups, walls, cpus = ([r[k] for r in rounds] for k in range(3))
    steps = rounds[-1][3]
    med = statistics.median(walls)
    print(f"  {name}: physics wall {med * 1e3:.1f} ms (min {min(walls) * 1e3:.1f}, max {max(walls) * 1e3:.1f}) "
          f"for {steps} steps: {med / steps * 1e6:.0f} us/step; real-time factor {seconds / med:.1f}x wall "
          f"(best {seconds / min(walls):.1f}x), {seconds / statistics.median(cpus):.1f}x per CPU-second; "
          f"setup {statistics.median(setups) * 1e3:.0f} ms")
    return med


#: MuJoCo's own timers of a step, as printed: (label, mjtTimer name)
_MJ_PIECES = (("collision", "POS_COLLISION"), ("constraint solve", "CONSTRAINT"))


def mujoco_floor(design: GripperDesign, obj: object, sim_seconds: float, time_step_s: float,
                 contacts: bool) -> tuple[float, float, float, int]:
    """The same scene stepped in one `mj_step(nstep=...)` call with the motor on and the mount still:
    MuJoCo's C code alone, no Python between steps. `contacts=False` switches its contacts off
    (`mjDSBL_CONTACT`: no collision, no contact solve; the object falls through the table)."""
    import mujoco

    from studio.sim.mujoco_scene import MjScene

    t0 = time.perf_counter()
    scene = MjScene(design, obj, seed=0, time_step_s=time_step_s)
    flags = int(scene.model.opt.disableflags)  # the compiled model is shared with the other rounds
    if not contacts:
        scene.model.opt.disableflags = flags | int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    scene.set_motor(1.0)
    n = int(round(sim_seconds / scene.dt))
    try:
        t1 = time.perf_counter()
        c1 = time.process_time()
        mujoco.mj_step(scene.model, scene.data, nstep=n)
        return t1 - t0, time.perf_counter() - t1, time.process_time() - c1, n
    finally:
        scene.model.opt.disableflags = flags


def _mujoco_pieces(scenes: list[object], walls: list[float]) -> None:
    """Print where a MuJoCo trial's wall time went: MuJoCo's step by its own timers, and the Python around it."""
    import mujoco

    def per_step_us(scene: object, name: str) -> float:
        timer = scene.data.timer  # type: ignore[attr-defined]
        piece = timer[int(getattr(mujoco.mjtTimer, f"mjTIMER_{name}"))].duration
        return piece / max(timer[int(mujoco.mjtTimer.mjTIMER_STEP)].number, 1) * 1e6

    steps = [s.data.timer[int(mujoco.mjtTimer.mjTIMER_STEP)] for s in scenes]  # type: ignore[attr-defined]
    step_ms = statistics.median(t.duration for t in steps) * 1e3
    python_ms = statistics.median(w - t.duration for w, t in zip(walls, steps, strict=True)) * 1e3
    parts = [(label, statistics.median(per_step_us(s, name) for s in scenes)) for label, name in _MJ_PIECES]
    step_us = statistics.median(t.duration / max(t.number, 1) for t in steps) * 1e6
    rest = step_us - sum(us for _, us in parts)
    print(f"    of it MuJoCo's mj_step {step_ms:.1f} ms ({step_us:.0f} us a step: "
          + ", ".join(f"{label} {us:.0f}" for label, us in parts)
          + f", the rest {rest:.0f}) and the Python between steps {python_ms:.1f} ms (medians)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--object", default="pet_bottle_500ml_empty")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--solver-iterations", type=int, default=sim_world.SOLVER_ITERATIONS)
    ap.add_argument("--time-step-ms", type=float, default=sim_world.TIME_STEP_S * 1e3,
                    help="physics step (the recipe: 1 ms; see the README for what larger steps break)")
    ap.add_argument("--mujoco-time-step-ms", type=float, default=DEFAULT_RECIPE.timestep_s * 1e3,
                    help="MuJoCo's step (its recipe: see docs/mujoco.md)")
    ap.add_argument("--engine", choices=("both", "pybullet", "mujoco"), default="both")
    ap.add_argument("--floors", action="store_true",
                    help="also time MuJoCo's scene stepped in one C call, with and without its contacts")
    args = ap.parse_args()
    dt = args.time_step_ms * 1e-3
    dt_mj = args.mujoco_time_step_ms * 1e-3
    design, obj = GripperDesign(), get_object(args.object)
    engines = ("pybullet", "mujoco") if args.engine == "both" else (args.engine,)
    scenes: list[object] = []
    runs = {"pybullet": lambda sec: one_round(design, obj, sec, args.solver_iterations, dt),
            "mujoco": lambda sec: one_mujoco_round(design, obj, sec, dt_mj, scenes),
            "mujoco floor, one C call": lambda sec: mujoco_floor(design, obj, sec, dt_mj, True),
            "mujoco floor, one C call, contacts off": lambda sec: mujoco_floor(design, obj, sec, dt_mj, False)}
    if args.floors and "mujoco" in engines:
        engines = (*engines, "mujoco floor, one C call", "mujoco floor, one C call, contacts off")
    for e in engines:
        runs[e](0.2)  # warm caches: URDF / MJCF files, object hulls
    scenes.clear()
    rounds: dict[str, list[tuple[float, float, float, int]]] = {e: [] for e in engines}
    for _ in range(args.rounds):
        for e in engines:
            rounds[e].append(runs[e](args.seconds))
    print(f"close+lift {args.seconds:.1f} s of {args.object}, {args.rounds} rounds (machine load "
          f"{os.getloadavg()[0]:.1f}); pybullet dt {dt * 1e3:g} ms, {args.solver_iterations} solver iterations; "
          f"MuJoCo dt {dt_mj * 1e3:g} ms, {DEFAULT_RECIPE.solver}, {DEFAULT_RECIPE.cone} cone, impratio "
          f"{DEFAULT_RECIPE.impratio:g}, noslip {DEFAULT_RECIPE.noslip_iterations}")
    med = {}
    for e in engines:
        med[e] = _report(e, args.seconds, rounds[e])
        if e == "mujoco":
            _mujoco_pieces(scenes, [r[1] for r in rounds[e]])
    if "pybullet" in med and "mujoco" in med:
        print(f"  MuJoCo is {med['pybullet'] / med['mujoco']:.1f}x faster than pybullet (median wall ratio)")


if __name__ == "__main__":
    main()
