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
from studio.sim.mujoco_scene import MjScene, wxyz_matrices
from studio.sim.outcome import PRESS_FORCE_N, Evidence, classify, fingers_pressing
from studio.sim.sequence import (
    HOLD_S,
    LIFT_HEIGHT_M,
    LIFT_S,
    SETTLE_S,
    SHAKE_S,
    CancelFn,
    ProgressFn,
    close_time_limit_s,
    lift_dropped,
    lift_mount_offset_m,
    run_phases,
    spools_stalled,
)
from studio.sim.trajectory import Trajectory

TRIALS = ("close", "lift")


def _contact_lost_s(scene: MjScene, motor_start_s: float) -> float | None:
    """Seconds after the motor started when the fingers last lost all contact with the object (at the
    record rate); None if a finger touches at the end or none ever did (as the pybullet scene's)."""
    rec = scene.records
    if not len(rec):
        return None
    touching = rec.column("contact_force_n").reshape(len(rec), -1).sum(axis=1) > PRESS_FORCE_N
    if touching[-1] or not touching.any():
        return None
    last = int(np.flatnonzero(touching)[-1])
    return float(rec.column("t_s")[last + 1] - motor_start_s)


def _verdict(scene: MjScene, ev: Evidence, metrics: dict[str, float]) -> tuple[str, str, dict[str, float]]:
    """Classify with the one classifier, keep its record for the trajectory, merge its numbers."""
    v = classify(ev)
    scene.verdict = v
    metrics.update({k: x for k, x in v.numbers.items() if x is not None})
    return v.outcome, v.reason, metrics


def close_in_mujoco(scene: MjScene, progress: ProgressFn | None = None,
                    cancel: CancelFn | None = None) -> tuple[str, str, dict[str, float]]:
    """Settle, wind both motors to stall, classify (`studio.sim.outcome.classify`)."""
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
    d = (p_end - p_settled) * 1e3
    force, _, palm = scene.contact_forces()
    axis = wxyz_matrices(np.asarray([scene.mount_wxyz]))[0, :, 2]  # the palm's +z: where the fingers point
    ev = Evidence(touched=bool(np.isfinite(scene.first_t).any()),
                  squeeze_n=(float(force[0].sum()), float(force[1].sum())),
                  approach_displacement_mm=float(d @ axis), displacement_mm=float(np.linalg.norm(d)),
                  contact_lost_s=_contact_lost_s(scene, SETTLE_S))
    scene.close_evidence = ev
    metrics = {"close_time_s": scene.t - SETTLE_S, "stalled": float(stalled[0]),
               "palm_force_n": palm, "tendon_force_n": float(np.mean(scene.tendon_forces_n())),
               "settle_displacement_mm": float(np.linalg.norm(p_settled - p_start)) * 1e3}
    return _verdict(scene, ev, metrics)


def lift_in_mujoco(scene: MjScene, progress: ProgressFn | None = None,
                   cancel: CancelFn | None = None) -> tuple[str, str, dict[str, float]]:
    """Lift the closed gripper, shake it, hold; classify again with the lift, the slip and the squeeze at the end."""
    rel0 = scene.object_in_palm()
    z0 = float(scene.object_pose()[0][2])
    t0 = scene.t

    def stop(s: MjScene) -> bool:
        if lift_dropped(float(s.object_pose()[0][2]), z0, s.t - t0, fingers_pressing(s.contact_forces()[0])):
            return s.t - t0 > LIFT_S
        return False

    scene.follow_mount(lift_mount_offset_m, t0)
    try:
        scene.run(LIFT_S + SHAKE_S + HOLD_S, stop=stop, progress=progress, cancel=cancel)
    finally:
        scene.follow_mount(None)
    slip = float(np.linalg.norm(scene.object_in_palm() - rel0)) * 1e3
    lifted_mm = (float(scene.object_pose()[0][2]) - z0) * 1e3
    force, _, _ = scene.contact_forces()
    ev0 = scene.close_evidence
    assert ev0 is not None
    ev = Evidence(touched=ev0.touched, squeeze_n=(float(force[0].sum()), float(force[1].sum())),
                  approach_displacement_mm=ev0.approach_displacement_mm, displacement_mm=ev0.displacement_mm,
                  contact_lost_s=_contact_lost_s(scene, SETTLE_S), lifted_mm=lifted_mm,
                  lift_height_mm=LIFT_HEIGHT_M * 1e3, slip_mm=slip)
    return _verdict(scene, ev, {})


def run_mujoco_trial(design: GripperDesign, obj: Any, trial: str = "close", *, mechanism: str | None = None,
                     seed: int = 0, progress: ProgressFn | None = None, cancel: CancelFn | None = None,
                     approach: str = "top", recipe: Recipe = DEFAULT_RECIPE,
                     time_step_s: float | None = None, palm_gap_m: float | None = None) -> Trajectory:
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
                    time_step_s=time_step_s, palm_gap_m=palm_gap_m)
    return run_in_scene(scene, trial, progress, cancel)


def run_in_scene(scene: MjScene, trial: str, progress: ProgressFn | None = None,
                 cancel: CancelFn | None = None) -> Trajectory:
    """Close (and lift) in a built scene and return its Trajectory."""
    if trial not in TRIALS:
        raise SimulationError(f"trial {trial!r} is not available in MuJoCo; choose one of: {', '.join(TRIALS)} "
                              "(pick_place needs the pybullet arm)")
    outcome, reason, metrics = run_phases(scene, trial, close_in_mujoco, lift_in_mujoco, _verdict, progress, cancel)
    return scene.trajectory(trial, outcome, reason, metrics)
