"""Trajectory: the recorded result of one physics trial (SI units, world frame, wxyz), npz save/load.

Poses are world poses of each body's URDF link frame (for the object: the frame of its mesh,
origin at the resting base centre). Everything is sampled at the replay rate (`t_s`), not at
every physics step. The outcome and reason say what happened; `metadata` says how it was run.
"""

from __future__ import annotations

import io
import json
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from studio.design import write_atomic
from studio.errors import SimulationError
from studio.jsonable import json_default
from studio.sim.outcome import OUTCOME_CLASSES

#: Physics engines that produce trajectories (pybullet is the default; see studio.sim.trial).
ENGINES: tuple[str, ...] = ("pybullet", "mujoco")
#: Outcomes a trial can report: the taxonomy (`studio.sim.outcome`), pick-and-place's end states, and
#: `marginal` (a verdict that changed with the time step, `studio.sim.verify`).
OUTCOMES = (*OUTCOME_CLASSES, "placed", "not_placed", "marginal")

_ARRAY_FIELDS = (
    "t_s", "positions_m", "wxyz", "q_rad", "tendon_force_n", "carriage_mm", "motor_speed_rad_s",
    "motor_current_a", "contact_force_n", "contact_point_m", "palm_contact_force_n", "sensor_q_rad",
    "first_contact_t_s", "first_contact_m",
)
_FORMAT_VERSION = 1


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One trial, sampled at the replay rate.

    Attributes:
        t_s: (T,) sample times.
        body_names: B names; the gripper's are the CAD link names ("palm", "finger_0_knuckle",
            "finger_0_proximal", "finger_0_distal", "finger_0_carriage", "finger_0_spool", the same
            for finger_1), then "object", then arm links ("arm_base", "arm_link1", …) if any.
        positions_m: (T, B, 3) world position of each body's URDF link frame.
        wxyz: (T, B, 4) world orientation of that frame.
        q_rad: (T, 2, 2) joint angles [finger, (proximal, distal)].
        tendon_force_n: (T, 2) tension of each finger's motor tendon.
        carriage_mm: (T, 2) travel of the tendon's far end (floating pulley or knot) from open.
        motor_speed_rad_s: (T, 2) spool speed.
        motor_current_a: (T, 2) motor current.
        contact_force_n: (T, 2, 2) summed normal force of the object on each finger link.
        contact_point_m: (T, 2, 2, 3) force-weighted mean contact point on the object (NaN: none).
        palm_contact_force_n: (T,) normal force of the object on the palm and knuckles.
        sensor_q_rad: (T, 2, 2) hall-encoder readings of the joint angles.
        first_contact_t_s: (2, 2) when each finger link first touched the object (NaN: never).
        first_contact_m: (2, 2, 3) where (world, on the object; NaN: never).
        outcome: one of OUTCOMES.
        reason: one sentence with the evidence.
        metrics: scalar results (slip_mm, displacement_mm, placement_error_mm, …).
        metadata: design dict, mechanism, object, trial, seed, time step, solver iterations, …
    """

    t_s: np.ndarray
    body_names: list[str]
    positions_m: np.ndarray
    wxyz: np.ndarray
    q_rad: np.ndarray
    tendon_force_n: np.ndarray
    carriage_mm: np.ndarray
    motor_speed_rad_s: np.ndarray
    motor_current_a: np.ndarray
    contact_force_n: np.ndarray
    contact_point_m: np.ndarray
    palm_contact_force_n: np.ndarray
    sensor_q_rad: np.ndarray
    first_contact_t_s: np.ndarray
    first_contact_m: np.ndarray
    outcome: str
    reason: str
    metrics: dict[str, float] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.outcome not in OUTCOMES:
            raise SimulationError(f"outcome {self.outcome!r} is not one of {', '.join(OUTCOMES)}")
        T, B = len(self.t_s), len(self.body_names)
        if self.positions_m.shape != (T, B, 3) or self.wxyz.shape != (T, B, 4):
            raise SimulationError(
                f"trajectory poses have shapes {self.positions_m.shape} and {self.wxyz.shape}; expected "
                f"({T}, {B}, 3) and ({T}, {B}, 4)")

    @property
    def num_samples(self) -> int:
        return len(self.t_s)

    def body_index(self, name: str) -> int:
        try:
            return self.body_names.index(name)
        except ValueError:
            raise SimulationError(f"no body {name!r} in the trajectory; bodies: {', '.join(self.body_names)}") from None

    def pose(self, name: str, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(position_m, wxyz) of a body at sample i."""
        b = self.body_index(name)
        return self.positions_m[i, b], self.wxyz[i, b]

    def summary(self) -> dict[str, Any]:
        """Outcome, reason, metrics and first contacts as plain JSON-able values."""
        links = ("proximal", "distal")
        first = {
            f"finger_{i}_{links[j]}": (
                None if not np.isfinite(self.first_contact_t_s[i, j])
                else {"t_s": float(self.first_contact_t_s[i, j]),
                      "position_m": [float(v) for v in self.first_contact_m[i, j]]})
            for i in range(2) for j in range(2)
        }
        return {"outcome": self.outcome, "reason": self.reason, "metrics": dict(self.metrics),
                "first_contact": first, "duration_s": float(self.t_s[-1]) if len(self.t_s) else 0.0,
                "trial": self.metadata.get("trial"), "mechanism": self.metadata.get("mechanism"),
                "object": self.metadata.get("object"), "seed": self.metadata.get("seed"),
                "verdict": self.metadata.get("verdict"), "verify": self.metadata.get("verify")}

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write an .npz atomically (arrays plus a JSON header)."""
        header = {"format_version": _FORMAT_VERSION, "body_names": self.body_names, "outcome": self.outcome,
                  "reason": self.reason, "metrics": self.metrics, "metadata": self.metadata}
        arrays = {name: getattr(self, name) for name in _ARRAY_FIELDS}
        buf = io.BytesIO()
        np.savez_compressed(buf, header=np.array(json.dumps(header, default=json_default)), **arrays)
        return write_atomic(path, buf.getvalue())

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Trajectory:
        p = Path(path)
        try:
            with np.load(p, allow_pickle=False) as data:
                header = json.loads(str(data["header"]))
                arrays = {name: np.array(data[name]) for name in _ARRAY_FIELDS}
        except (OSError, KeyError, ValueError) as exc:
            raise SimulationError(f"{str(p)!r} is not a trajectory file: {exc}") from None
        if header.get("format_version") != _FORMAT_VERSION:
            raise SimulationError(
                f"{str(p)!r}: trajectory format {header.get('format_version')!r} is not supported; "
                f"allowed: {_FORMAT_VERSION}")
        return cls(body_names=list(header["body_names"]), outcome=header["outcome"], reason=header["reason"],
                   metrics=dict(header["metrics"]), metadata=dict(header["metadata"]), **arrays)

    def same_as(self, other: Trajectory) -> bool:
        """Bit-identical arrays and equal outcome, reason, metrics, body names and metadata."""
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray):
                if a.shape != b.shape or a.dtype != b.dtype or a.tobytes() != b.tobytes():
                    return False
            elif a != b:
                return False
        return True
