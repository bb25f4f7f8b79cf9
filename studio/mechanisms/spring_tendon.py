"""The spring-tendon network (paper eq. 5-8): a linear spring in the proximal branch.

The inextensible second branch sets the travel (eq. 3); the spring lets the proximal lag, so a
held proximal leaves the distal closing (and a held distal lets the proximal take up the spring).
"""

from __future__ import annotations

import math

from studio.mechanisms.base import ClosingState
from studio.mechanisms.knot import KnotNetwork


class SpringTendon(KnotNetwork):
    name = "spring_tendon"

    def _travel(self, q1: float, q2: float) -> float:
        return self.r12_mm * q1 + self.r2_mm * q2

    def first_branch_stiffness_n_per_mm(self, branch_n_per_mm: float) -> float:
        """The branch line in series with the spring."""
        return 1.0 / (1.0 / branch_n_per_mm + 1.0 / self.spring_tendon_n_per_mm)

    def _close(self, u: float, blocked: tuple[bool, bool], q_blocked: tuple[float, float]) -> ClosingState:
        r1, r2, r12, ks = self.r1_mm, self.r2_mm, self.r12_mm, self.spring_tendon_n_per_mm
        k2 = self.k_nmm_per_rad[1]
        p2 = self.preload_rad[1]
        qmax1, qmax2 = self.range_rad  # θ: flexion from the open stops
        qmin1, qmin2 = 0.0, 0.0
        stalled = False
        if blocked[1]:
            q2 = q_blocked[1]
            if blocked[0] or r12 <= 0:
                q1 = q_blocked[0] if blocked[0] else self._q1_free(u)
                return ClosingState(u, (float(q1), float(q2)), math.inf, (False, False), True)
            q1 = min(max((u - r2 * q2) / r12, qmin1), qmax1)
        elif blocked[0]:
            q1 = q_blocked[0]
            q2 = (u - r12 * q1) / r2
            if q2 > qmax2:
                q2, stalled = qmax2, True
        else:
            q1 = self._q1_free(u)
            q2 = (u - r12 * q1) / r2
            if q2 > qmax2:
                q2, stalled = qmax2, True
                u = r12 * q1 + r2 * q2
        q2 = max(q2, qmin2)
        f2 = k2 * (q2 + p2) / r2
        f1 = ks * max(u - r1 * q1, 0.0)
        return ClosingState(u, (float(q1), float(q2)), float(f1 + f2),
                            (bool(q1 >= qmax1 - 1e-12), bool(q2 >= qmax2 - 1e-12)), stalled)

    def _q1_free(self, u: float) -> float:
        """Proximal angle with both links free at travel u."""
        r1, r2, r12, ks = self.r1_mm, self.r2_mm, self.r12_mm, self.spring_tendon_n_per_mm
        k1, k2 = self.k_nmm_per_rad
        p1, p2 = self.preload_rad
        # joint 1: r1 ks (u - r1 q1) + r12 f2 = k1 (q1 + p1), f2 = k2 (q2 + p2) / r2, q2 = (u - r12 q1)/r2
        num = r1 * ks * u + r12 * k2 * (u / r2 + p2) / r2 - k1 * p1
        den = r1 * r1 * ks + k1 + r12 * r12 * k2 / (r2 * r2)
        return float(min(max(num / den, 0.0), self.range_rad[0]))
