"""The engine-neutral timing and rules of a trial's sequence (settle, close to stall, lift, shake, hold).

Every engine's trial (`studio.sim.trial` in pybullet, `studio.sim.mujoco_trial`) and the
pick-and-place trial take their durations, the stall test, the lift profile and the drop test from
here, so that the same trial means the same thing everywhere. No engine is imported.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from studio.errors import SimulationDivergedError
from studio.sim.outcome import Evidence

#: The object settles on the table this long before the motor starts.
SETTLE_S = 0.2
#: Closing has stalled when both spools turn slower than this fraction of no-load speed while
#: the tendon force is at least STALL_FORCE_RATIO of the maximum, for STALL_HOLD_S.
STALL_SPEED_RATIO = 0.01
STALL_FORCE_RATIO = 0.95
STALL_HOLD_S = 0.05
#: Lift and shake profile.
LIFT_HEIGHT_M = 0.10
LIFT_S = 0.6
SHAKE_AMPLITUDE_M = 0.015
SHAKE_HZ = 2.0
SHAKE_S = 1.0
HOLD_S = 0.3

#: Closing outcomes after which a lift (or a pick) goes on.
KEPT = ("held", "caged", "pulled_in")

ProgressFn = Callable[[float], None]
CancelFn = Callable[[], bool]


def spools_stalled(history: list[tuple[float, tuple[float, ...]]], t_s: float, angles_rad: Sequence[float] | np.ndarray,
                   forces_n: Sequence[float] | np.ndarray, no_load_speed_rad_s: float, max_force_n: float) -> bool:
    """Closing has ended: every spool turned less than STALL_SPEED_RATIO of no-load speed on average
    over the last STALL_HOLD_S while its tendon pulls at least STALL_FORCE_RATIO of the maximum.
    `history` is the caller's (t, angles) list, appended to and trimmed here."""
    history.append((t_s, tuple(angles_rad)))
    while len(history) > 1 and history[1][0] <= t_s - STALL_HOLD_S:
        history.pop(0)
    t_old, angles_old = history[0]
    if t_s - t_old < STALL_HOLD_S - 1e-9:
        return False
    return all(abs(a - a0) < STALL_SPEED_RATIO * no_load_speed_rad_s * (t_s - t_old)
               and f >= STALL_FORCE_RATIO * max_force_n
               for a, a0, f in zip(angles_rad, angles_old, forces_n, strict=True))


def close_time_limit_s(mech: Any, motor: Any) -> float:
    """The longest a closing may take: 1.5 × the free closing at no-load speed, plus 1 s."""
    return 1.5 * mech.full_closing_travel_mm() / motor.no_load_tendon_speed_mm_s + 1.0


def progress_slice(progress: ProgressFn | None, lo: float, hi: float) -> ProgressFn | None:
    """A progress callback for the part [lo, hi] of a whole (None stays None)."""
    if progress is None:
        return None
    return lambda frac: progress(lo + (hi - lo) * frac)


def smooth(x: float) -> float:
    """0 → 1 with zero slope at both ends."""
    x = min(max(x, 0.0), 1.0)
    return 0.5 - 0.5 * math.cos(math.pi * x)


def lift_mount_offset_m(tau_s: float) -> tuple[float, float, float]:
    """Offset (x, y, z) [m] of the mount from its closing pose, `tau_s` after the lift began: a smooth
    rise of LIFT_HEIGHT_M over LIFT_S, then a figure-eight shake of SHAKE_AMPLITUDE_M at SHAKE_HZ."""
    z = LIFT_HEIGHT_M * smooth(tau_s / LIFT_S)
    x = y = 0.0
    if LIFT_S < tau_s <= LIFT_S + SHAKE_S:
        ph = 2 * math.pi * SHAKE_HZ * (tau_s - LIFT_S)
        env = math.sin(math.pi * (tau_s - LIFT_S) / SHAKE_S)  # ramps in and out
        x = SHAKE_AMPLITUDE_M * env * math.sin(ph)
        y = SHAKE_AMPLITUDE_M * env * math.sin(2 * ph)
    return x, y, z


def lift_dropped(object_z_m: float, z0_m: float, tau_s: float, in_contact: tuple[bool, bool]) -> bool:
    """The object is falling out: no finger presses and it lags well below the rising mount."""
    return not any(in_contact) and object_z_m < z0_m + 0.5 * LIFT_HEIGHT_M * smooth(tau_s / LIFT_S) - 0.01


#: A phase of a trial: (scene, progress, cancel) -> (outcome, reason, metrics).
Phase = Callable[[Any, "ProgressFn | None", "CancelFn | None"], tuple[str, str, dict[str, float]]]
#: The verdict of a scene from its evidence: (scene, evidence, metrics) -> (outcome, reason, metrics).
SceneVerdict = Callable[[Any, Evidence, dict[str, float]], tuple[str, str, dict[str, float]]]


def run_phases(scene: Any, trial: str, close: Phase, lift: Phase, verdict: SceneVerdict,
               progress: ProgressFn | None, cancel: CancelFn | None) -> tuple[str, str, dict[str, float]]:
    """Close, then lift if the close kept the object; in either engine's scene.

    A diverged physics becomes the verdict `diverged` with the engine's reason, as both engines report it.
    """
    try:
        outcome, reason, metrics = close(scene, progress_slice(progress, 0.0, 0.5 if trial == "lift" else 1.0),
                                         cancel)
        if trial == "lift":
            if outcome in KEPT:
                outcome, reason, more = lift(scene, progress_slice(progress, 0.5, 1.0), cancel)
                metrics.update(more)
            else:
                reason = f"not lifted: {reason}"
    except SimulationDivergedError as exc:
        ev = Evidence(touched=bool(np.isfinite(scene.first_t).any()), squeeze_n=(math.nan, math.nan),
                      approach_displacement_mm=math.nan, displacement_mm=math.nan, diverged=str(exc))
        outcome, reason, metrics = verdict(scene, ev, {})
    if progress is not None:
        progress(1.0)
    return outcome, reason, metrics
