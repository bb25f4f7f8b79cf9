"""Networks whose single tendon takes up a fixed share of each pulley's travel (no knot).

The movable pulley (the motor tendon pulls a floating pulley, each half of the loop wraps one
joint: share 1/2, paper eq. 9-13) and the sequential single line (the tendon runs over both
pulleys: share 1). Tendon force f gives joint torques share·r_j·f; a held link keeps its angle
and the other keeps closing, since the line slides over the held pulley.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from studio.mechanisms.base import ClosingState, FingerMechanism, flags


class DifferentialNetwork(FingerMechanism):
    """A single tendon taking up `share` of each pulley's arc."""

    share: ClassVar[float]

    def joint_torques_nmm(self, f_n: float) -> np.ndarray:
        return np.array([self.share * self.r1_mm * f_n, self.share * self.r2_mm * f_n])

    def _travel(self, t1: float, t2: float) -> float:
        return self.share * (self.r1_mm * t1 + self.r2_mm * t2)

    def _tensions(self, u_mm: float, q1: float, q2: float) -> tuple[float, float, float]:
        c = self.share
        f = self.tendon_stiffness_n_per_mm * max(u_mm - c * (self.r1_mm * q1 + self.r2_mm * q2), 0.0)
        return f, c * self.r1_mm * f, c * self.r2_mm * f

    def _close(self, u: float, blocked: tuple[bool, bool], q_blocked: tuple[float, float]) -> ClosingState:
        c = self.share
        r = np.array([self.r1_mm, self.r2_mm])
        k = np.array(self.k_nmm_per_rad)
        p = np.array(self.preload_rad)
        qmin = np.zeros(2)  # θ: flexion from the open stops
        qmax = np.array(self.range_rad)
        fixed = np.array(blocked, dtype=bool)
        qb = np.clip(np.array(q_blocked, dtype=float), qmin, qmax)

        def angles(f: float) -> np.ndarray:
            q = np.clip((c * r * f - k * p) / k, qmin, qmax)
            return np.where(fixed, qb, q)

        def travel(f: float) -> float:
            return float(c * np.dot(r, angles(f)))

        # breakpoints of the piecewise-linear travel(f): where a free joint leaves its open stop or
        # meets its closed stop
        bps = sorted({0.0, *(k * (qmin + p) / (c * r)), *(k * (qmax + p) / (c * r))})
        if fixed.all() or u > travel(bps[-1]) + 1e-12:
            f_top = bps[-1]
            q = angles(f_top)
            free_moving = (~fixed) & (q < qmax - 1e-12)
            stalled = bool(fixed.all() or not free_moving.any())
            return ClosingState(u, (float(q[0]), float(q[1])), f_top if not fixed.all() else math.inf,
                                flags(q >= qmax - 1e-12), stalled)
        if u <= travel(0.0):
            q = angles(0.0)
            return ClosingState(u, (float(q[0]), float(q[1])), 0.0, flags(q >= qmax), False)
        lo = 0.0
        for hi in bps[1:]:
            t_lo, t_hi = travel(lo), travel(hi)
            if t_hi >= u:
                f = lo if t_hi - t_lo < 1e-15 else lo + (u - t_lo) * (hi - lo) / (t_hi - t_lo)
                q = angles(f)
                return ClosingState(u, (float(q[0]), float(q[1])), float(f),
                                    flags(q >= qmax - 1e-12), False)
            lo = hi
        raise AssertionError("unreachable: travel beyond the last breakpoint was handled above")
