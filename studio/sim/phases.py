"""The close and lift phases of a trial in a pybullet `Scene`, shared by every trial and pick-and-place.

Each phase runs the physics, gathers the `studio.sim.outcome.Evidence` and classifies it; the
verdict stays on the scene and its numbers go into the metrics.
"""

from __future__ import annotations

import numpy as np

from studio.sim.outcome import Evidence, classify
from studio.sim.scene import LINKS, MOUNT_MAX_FORCE_N, Scene
from studio.sim.sequence import (
    HOLD_S,
    LIFT_HEIGHT_M,
    LIFT_S,
    SETTLE_S,
    SHAKE_S,
    CancelFn,
    ProgressFn,
    lift_dropped,
    lift_mount_offset_m,
)


def close_phase(scene: Scene, progress: ProgressFn | None,
                cancel: CancelFn | None) -> tuple[str, str, dict[str, float]]:
    """Settle, run the motors until stall, classify (`studio.sim.outcome.classify`)."""
    scene.set_motor(0.0)
    c_start = scene.object_com()
    scene.run(SETTLE_S, cancel=cancel)
    c_settled = scene.object_com()
    settle_mm = float(np.linalg.norm(c_settled - c_start)) * 1e3
    scene.set_motor(1.0)
    scene.motor_start_t = scene.t
    stall_since: list[float | None] = [None]

    def stop(s: Scene) -> bool:
        if s.stalled():
            stall_since[0] = s.t
            return True
        return False

    t_max = scene.max_close_time_s()
    scene.run(t_max, stop=stop, progress=progress, cancel=cancel)
    stalled = stall_since[0] is not None
    force, _, palm = scene.contact_forces()
    d = (scene.object_com() - c_settled) * 1e3
    ev = Evidence(touched=bool(np.isfinite(scene.first_t).any()),
                  squeeze_n=(float(force[0].sum()), float(force[1].sum())),
                  approach_displacement_mm=float(d @ scene.approach_axis()), displacement_mm=float(np.linalg.norm(d)),
                  contact_lost_s=scene.contact_lost_s())
    scene.close_evidence = ev
    metrics = {"close_time_s": scene.t - scene.motor_start_t, "stalled": float(stalled), "palm_force_n": palm,
               "tendon_force_n": float(np.mean([d.tendon_force_n for d in scene.drives])),
               "settle_displacement_mm": settle_mm}
    return scene_verdict(scene, ev, metrics)


def scene_verdict(scene: Scene, ev: Evidence, metrics: dict[str, float]) -> tuple[str, str, dict[str, float]]:
    """Classify, keep the verdict on the scene, and merge its numbers into the metrics."""
    v = classify(ev)
    scene.verdict = v
    metrics.update({k: x for k, x in v.numbers.items() if x is not None})
    order = touch_order(scene)
    reason = v.reason if v.outcome == "missed" else f"{v.reason}; first touches: {order}"
    return v.outcome, reason, metrics


def touch_order(scene: Scene) -> str:
    items = [(scene.first_t[i, j], f"finger_{i}_{LINKS[j]}") for i in range(2) for j in range(2)
             if np.isfinite(scene.first_t[i, j])]
    if not items:
        return "none"
    return ", ".join(f"{name} at {t - SETTLE_S:.3f} s" for t, name in sorted(items))


def lift_phase(scene: Scene, progress: ProgressFn | None,
               cancel: CancelFn | None) -> tuple[str, str, dict[str, float]]:
    """Lift the closed gripper, shake it, hold; classify again with the lift, the slip in the palm frame and the
    squeeze at the end."""
    rel0 = scene.object_in_palm()
    z0 = float(scene.object_pose()[0][2])
    base = scene.mount_pos.copy()
    t0 = scene.t
    total = LIFT_S + SHAKE_S + HOLD_S

    def mount(s: Scene) -> None:
        x, y, z = lift_mount_offset_m(s.t - t0)
        s.world.move_anchor(s.mount, (base[0] + x, base[1] + y, base[2] + z), s.mount_wxyz, MOUNT_MAX_FORCE_N)

    scene.on_step = mount

    def stop(s: Scene) -> bool:
        if lift_dropped(float(s.object_pose()[0][2]), z0, s.t - t0, s.fingers_in_contact()):
            return s.t - t0 > LIFT_S  # let it fall a little for the replay, then stop
        return False

    scene.run(total, stop=stop, progress=progress, cancel=cancel)
    scene.on_step = None
    rel1 = scene.object_in_palm()
    slip = float(np.linalg.norm(rel1 - rel0)) * 1e3
    lifted = float(scene.object_pose()[0][2]) - z0
    force, _, _ = scene.contact_forces()
    ev0 = scene.close_evidence
    assert ev0 is not None
    ev = Evidence(touched=ev0.touched, squeeze_n=(float(force[0].sum()), float(force[1].sum())),
                  approach_displacement_mm=ev0.approach_displacement_mm, displacement_mm=ev0.displacement_mm,
                  contact_lost_s=scene.contact_lost_s(), lifted_mm=lifted * 1e3, lift_height_mm=LIFT_HEIGHT_M * 1e3,
                  slip_mm=slip)
    return scene_verdict(scene, ev, {})
