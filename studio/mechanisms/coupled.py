"""The coupled network (paper eq. 1-4): two non-stretchable branches fix dq2/dq1.

dq_{j+1}/dq_j = (r_j¹ - r_j²) / r_{j+1}¹ (eq. 4). Because neither branch stretches, one held link
stops both (paper §II after eq. 4): the coupled finger cannot wrap an object.
"""

from __future__ import annotations

import math

import numpy as np

from studio.mechanisms.base import ClosingState, flags
from studio.mechanisms.knot import KnotNetwork


def coupled_ratio(r1_mm: float, r12_mm: float, r2_mm: float) -> float:
    """Paper eq. 4: dq_{j+1}/dq_j = (r_j¹ - r_j²) / r_{j+1}¹ for a non-stretchable bifurcated tendon."""
    return (r1_mm - r12_mm) / r2_mm


class Coupled(KnotNetwork):
    name = "coupled"

    def _travel(self, q1: float, q2: float) -> float:
        return max(self.r1_mm * q1, self.r12_mm * q1 + self.r2_mm * q2)

    def free_closing_ratio(self) -> float:
        return coupled_ratio(self.r1_mm, self.r12_mm, self.r2_mm)

    def full_closing_travel_mm(self) -> float:
        ratio = coupled_ratio(self.r1_mm, self.r12_mm, self.r2_mm)
        q1_end = min(self.range_rad[0], self.range_rad[1] / ratio if ratio > 0 else math.inf)
        return self.r1_mm * q1_end

    def _close(self, u: float, blocked: tuple[bool, bool], q_blocked: tuple[float, float]) -> ClosingState:
        ratio = coupled_ratio(self.r1_mm, self.r12_mm, self.r2_mm)
        qmax = np.array(self.range_rad)  # θ: flexion from the open stops
        if any(blocked):
            # a non-stretchable network: one blocked link stops both
            i = 0 if blocked[0] else 1
            q1 = q_blocked[0] if i == 0 else q_blocked[1] / ratio
            q = np.array([q1, ratio * q1])
            return ClosingState(u, (float(q[0]), float(q[1])), math.inf, (False, False), True)
        u_end = self.full_closing_travel_mm()
        stalled = u > u_end + 1e-12
        q1 = min(u, u_end) / self.r1_mm
        q = np.array([q1, ratio * q1])
        k = np.array(self.k_nmm_per_rad)
        tau_spring = k * (q + np.array(self.preload_rad))
        f2 = tau_spring[1] / self.r2_mm
        f1 = max((tau_spring[0] - self.r12_mm * f2) / self.r1_mm, 0.0)
        return ClosingState(u, (float(q[0]), float(q[1])), float(f1 + f2),
                            flags(q >= qmax - 1e-12), stalled)
