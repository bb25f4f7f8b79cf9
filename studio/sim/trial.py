"""Physics trials (close, lift, pick_place) of a design on an object; SI units, world z up, table z = 0.

`run_trial` is the one entry point: it builds the pybullet `studio.sim.scene.Scene` (from a preset
or a planned grasp), runs the close and lift phases (`studio.sim.phases`) or pick-and-place
(`studio.sim.pick_place`), or hands the trial to MuJoCo (`studio.sim.mujoco_trial`). The outcome
is decided from contacts and object motion after the fact, with the same rules for every mechanism
and object (`studio.sim.outcome`); the timing of the sequence is `studio.sim.sequence`.

The names other modules have long imported from here are re-exported below.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from cad.mjcf import DEFAULT_RECIPE
from studio.design import GripperDesign
from studio.errors import SimulationError
from studio.sim import world as pbw
from studio.sim.layout import DOWN_WXYZ as DOWN_WXYZ  # re-exported: the studio's layout preview reads them
from studio.sim.layout import FINGER_GAP_MARGIN_M as FINGER_GAP_MARGIN_M
from studio.sim.layout import PALM_CLEARANCE_M as PALM_CLEARANCE_M
from studio.sim.layout import TABLE_CLEARANCE_M as TABLE_CLEARANCE_M
from studio.sim.layout import placed_object as placed_object
from studio.sim.outcome import CONTACT_FORCE_N as CONTACT_FORCE_N
from studio.sim.outcome import EJECT_DISPLACEMENT_MM as EJECT_DISPLACEMENT_MM
from studio.sim.phases import close_phase, lift_phase, scene_verdict
from studio.sim.pick_place import run_pick_place
from studio.sim.scene import RECORD_PERIOD_S as RECORD_PERIOD_S
from studio.sim.scene import Scene as Scene
from studio.sim.sequence import HOLD_S as HOLD_S
from studio.sim.sequence import KEPT as KEPT
from studio.sim.sequence import LIFT_HEIGHT_M as LIFT_HEIGHT_M
from studio.sim.sequence import LIFT_S as LIFT_S
from studio.sim.sequence import SETTLE_S as SETTLE_S
from studio.sim.sequence import SHAKE_S as SHAKE_S
from studio.sim.sequence import CancelFn as CancelFn
from studio.sim.sequence import ProgressFn as ProgressFn
from studio.sim.sequence import close_time_limit_s as close_time_limit_s
from studio.sim.sequence import lift_dropped as lift_dropped
from studio.sim.sequence import lift_mount_offset_m as lift_mount_offset_m
from studio.sim.sequence import run_phases
from studio.sim.sequence import spools_stalled as spools_stalled
from studio.sim.trajectory import ENGINES as ENGINES
from studio.sim.trajectory import Trajectory
from studio.sim.verify import verified

TRIALS = ("close", "lift", "pick_place")


def run_trial(design: GripperDesign, obj: Any, trial: str = "close", *, mechanism: str | None = None,
              seed: int = 0, progress: ProgressFn | None = None, cancel: CancelFn | None = None,
              approach: str = "top", solver_iterations: int | None = None, time_step_s: float | None = None,
              verify: bool = False, start: Any | None = None, engine: str = "pybullet",
              palm_gap_m: float | None = None) -> Trajectory:
    """Simulate one trial of a design on an object and return its recorded Trajectory.

    Args:
        design: the gripper design.
        obj: a HouseholdObject (library or imported mesh).
        trial: "close" (motor to stall on the object resting on the table), "lift" (close, then
            lift 100 mm and shake ±15 mm at 2 Hz), or "pick_place" (the gripper on a 6-axis arm).
        mechanism: tendon network to simulate (default: the design's).
        seed: seeds the object's placement jitter (σ = 1 mm, 1°) and the hall-sensor noise.
        progress: called with the fraction done (0..1).
        cancel: polled every 10 ms of simulated time; when it returns True, JobCancelledError is raised.
        approach: "top" (gripper pointing down, elongated objects laid on their side) or "side"
            (upright object, gripper horizontal, palm next to it: a power grasp from the side);
            close and lift only.
        solver_iterations: override the recipe's 50 constraint-solver iterations. Measured: 20
            halves the cost but let a lift diverge (a distal joint 0.37 rad past its stop), so only
            for batch work that has checked its outcomes against the recipe.
        time_step_s: override the recipe's 1 ms physics step.
        verify: rerun at half the time step and twice the solver iterations; if the outcomes differ
            the result is `marginal` with both verdicts (`studio.sim.verify`).
        start: a `studio.sim.grasp_start.GraspStart` (a planned grasp of a pool): the gripper starts
            at that pose on the object as planned, instead of the `approach` preset.
        palm_gap_m: side approach only: the palm face this far short of the object's near side
            (None: the preset's 5 mm, or the fingertips short of an object too wide to straddle).

    The outcome is decided by `studio.sim.outcome.classify`; a physics that diverges during
    close or lift gives the outcome `diverged` (with the engine's reason) rather than an error.
        engine: "pybullet" (default) or "mujoco" (`studio.sim.mujoco_trial`: close and lift; the
            same Trajectory, outcome rules and replay). `time_step_s` then overrides MuJoCo's step.

    Raises:
        SimulationError: the scene could not be built (or pick_place diverged).
        JobCancelledError: `cancel` asked to stop.
    """
    if trial not in TRIALS:
        raise SimulationError(f"trial {trial!r} is unknown; choose one of: {', '.join(TRIALS)}")
    if engine not in ENGINES:
        raise SimulationError(f"engine {engine!r} is unknown; choose one of: {', '.join(ENGINES)}")
    if engine == "mujoco":
        return _run_mujoco(design, obj, trial, mechanism=mechanism, seed=seed, progress=progress, cancel=cancel,
                           approach=approach, time_step_s=time_step_s, solver_iterations=solver_iterations,
                           verify=verify, start=start, palm_gap_m=palm_gap_m)
    its = pbw.SOLVER_ITERATIONS if solver_iterations is None else int(solver_iterations)
    if its < 1:
        raise SimulationError(f"solver_iterations={its} must be at least 1")
    dt = pbw.TIME_STEP_S if time_step_s is None else float(time_step_s)
    if not 1e-5 <= dt <= 0.01:
        raise SimulationError(f"time_step_s={dt!r} is out of range; allowed: 1e-05 to 0.01 s")

    def once(step_s: float, iterations: int) -> Trajectory:
        if trial == "pick_place":
            if approach != "top" or start is not None:
                raise SimulationError("pick_place approaches from the top preset only, not "
                                      f"{'a planned grasp' if start is not None else repr(approach)}")
            return run_pick_place(design, obj, mechanism=mechanism, seed=seed, progress=progress, cancel=cancel,
                                  solver_iterations=iterations, time_step_s=step_s)
        if start is not None:
            scene = start.scene(design, obj, mechanism=mechanism, seed=seed, time_step_s=step_s,
                                solver_iterations=iterations)
        else:
            scene = Scene(design, obj, mechanism=mechanism, seed=seed, approach=approach, solver_iterations=iterations,
                          time_step_s=step_s, palm_gap_m=palm_gap_m)
        try:
            traj = _run_scene(scene, trial, progress, cancel)
            return traj if start is None else start.annotate(traj)
        finally:
            scene.close_world()

    if verify:
        return verified(once, dt, its)
    return once(dt, its)


def _run_mujoco(design: GripperDesign, obj: Any, trial: str, *, mechanism: str | None, seed: int,
                progress: ProgressFn | None, cancel: CancelFn | None, approach: str, time_step_s: float | None,
                solver_iterations: int | None, verify: bool, start: Any | None,
                palm_gap_m: float | None = None) -> Trajectory:
    """`run_trial` in MuJoCo (`studio.sim.mujoco_trial`), with `verify` on its own step and iterations."""
    from studio.sim.mujoco_planned import run_planned_trial
    from studio.sim.mujoco_trial import run_mujoco_trial

    base = DEFAULT_RECIPE if solver_iterations is None else dataclasses.replace(
        DEFAULT_RECIPE, iterations=int(solver_iterations))
    if base.iterations < 1:
        raise SimulationError(f"solver_iterations={base.iterations} must be at least 1")

    def once(step_s: float, iterations: int) -> Trajectory:
        recipe = dataclasses.replace(base, iterations=iterations)
        if start is not None:  # a planned grasp: the pose of the pool, the object as planned
            return run_planned_trial(design, start, trial, mechanism=mechanism, seed=seed, progress=progress,
                                     cancel=cancel, recipe=recipe, time_step_s=step_s)
        return run_mujoco_trial(design, obj, trial, mechanism=mechanism, seed=seed, progress=progress, cancel=cancel,
                                approach=approach, recipe=recipe, time_step_s=step_s, palm_gap_m=palm_gap_m)

    dt = base.timestep_s if time_step_s is None else float(time_step_s)
    if verify:
        return verified(once, dt, base.iterations)
    return once(dt, base.iterations)



def _run_scene(scene: Scene, trial: str, progress: ProgressFn | None, cancel: CancelFn | None) -> Trajectory:
    """Close (and lift) in a built scene; a diverged physics becomes the verdict `diverged`."""
    outcome, reason, metrics = run_phases(scene, trial, close_phase, lift_phase, scene_verdict, progress, cancel)
    return scene.trajectory(trial, outcome, reason, metrics)
