"""Bifurcated networks: the motor tendon ends in a knot from which two branches run to the joints.

Branch 1 wraps the proximal pulley (r1); branch 2 passes over the proximal joint at r12 and wraps
the distal pulley (r2). With the paper's equal split each branch carries f / 2 (eq. 7-8). In the
simulation each branch is a stiff spring that goes slack instead of pushing, and the massless
knot settles where the motor tendon and the taut branches balance.
"""

from __future__ import annotations

import numpy as np

from studio.mechanisms.base import FingerMechanism, bifurcation_forces

#: Branch stiffness of the knot networks relative to the motor tendon (both are the same line).
BRANCH_STIFFNESS_RATIO = 2.0


class KnotNetwork(FingerMechanism):
    """Two branches from a knot; a subclass sets how stiff the first branch is."""

    uses_pass_radius = True

    def joint_torques_nmm(self, f_n: float) -> np.ndarray:
        half = bifurcation_forces(f_n, 1)[0]
        return np.array([self.r1_mm * half + self.r12_mm * half, self.r2_mm * half])

    def first_branch_stiffness_n_per_mm(self, branch_n_per_mm: float) -> float:
        """Stiffness of the proximal branch, given that of a plain branch."""
        return branch_n_per_mm

    def _tensions(self, u_mm: float, q1: float, q2: float) -> tuple[float, float, float]:
        kt = self.tendon_stiffness_n_per_mm
        r1, r2, r12 = self.r1_mm, self.r2_mm, self.r12_mm
        kb = BRANCH_STIFFNESS_RATIO * kt
        k_b1 = self.first_branch_stiffness_n_per_mm(kb)
        s1, s2 = r1 * q1, r12 * q1 + r2 * q2  # take-up of each branch
        y = knot_position(u_mm, kt, s1, s2, k_b1, kb)
        fb1 = k_b1 * max(y - s1, 0.0)
        fb2 = kb * max(y - s2, 0.0)
        f = kt * max(u_mm - y, 0.0)
        return f, r1 * fb1 + r12 * fb2, r2 * fb2


def knot_position(u: float, kt: float, s1: float, s2: float, k1: float, k2: float) -> float:
    """Position of a massless knot pulled by the motor tendon (kt) and held by two slack-able branches.

    Branch i becomes taut once the knot passes its take-up s_i; the balance
    kt (u - y) = sum k_i (y - s_i)+ is piecewise linear in y and has one solution.
    """
    (s_lo, k_lo), (s_hi, k_hi) = sorted(((s1, k1), (s2, k2)), key=lambda sk: sk[0])
    if u <= s_lo:
        return u
    y = (kt * u + k_lo * s_lo) / (kt + k_lo)
    if y <= s_hi:
        return y
    return (kt * u + k_lo * s_lo + k_hi * s_hi) / (kt + k_lo + k_hi)
