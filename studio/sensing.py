"""Grasp-state estimator: what the joint hall encoders, the motor current and the spool angle say.

Runs online, one tick at a time, as a gripper's firmware would: a small state machine per link
and per finger, every threshold a named field of `EstimatorParams` (built from the design: the
encoder's resolution, noise and rate; the mechanism's pulleys, springs and stops; the motor's
current law; the planar kinematics). Per tick it reads only what the real gripper has: the four
joint encoder readings [rad] (finger, (proximal, distal)), each motor's current [A] and spool
angle [rad]. It decides, per link, when it stopped and whether it touches the object; at the end
of closing (the motors at their current limit) the object's width and position in the closing
plane [mm, the gripper frame's x-z plane of `studio.planar`]; and the outcome (`OUTCOMES`).
Pure numpy: it never sees the simulator's contacts.
"""

from __future__ import annotations

import json
import math
from collections import deque
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from studio.design import GripperDesign
from studio.errors import StudioError
from studio.finger import FingerGeometry, geometries_interfere
from studio.mechanism import FingerMechanism, MotorModel
from studio.sensors import HallEncoder

#: What the estimator can say about a grasp.
OUTCOMES = ("held", "empty", "ejected", "slipped")
LINKS = ("proximal", "distal")

#: The firmware's loop period; the simulator records its trajectories at this period too.
ESTIMATOR_TICK_S = 0.01
#: A link is still when its readings over the last window span no more than the still band. The
#: window covers at least this many encoder periods: a slow encoder repeats its last reading
#: between samples, and a moving link must not look still in between.
STILL_WINDOW_S = 0.05
STILL_WINDOW_SENSOR_PERIODS = 3
#: The band is wide enough that noise alone rarely breaks it: the range of ~6 Gaussian readings
#: exceeds 6 sigma about once in 10^4 windows; two counts cover the quantisation.
STILL_BAND_NOISE_RATIO = 6.0
STILL_BAND_LSB = 2.0
#: ... but never tighter than this: a link pressed on a soft or settling object still creeps (with a
#: noiseless 16-bit encoder a 2-count band missed 10 % of the contacts on the library).
STILL_BAND_MIN_DEG = 0.5
#: A link within this of its open stop is "at the open stop" (pushed back, not touching there).
OPEN_BAND_DEG = 2.0
#: A link within this of its flexion stop rests on the stop, not on the object.
UPPER_BAND_DEG = 2.0
#: A touching link that closes this much past where it touched has lost the object.
RELEASE_DEG = 5.0
RELEASE_NOISE_RATIO = 10.0
#: A still link is pressed when the tendon pulls harder than its spring alone would need to hold
#: it there, by this share of the maximum tendon force (covers damping and rotor inertia).
PRESS_MARGIN_RATIO = 0.1
#: Closing has ended when both motors draw this share of the limit current for the stall window.
STALL_CURRENT_RATIO = 0.9
STALL_WINDOW_S = 0.05
#: While holding, the grasp slips when both motors' current falls below this share of the limit for
#: the confirm time (both tendons went slack), or both spools wind on by the slip travel.
SLIP_CURRENT_RATIO = 0.5
SLIP_CONFIRM_S = 0.02
SLIP_TRAVEL_MM = 1.0
#: The fingers touch each other (not the object) when their links come closer than this gap: the
#: planar rectangles grown by it (sides and fingertip) overlap. The printed links are rounded where
#: the rectangles are not, so the real fingers meet a little before or after the rectangles do.
FINGER_TOUCH_GAP_MM = 2.0
#: Where along a touching link the contact is assumed: the encoders cannot say, and the middle
#: bounds the error by half a link.
CONTACT_ALONG_LINK_RATIO = 0.5


class SensingError(StudioError, ValueError):
    """Estimator input or parameters are invalid (names the quantity, the value and what is allowed)."""


@dataclass(frozen=True)
class EstimatorParams:
    """Every threshold and constant of the estimator (SI-like units in each name)."""

    tick_s: float
    still_window_s: float
    still_band_rad: float
    open_band_rad: float
    open_stop_rad: tuple[float, float]
    upper_stop_rad: tuple[float, float]
    release_rad: float
    tendon_torque_nmm_per_n: tuple[float, float]
    spring_nmm_per_rad: tuple[float, float]
    spring_preload_rad: tuple[float, float]
    tendon_n_per_a: float
    press_margin_n: float
    limit_current_a: float
    stall_current_ratio: float
    stall_window_s: float
    slip_current_ratio: float
    slip_confirm_s: float
    slip_travel_mm: float
    spool_radius_mm: float
    finger_touch_gap_mm: float
    contact_along_link_ratio: float
    fingers: tuple[FingerGeometry, FingerGeometry]
    mechanism: str = ""

    @classmethod
    def from_design(cls, design: GripperDesign, mechanism: str | None = None,
                    tick_s: float = ESTIMATOR_TICK_S) -> EstimatorParams:
        """The estimator for a design's sensors, mechanism, motor and geometry."""
        if not (tick_s > 0 and math.isfinite(tick_s)):
            raise SensingError(f"tick_s={tick_s!r} is not allowed; allowed: a positive number of seconds")
        enc = HallEncoder.from_design(design)
        mech = FingerMechanism.from_design(design, mechanism)
        motor = MotorModel.from_design(design)
        tau_stall = motor.stall_torque_nmm
        n_per_a = tau_stall / (motor.current_a(tau_stall) * motor.spool_radius_mm)
        noise = enc.noise_rad
        return cls(
            tick_s=float(tick_s),
            still_window_s=max(STILL_WINDOW_S, STILL_WINDOW_SENSOR_PERIODS / enc.rate_hz),
            still_band_rad=max(math.radians(STILL_BAND_MIN_DEG),
                               STILL_BAND_NOISE_RATIO * noise + STILL_BAND_LSB * enc.lsb_rad),
            open_band_rad=max(math.radians(OPEN_BAND_DEG), 5 * noise + 2 * enc.lsb_rad),
            open_stop_rad=mech.q_open_rad,
            upper_stop_rad=tuple(q - math.radians(UPPER_BAND_DEG) for q in mech.q_max_rad),  # type: ignore[arg-type]
            release_rad=max(math.radians(RELEASE_DEG), RELEASE_NOISE_RATIO * noise + 2 * enc.lsb_rad),
            tendon_torque_nmm_per_n=tuple(float(v) for v in mech.joint_torques_nmm(1.0)),  # type: ignore[arg-type]
            spring_nmm_per_rad=mech.k_nmm_per_rad, spring_preload_rad=mech.preload_rad,
            tendon_n_per_a=float(n_per_a),
            press_margin_n=PRESS_MARGIN_RATIO * motor.max_force_n,
            limit_current_a=motor.current_a(motor.max_force_n * motor.spool_radius_mm),
            stall_current_ratio=STALL_CURRENT_RATIO, stall_window_s=STALL_WINDOW_S,
            slip_current_ratio=SLIP_CURRENT_RATIO, slip_confirm_s=SLIP_CONFIRM_S, slip_travel_mm=SLIP_TRAVEL_MM,
            spool_radius_mm=motor.spool_radius_mm,
            finger_touch_gap_mm=FINGER_TOUCH_GAP_MM,
            contact_along_link_ratio=CONTACT_ALONG_LINK_RATIO,
            fingers=(FingerGeometry.from_design(design, 0), FingerGeometry.from_design(design, 1)),
            mechanism=mech.name,
        )

    def window_ticks(self, window_s: float) -> int:
        """Readings in a window of `window_s` (both ends included)."""
        return max(2, int(round(window_s / self.tick_s)) + 1)

    def free_tension_n(self, joint: int, q_rad: float) -> float:
        """Tendon force that holds a free joint at `q_rad` against its spring alone [N] (the spring
        has its preload at the open stop)."""
        k, p = self.spring_nmm_per_rad[joint], self.spring_preload_rad[joint]
        return k * (q_rad - self.open_stop_rad[joint] + p) / self.tendon_torque_nmm_per_n[joint]

    def at_open_stop(self, joint: int, q_rad: float) -> bool:
        """Whether a joint reading is within the open band of its open stop."""
        return q_rad <= self.open_stop_rad[joint] + self.open_band_rad

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able values (the firmware file's content)."""
        return asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2) + "\n"


@dataclass(frozen=True, eq=False)
class GripperSignals:
    """What the gripper's own sensors read, one row per estimator tick.

    Attributes:
        t_s: (T,) tick times.
        encoder_q_rad: (T, 2, 2) joint encoder readings [finger, (proximal, distal)].
        motor_current_a: (T, 2) motor current per finger.
        spool_angle_rad: (T, 2) spool angle per finger (0 = tendon unwound).
    """

    t_s: np.ndarray
    encoder_q_rad: np.ndarray
    motor_current_a: np.ndarray
    spool_angle_rad: np.ndarray

    def __post_init__(self) -> None:
        T = len(self.t_s)
        shapes = {"encoder_q_rad": (T, 2, 2), "motor_current_a": (T, 2), "spool_angle_rad": (T, 2)}
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise SensingError(f"{name} has shape {np.shape(getattr(self, name))}; allowed: {shape} "
                                   f"(one row per time in t_s)")


@dataclass
class _Link:
    """One link's state machine: idle (never moved) → moving ⇄ stopped | contact."""

    buffer: deque[float]
    phase: str = "idle"
    stopped_t_s: float = math.nan
    contact_t_s: float = math.nan
    contact_q_rad: float = math.nan
    ever_contact: bool = False


@dataclass(frozen=True, eq=False)
class GraspEstimate:
    """The estimator's verdict on one grasp (times in s, lengths in mm, closing-plane frame)."""

    outcome: str
    reason: str
    grasp_t_s: float
    slip_t_s: float
    stopped_t_s: np.ndarray  # (2, 2) when each link last came to rest (NaN: never moved and rested)
    contact_t_s: np.ndarray  # (2, 2) when its contact at the end of closing was detected (NaN: none)
    contact_at_grasp: np.ndarray  # (2, 2) bool
    width_mm: float
    position_mm: tuple[float, float]

    def to_dict(self) -> dict[str, Any]:
        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        links = {f"finger_{i}_{LINKS[j]}": {"stopped_t_s": num(self.stopped_t_s[i, j]),
                                            "contact": bool(self.contact_at_grasp[i, j]),
                                            "contact_t_s": num(self.contact_t_s[i, j])}
                 for i in range(2) for j in range(2)}
        return {"outcome": self.outcome, "reason": self.reason, "grasp_t_s": num(self.grasp_t_s),
                "slip_t_s": num(self.slip_t_s), "width_mm": num(self.width_mm),
                "position_mm": [num(v) for v in self.position_mm], "links": links}


class GraspEstimator:
    """The online estimator: feed `step()` one tick of readings, read `contacts` and `estimate()`."""

    def __init__(self, params: EstimatorParams) -> None:
        self.p = params
        n = params.window_ticks(params.still_window_s)
        self.links = [[_Link(deque(maxlen=n)) for _ in range(2)] for _ in range(2)]
        self.phase = "closing"  # → "holding" once both motors sit at the current limit
        self._stall_ticks = 0
        self._stall_need = params.window_ticks(params.stall_window_s)
        self._slip_ticks = [0, 0]
        self._lost_ticks = 0
        self._slip_need = max(1, int(round(params.slip_confirm_s / params.tick_s)))
        self.t_s = math.nan
        self.q_rad = np.zeros((2, 2))
        self.grasp: dict[str, Any] | None = None
        self._touching: bool | None = None
        self.slip: tuple[float, str] | None = None

    @property
    def contacts(self) -> np.ndarray:
        """(2, 2) bool: which links the estimator believes touch the object now."""
        return np.array([[lk.phase == "contact" for lk in row] for row in self.links])

    def step(self, t_s: float, q_rad: np.ndarray, current_a: np.ndarray, spool_rad: np.ndarray) -> None:
        """Advance one tick with the latest readings (q (2, 2) rad, current (2,) A, spool (2,) rad)."""
        self.t_s = float(t_s)
        self.q_rad = np.asarray(q_rad, dtype=float).reshape(2, 2)
        current = np.asarray(current_a, dtype=float).reshape(2)
        spool = np.asarray(spool_rad, dtype=float).reshape(2)
        self._touching = None
        for i in range(2):
            tension_n = float(current[i]) * self.p.tendon_n_per_a
            for j in range(2):
                self._step_link(i, j, float(self.q_rad[i, j]), tension_n)
        if self.phase == "closing":
            self._check_stall(current, spool)
        elif self.grasp is not None and self.grasp["grasped"] and self.slip is None:
            self._check_slip(current, spool)

    # ---------------------------------------------------------------- per link

    def _step_link(self, i: int, j: int, q: float, tension_n: float) -> None:
        p, lk = self.p, self.links[i][j]
        lk.buffer.append(q)
        still = len(lk.buffer) == lk.buffer.maxlen and max(lk.buffer) - min(lk.buffer) <= p.still_band_rad
        if lk.phase == "contact":
            pushed_back = j == 0 and p.at_open_stop(0, q)  # a proximal back on its stop touches nothing
            if pushed_back or self._on_flexion_stop(i, j, q, tension_n):
                lk.phase = "moving"
                return
            if still:
                lk.contact_q_rad = float(np.mean(lk.buffer))  # at rest again: the object is here now
                return
            # closed on past the object and the tendon no longer loads it: the object is gone (a
            # link that closes on while still loaded follows an object rolling in the grasp)
            released = q - lk.contact_q_rad > p.release_rad and not self._pressed(j, q, tension_n)
            if released or self._fingers_touch():
                lk.phase = "moving"
            else:
                lk.contact_q_rad = min(lk.contact_q_rad, q)  # pushed open: still touching
            return
        if len(lk.buffer) < (lk.buffer.maxlen or 0):
            return
        if not still:
            lk.phase = "moving"
            return
        if lk.phase == "moving":
            lk.stopped_t_s = self.t_s - p.still_window_s
        q_rest = float(np.mean(lk.buffer))
        away_from_open = j == 1 or not p.at_open_stop(0, q_rest)  # a proximal at its stop is pushed back
        if (self._pressed(j, q_rest, tension_n) and away_from_open
                and not self._on_flexion_stop(i, j, q_rest, tension_n) and not self._fingers_touch()):
            lk.phase, lk.contact_t_s, lk.contact_q_rad, lk.ever_contact = "contact", self.t_s, q_rest, True
        elif lk.phase != "idle":
            lk.phase = "stopped"

    def _pressed(self, j: int, q: float, tension_n: float) -> bool:
        return tension_n > self.p.free_tension_n(j, q) + self.p.press_margin_n

    def _on_flexion_stop(self, i: int, j: int, q: float, tension_n: float) -> bool:
        """Whether a link rests on its flexion stop rather than on the object. A distal there may be
        pressed on the object all the same: then its proximal stays on the open stop although the
        tendon pulls it harder than its spring needs (the object pushes the finger open; an empty
        finger's proximal closes on once its distal is on the stop)."""
        if q < self.p.upper_stop_rad[j]:
            return False
        q1 = float(self.q_rad[i, 0])
        return not (j == 1 and self.p.at_open_stop(0, q1) and self._pressed(0, q1, tension_n))

    def _fingers_touch(self) -> bool:
        """Whether the fingers meet each other at this tick's readings (computed once, on demand)."""
        if self._touching is None:
            gap = self.p.finger_touch_gap_mm
            grown = [replace(g, thickness_mm=g.thickness_mm + 2 * gap, distal_mm=g.distal_mm + gap)
                     for g in self.p.fingers]
            self._touching = geometries_interfere(grown[0], grown[1], self.q_rad)
        return self._touching

    # ---------------------------------------------------------------- per finger

    def _check_stall(self, current: np.ndarray, spool: np.ndarray) -> None:
        at_limit = bool(np.all(current >= self.p.stall_current_ratio * self.p.limit_current_a))
        self._stall_ticks = self._stall_ticks + 1 if at_limit else 0
        if self._stall_ticks >= self._stall_need:
            self.phase = "holding"
            self.grasp = self._decide(spool)

    def _decide(self, spool: np.ndarray) -> dict[str, Any]:
        contacts = self.contacts
        per_finger = contacts.any(axis=1)
        grasped = bool(per_finger.all())
        width, pos = self._width_and_position(contacts) if grasped else (math.nan, (math.nan, math.nan))
        return {"t_s": self.t_s, "contacts": contacts, "grasped": grasped, "spool_rad": spool.copy(),
                "contact_t_s": np.array([[lk.contact_t_s if lk.phase == "contact" else math.nan for lk in row]
                                         for row in self.links]),
                "stopped_t_s": np.array([[lk.stopped_t_s for lk in row] for row in self.links]),
                "width_mm": width, "position_mm": pos}

    def _width_and_position(self, contacts: np.ndarray) -> tuple[float, tuple[float, float]]:
        """Contact points on the inner faces of the touching links, from the planar kinematics."""
        q = np.array([[float(np.mean(lk.buffer)) for lk in row] for row in self.links])
        return width_and_position(contact_points_mm(self.p, q), contacts)

    def _check_slip(self, current: np.ndarray, spool: np.ndarray) -> None:
        """A grasp slips when both tendons go slack together, when both spools wind on (the aperture
        closes on nothing), or when no link touches any more. One finger winding on alone is the object
        rolling sideways in the grasp, not a slip: the finger that winds on draws less current while it
        turns (a ball rolling between the distals dips one motor to ~55 % of the limit while the other
        stays at it), but an object that leaves the grasp unloads both fingers at once."""
        assert self.grasp is not None
        p = self.p
        low = current < p.slip_current_ratio * p.limit_current_a
        self._slip_ticks = [n + 1 if lo else 0 for n, lo in zip(self._slip_ticks, low, strict=True)]
        wound_mm = (spool - self.grasp["spool_rad"]) * p.spool_radius_mm
        self._lost_ticks = self._lost_ticks + 1 if not self.contacts.any() else 0
        why = None
        if min(self._slip_ticks) >= self._slip_need:
            why = f"both motors' current fell below {p.slip_current_ratio:.0%} of the limit"
        if why is None and bool(np.all(wound_mm > p.slip_travel_mm)):
            why = f"both spools wound on ({wound_mm[0]:.1f} / {wound_mm[1]:.1f} mm)"
        if why is None and self._lost_ticks >= self._slip_need:
            why = "no link touches the object any more"
        if why is not None:
            self.slip = (self.t_s, why)

    # ---------------------------------------------------------------- verdict

    def estimate(self) -> GraspEstimate:
        """The verdict so far (at the end of a trace: the trial's outcome as the gripper sees it)."""
        g = self.grasp if self.grasp is not None else self._decide(np.zeros(2))
        ever = any(lk.ever_contact for row in self.links for lk in row)
        names = [f"finger_{i}_{LINKS[j]}" for i in range(2) for j in range(2) if g["contacts"][i, j]]
        when = "at the end of closing" if self.grasp is not None else "when the trace ended (no stall seen)"
        if g["grasped"] and self.slip is not None:
            outcome, reason = "slipped", f"grasped ({', '.join(names)}), then at {self.slip[0]:.2f} s {self.slip[1]}"
        elif g["grasped"]:
            outcome, reason = "held", f"both fingers stopped on the object {when}: {', '.join(names)}"
        elif ever:
            outcome = "ejected"
            reason = (f"links stopped on the object during closing, but {when} "
                      f"{'only ' + ', '.join(names) if names else 'none'} touched it")
        else:
            outcome, reason = "empty", f"no link stopped on an object before the motors stalled ({when})"
        return GraspEstimate(outcome, reason, float(g["t_s"]) if self.grasp is not None else math.nan,
                             self.slip[0] if self.slip is not None else math.nan,
                             g["stopped_t_s"], g["contact_t_s"], g["contacts"], g["width_mm"], g["position_mm"])


def contact_points_mm(params: EstimatorParams, q_rad: np.ndarray) -> np.ndarray:
    """(2, 2, 2) where the estimator puts each link's contact at joint readings q (2, 2): on the link's
    inner face at `contact_along_link_ratio` of its length, closing-plane (x, z) in mm."""
    out = np.zeros((2, 2, 2))
    for i in range(2):
        geom = params.fingers[i]
        frames = geom.link_frames(np.asarray(q_rad, dtype=float)[i])
        for j in range(2):
            start, d, n, length = frames[j]
            out[i, j] = start + params.contact_along_link_ratio * length * d + 0.5 * geom.thickness_mm * n
    return out


def width_and_position(points_mm: np.ndarray, contacts: np.ndarray) -> tuple[float, tuple[float, float]]:
    """Lateral distance [mm] of the two fingers' mean contact points (2, 2, 2) over the touching links
    (2, 2) and their midpoint (x, z); NaN unless both fingers touch."""
    if not np.asarray(contacts).any(axis=1).all():
        return math.nan, (math.nan, math.nan)
    pts = [points_mm[i][np.asarray(contacts[i], dtype=bool)].mean(axis=0) for i in range(2)]
    mid = 0.5 * (pts[0] + pts[1])
    return float(pts[1][0] - pts[0][0]), (float(mid[0]), float(mid[1]))


@dataclass(frozen=True, eq=False)
class EstimatorRun:
    """A whole trace through the estimator: the verdict and the per-tick contact beliefs (T, 2, 2)."""

    estimate: GraspEstimate
    contacts: np.ndarray
    params: EstimatorParams = field(repr=False)


def run_estimator(params: EstimatorParams, signals: GripperSignals) -> EstimatorRun:
    """Feed every tick of `signals` to a fresh estimator; raises SensingError on a wrong tick period."""
    t = np.asarray(signals.t_s, dtype=float)
    if len(t) > 1:
        period = float(np.median(np.diff(t)))
        if abs(period - params.tick_s) > 1e-3 * params.tick_s + 1e-9:
            raise SensingError(f"signals are sampled every {period:g} s but the estimator ticks every "
                               f"{params.tick_s:g} s; allowed: signals at the estimator's tick")
    est = GraspEstimator(params)
    beliefs = np.zeros((len(t), 2, 2), dtype=bool)
    for k in range(len(t)):
        est.step(t[k], signals.encoder_q_rad[k], signals.motor_current_a[k], signals.spool_angle_rad[k])
        beliefs[k] = est.contacts
    return EstimatorRun(est.estimate(), beliefs, params)
