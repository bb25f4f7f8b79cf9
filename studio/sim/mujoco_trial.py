"""Close and lift trials in MuJoCo: the pybullet trials' sequence, verdict rules and Trajectory.

The sequence is `studio.sim.trial`'s: the object settles for SETTLE_S with the motor off, the
motor winds until both spools stall (the same stall rule) or the same time limit, then the mount
rises and shakes along `lift_mount_offset_m`. The outcome comes from `studio.sim.outcome`, the
one classifier both engines call, on the same evidence: normal force per finger link, the
object's displacement, first touches, and for the lift the height gained and the slip in the palm.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cad.mjcf import DEFAULT_RECIPE, Recipe
from studio.design import GripperDesign
from studio.errors import SimulationError
from studio.sim.mujoco_scene import MjScene
from studio.sim.outcome import CloseEvidence, LiftEvidence, classify_close, classify_lift, fingers_pressing
from studio.sim.trajectory import Trajectory
from studio.sim.trial import (
    HOLD_S,
    LIFT_HEIGHT_M,
    LIFT_S,
    SETTLE_S,
    SHAKE_S,
    CancelFn,
    ProgressFn,
    _progress_slice,
    close_time_limit_s,
    lift_dropped,
    lift_mount_offset_m,
    spools_stalled,
)

TRIALS = ("close", "lift")


def close_in_mujoco(scene: MjScene, progress: ProgressFn | None = None,
                    cancel: CancelFn | None = None) -> tuple[str, str, dict[str, float]]:
    """Settle, wind both motors to stall, classify held / ejected / caged / missed."""
    scene.set_motor(0.0)
    p_start, _ = scene.object_pose()
    scene.run(SETTLE_S, cancel=cancel)
    p_settled, _ = scene.object_pose()
    scene.set_motor(1.0)
    history: list[tuple[float, tuple[float, ...]]] = []
    stalled = [False]

    def stop(s: MjScene) -> bool:
        stalled[0] = spools_stalled(history, s.t, s.spool_angles_rad(), s.tendon_forces_n(),
                                    s.motor.no_load_speed_rad_s, s.max_force_n)
        return stalled[0]

    scene.run(close_time_limit_s(scene.mech, scene.motor), stop=stop, progress=progress, cancel=cancel)
    p_end, _ = scene.object_pose()
    disp = float(np.linalg.norm(p_end - p_settled)) * 1e3
    force, _, palm = scene.contact_forces()
    metrics = {"displacement_mm": disp, "close_time_s": scene.t - SETTLE_S, "stalled": float(stalled[0]),
               "squeeze_n_finger_0": float(force[0].sum()), "squeeze_n_finger_1": float(force[1].sum()),
               "palm_force_n": palm, "tendon_force_n": float(np.mean(scene.tendon_forces_n())),
               "settle_displacement_mm": float(np.linalg.norm(p_settled - p_start)) * 1e3}
    outcome, reason = classify_close(CloseEvidence(force, scene.first_t.copy(), disp, SETTLE_S))
    return outcome, reason, metrics


def lift_in_mujoco(scene: MjScene, progress: ProgressFn | None = None,
                   cancel: CancelFn | None = None) -> tuple[str, str, dict[str, float]]:
    """Lift the closed gripper, shake it, hold; held or dropped with the slip in the palm frame."""
    rel0 = scene.object_in_palm()
    z0 = float(scene.object_pose()[0][2])
    base = scene.mount_pos.copy()
    t0 = scene.t

    def mount(s: MjScene) -> None:
        s.place_mount(base + np.array(lift_mount_offset_m(s.t + s.dt - t0)))
        s.t += s.dt  # the per-step clock inside a chunk (`run` sets it exactly after the chunk)

    dropped_at: list[float | None] = [None]

    def stop(s: MjScene) -> bool:
        if lift_dropped(float(s.object_pose()[0][2]), z0, s.t - t0, fingers_pressing(s.contact_forces()[0])):
            dropped_at[0] = s.t
            return s.t - t0 > LIFT_S
        return False

    scene.on_step = mount
    try:
        scene.run(LIFT_S + SHAKE_S + HOLD_S, stop=stop, progress=progress, cancel=cancel)
    finally:
        scene.on_step = None
    slip = float(np.linalg.norm(scene.object_in_palm() - rel0)) * 1e3
    lifted_mm = (float(scene.object_pose()[0][2]) - z0) * 1e3
    contact = fingers_pressing(scene.contact_forces()[0])
    dropped_after = dropped_at[0] - t0 if dropped_at[0] is not None else None
    outcome, reason = classify_lift(LiftEvidence(lifted_mm, LIFT_HEIGHT_M * 1e3, slip, contact, dropped_after))
    return outcome, reason, {"slip_mm": slip, "lifted_mm": lifted_mm}


def run_mujoco_trial(design: GripperDesign, obj: Any, trial: str = "close", *, mechanism: str | None = None,
                     seed: int = 0, progress: ProgressFn | None = None, cancel: CancelFn | None = None,
                     approach: str = "top", recipe: Recipe = DEFAULT_RECIPE,
                     time_step_s: float | None = None) -> Trajectory:
    """One close or lift trial in MuJoCo; the same arguments, Trajectory and outcomes as `run_trial`.

    Raises:
        SimulationError: an unknown trial (pick_place runs in pybullet only), a scene MuJoCo cannot
            compile, or diverged physics.
        JobCancelledError: `cancel` asked to stop.
    """
    if trial not in TRIALS:
        raise SimulationError(f"trial {trial!r} is not available in MuJoCo; choose one of: {', '.join(TRIALS)} "
                              "(pick_place needs the pybullet arm)")
    scene = MjScene(design, obj, mechanism=mechanism, seed=seed, approach=approach, recipe=recipe,
                    time_step_s=time_step_s)
    outcome, reason, metrics = close_in_mujoco(scene, _progress_slice(progress, 0.0, 0.5 if trial == "lift" else 1.0),
                                               cancel)
    if trial == "lift":
        if outcome in ("held", "caged"):
            outcome, reason, more = lift_in_mujoco(scene, _progress_slice(progress, 0.5, 1.0), cancel)
            metrics.update(more)
        else:
            reason = f"not lifted: {reason}"
    if progress is not None:
        progress(1.0)
    return scene.trajectory(trial, outcome, reason, metrics)
