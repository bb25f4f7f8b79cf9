"""One outcome taxonomy for every trial and every engine: the verdict from engine-neutral numbers.

`classify(Evidence(...))` is the one place where a trial's outcome is decided. Its inputs are
quantities any physics engine can report (pybullet here, MuJoCo or a real test rig elsewhere):

* the squeeze of each finger at the end (summed normal force of the object on its two links, N);
* the object's displacement from its settled start, signed along the gripper's approach axis
  (the palm's +z, the direction the fingers point; positive = away from the palm), and in total;
* when the fingers lost contact with the object (seconds after the motor started; None if they
  kept it or never touched);
* for a lift trial, how high the object rose with the gripper and how far it slipped in the palm.

Outcomes (in the order they are tested):

* ``diverged``  the engine gave up (a joint far past its stop, a body leaving the world, …);
* ``missed``    no finger link ever touched the object;
* ``ejected``   pushed out of the grasp: contact lost and moved more than EJECT_DISPLACEMENT_MM,
  not toward the palm (a push toward the palm is never an ejection);
* ``dropped``   (lift) the object did not rise with the gripper;
* ``pulled_in`` moved more than PULL_IN_DISPLACEMENT_MM toward the palm and kept (still touched,
  or carried through the lift);
* ``held``      both fingers press on it at the end (through the lift and shake, for a lift);
* ``caged``     kept (enclosed, or carried through the lift) without both fingers pressing.

A trial checked at two time steps whose verdicts differ is ``marginal`` (`studio.sim.verify`).
Pick-and-place adds its own end states after the grasp (``placed``, ``not_placed``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

#: The taxonomy, in the order `classify` tests it.
OUTCOME_CLASSES: tuple[str, ...] = ("diverged", "missed", "ejected", "dropped", "pulled_in", "held", "caged")
#: A finger presses on the object above this squeeze (summed normal force on its links).
PRESS_FORCE_N = 0.05
#: A link is "in contact" above this summed normal force (the pressing threshold, by its engines' name).
CONTACT_FORCE_N = PRESS_FORCE_N
#: Contact lost and moved further than this (not toward the palm): ejected.
EJECT_DISPLACEMENT_MM = 10.0
#: Moved further than this toward the palm and kept: pulled_in.
PULL_IN_DISPLACEMENT_MM = 5.0
#: A lifted object must rise at least this fraction of the gripper's lift to count as carried.
CARRIED_LIFT_RATIO = 0.5


@dataclass(frozen=True)
class Evidence:
    """What a trial measured, in engine-neutral terms (mm, N, s).

    Attributes:
        touched: whether any finger link touched the object at any time.
        squeeze_n: (finger 0, finger 1) summed normal force of the object on each finger at the end.
        approach_displacement_mm: object displacement from its settled start to the end of
            closing, along the approach axis; positive away from the palm.
        displacement_mm: the same displacement's length.
        contact_lost_s: seconds after the motor started when the last finger contact was lost
            (None: contact kept to the end, or never made).
        lifted_mm: lift trials: how far the object rose (None: no lift).
        lift_height_mm: lift trials: how far the gripper rose.
        slip_mm: lift trials: how far the object moved in the palm frame during lift and shake.
        diverged: the engine's reason if the physics diverged (then nothing else is used).
    """

    touched: bool
    squeeze_n: tuple[float, float]
    approach_displacement_mm: float
    displacement_mm: float
    contact_lost_s: float | None = None
    lifted_mm: float | None = None
    lift_height_mm: float | None = None
    slip_mm: float | None = None
    diverged: str | None = None

    def numbers(self) -> dict[str, float | None]:
        """The deciding numbers, JSON-ready (None where not measured)."""
        return {"squeeze_n_finger_0": _num(self.squeeze_n[0]), "squeeze_n_finger_1": _num(self.squeeze_n[1]),
                "approach_displacement_mm": _num(self.approach_displacement_mm),
                "displacement_mm": _num(self.displacement_mm), "contact_lost_s": _num(self.contact_lost_s),
                "lifted_mm": _num(self.lifted_mm), "slip_mm": _num(self.slip_mm)}


@dataclass(frozen=True)
class Verdict:
    """An outcome, the sentence that says why, and the numbers that decided it."""

    outcome: str
    reason: str
    numbers: dict[str, float | None]

    def to_dict(self) -> dict[str, Any]:
        return {"outcome": self.outcome, "reason": self.reason, "numbers": dict(self.numbers)}


def fingers_pressing(contact_force_n: Any) -> tuple[bool, bool]:
    """Whether each finger presses on the object, from the (2, 2) normal force per finger link."""
    f0 = float(sum(contact_force_n[0]))
    f1 = float(sum(contact_force_n[1]))
    return f0 > PRESS_FORCE_N, f1 > PRESS_FORCE_N


def _num(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(float(x)) else round(float(x), 4)


def classify(ev: Evidence) -> Verdict:
    """The outcome of a trial from its evidence (see the module docstring for the rules)."""
    n = ev.numbers()
    if ev.diverged is not None:
        return Verdict("diverged", f"the physics diverged: {ev.diverged}", n)
    if not ev.touched:
        return Verdict("missed", "the fingers closed to stall without touching the object", n)
    pressing = [s > PRESS_FORCE_N for s in ev.squeeze_n]
    away, moved = ev.approach_displacement_mm, ev.displacement_mm
    squeeze = f"squeeze {ev.squeeze_n[0]:.2f} / {ev.squeeze_n[1]:.2f} N"
    shift = f"moved {moved:.1f} mm ({away:+.1f} mm along the approach, + away from the palm)"
    toward_palm = away < -PULL_IN_DISPLACEMENT_MM
    if ev.contact_lost_s is not None and not any(pressing) and moved > EJECT_DISPLACEMENT_MM and not toward_palm:
        return Verdict("ejected", f"pushed out of the grasp: contact lost at {ev.contact_lost_s:.2f} s, {shift}", n)
    lifting = ev.lift_height_mm is not None
    if lifting:
        lifted = ev.lifted_mm if ev.lifted_mm is not None else 0.0
        assert ev.lift_height_mm is not None
        if lifted < CARRIED_LIFT_RATIO * ev.lift_height_mm:
            when = f", contact lost at {ev.contact_lost_s:.2f} s" if ev.contact_lost_s is not None else ""
            return Verdict("dropped", f"the object rose only {lifted:.0f} of {ev.lift_height_mm:.0f} mm{when}; "
                                      f"{squeeze} at the end", n)
        carried = f"carried {lifted:.0f} mm up through lift and shake (slip {ev.slip_mm or 0.0:.1f} mm), "
    else:
        carried = ""
    kept = lifting or any(pressing) or ev.contact_lost_s is None
    if toward_palm and kept:
        return Verdict("pulled_in", f"{carried}drawn toward the palm: {shift}; {squeeze}", n)
    if all(pressing):
        return Verdict("held", f"{carried}both fingers press at the end ({squeeze}); {shift}", n)
    loose = " and ".join(f"finger_{i}" for i in range(2) if not pressing[i])
    return Verdict("caged", f"{carried}enclosed without both fingers pressing ({loose} not pressing; {squeeze}); "
                            f"{shift}", n)
