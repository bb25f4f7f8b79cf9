"""The verdict of a trial from engine-neutral evidence: contacts per finger link, object motion, lift.

Every engine (pybullet in `studio.sim.trial`, MuJoCo in `studio.sim.mujoco_trial`) measures the
same quantities in SI units and millimetres and hands them here; the rules that turn them into
held / caged / ejected / missed / dropped live only in this module.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: A touched object that ends up out of the grasp and moved further than this was ejected.
EJECT_DISPLACEMENT_MM = 10.0
#: A link is "in contact" above this summed normal force.
CONTACT_FORCE_N = 0.05

_LINKS = ("proximal", "distal")


@dataclass(frozen=True, eq=False)
class CloseEvidence:
    """What the end of a closing shows.

    Attributes:
        contact_force_n: (2, 2) summed normal force of the object on each finger link at stall.
        first_contact_t_s: (2, 2) when each link first touched the object, trial clock (NaN: never).
        displacement_mm: how far the object moved from its settled pose during closing.
        motor_start_s: when the motor started (first touches are reported from there).
    """

    contact_force_n: np.ndarray
    first_contact_t_s: np.ndarray
    displacement_mm: float
    motor_start_s: float


@dataclass(frozen=True)
class LiftEvidence:
    """What the end of a lift-and-shake shows (lengths in mm, the slip in the palm frame)."""

    lifted_mm: float
    lift_height_mm: float
    slip_mm: float
    in_contact: tuple[bool, bool]
    dropped_after_s: float | None  # when both fingers lost the falling object, from the lift start


def fingers_pressing(contact_force_n: np.ndarray) -> tuple[bool, bool]:
    """Whether each finger presses on the object (its links' summed normal force above the threshold)."""
    f = np.asarray(contact_force_n, dtype=float)
    return bool(f[0].sum() > CONTACT_FORCE_N), bool(f[1].sum() > CONTACT_FORCE_N)


def touch_order(first_contact_t_s: np.ndarray, motor_start_s: float) -> str:
    """'finger_0_distal at 0.412 s, …' in the order the links first touched, from the motor start."""
    items = [(first_contact_t_s[i, j], f"finger_{i}_{_LINKS[j]}") for i in range(2) for j in range(2)
             if np.isfinite(first_contact_t_s[i, j])]
    if not items:
        return "none"
    return ", ".join(f"{name} at {t - motor_start_s:.3f} s" for t, name in sorted(items))


def classify_close(ev: CloseEvidence) -> tuple[str, str]:
    """(outcome, reason) of a closing: held, ejected, caged or missed."""
    force = np.asarray(ev.contact_force_n, dtype=float)
    contact = fingers_pressing(force)
    disp = ev.displacement_mm
    order = touch_order(ev.first_contact_t_s, ev.motor_start_s)
    if all(contact):
        links = [f"finger_{i}_{_LINKS[j]}" for i in range(2) for j in range(2) if force[i, j] > CONTACT_FORCE_N]
        return "held", (f"both fingers press on the object ({', '.join(links)}; squeeze {force[0].sum():.1f} / "
                        f"{force[1].sum():.1f} N) after it moved {disp:.1f} mm; first touches: {order}")
    if bool((~np.isnan(np.asarray(ev.first_contact_t_s, dtype=float))).any()):
        lost = [f"finger_{i}" for i in range(2) if not contact[i]]
        if disp > EJECT_DISPLACEMENT_MM:
            return "ejected", (f"the object was pushed {disp:.1f} mm and lost contact with {' and '.join(lost)} "
                               f"during closing; first touches: {order}")
        return "caged", (f"the fingers closed around the object without pressing on it ({' and '.join(lost)} out "
                         f"of contact at stall, object moved {disp:.1f} mm); first touches: {order}")
    return "missed", "the fingers closed to stall without touching the object"


def classify_lift(ev: LiftEvidence) -> tuple[str, str]:
    """(outcome, reason) of a lift and shake: held (carried at least half the height) or dropped."""
    if ev.lifted_mm > 0.5 * ev.lift_height_mm:
        how = "held" if all(ev.in_contact) else "carried (caged, not both fingers pressing)"
        return "held", (f"{how} through lift and shake: {ev.lifted_mm:.0f} mm up, slip {ev.slip_mm:.1f} mm in the "
                        "palm")
    when = f" at t = {ev.dropped_after_s:.2f} s into the lift" if ev.dropped_after_s is not None else ""
    return "dropped", (f"the object fell out{when}: it rose only {ev.lifted_mm:.0f} mm of {ev.lift_height_mm:.0f}, "
                       f"contacts finger_0={ev.in_contact[0]}, finger_1={ev.in_contact[1]}, slip {ev.slip_mm:.1f} mm")
