"""The movable pulley (paper eq. 9-13): the motor tendon pulls a floating pulley whose loop wraps both joints.

The pulley halves the force into two equal branches exactly, so each joint gets r_j f / 2 and
the tendon takes up half of each pulley's arc. A held link leaves the other free to close: the
loop slides over the pulley until both links are held or at their stops (the paper's adaptive
grasp).
"""

from __future__ import annotations

from studio.mechanisms.differential import DifferentialNetwork


def free_closing_ratio_movable_pulley(r1_mm: float, r2_mm: float, k1: float, k2: float) -> float:
    """dq2/dq1 of a floating pulley in free closing: r_j f/2 = k_j dq_j  =>  (r2 k1) / (r1 k2)."""
    return (r2_mm * k1) / (r1_mm * k2)


class MovablePulley(DifferentialNetwork):
    name = "movable_pulley"
    share = 0.5

    def free_closing_ratio(self) -> float:
        k1, k2 = self.k_nmm_per_rad
        return free_closing_ratio_movable_pulley(self.r1_mm, self.r2_mm, k1, k2)
