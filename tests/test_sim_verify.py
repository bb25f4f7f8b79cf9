"""Verdicts checked against the step: differing outcomes at half the time step are marginal, and counted."""

from __future__ import annotations

import numpy as np

from studio.sim.compare import Comparison
from studio.sim.trajectory import Trajectory
from studio.sim.verify import REFINE_FACTOR, combine, verified


def _traj(outcome: str, dt: float, its: int) -> Trajectory:
    T, B = 2, 1
    z = np.zeros
    return Trajectory(
        t_s=np.array([0.0, 0.01]), body_names=["palm"], positions_m=z((T, B, 3)),
        wxyz=np.tile([1.0, 0, 0, 0], (T, B, 1)),
        q_rad=z((T, 2, 2)), tendon_force_n=z((T, 2)), carriage_mm=z((T, 2)), motor_speed_rad_s=z((T, 2)),
        motor_current_a=z((T, 2)), contact_force_n=z((T, 2, 2)), contact_point_m=z((T, 2, 2, 3)),
        palm_contact_force_n=z(T), sensor_q_rad=z((T, 2, 2)), first_contact_t_s=z((2, 2)),
        first_contact_m=z((2, 2, 3)), outcome=outcome, reason=f"{outcome} because", metadata={
            "time_step_s": dt, "solver_iterations": its,
            "verdict": {"outcome": outcome, "reason": "", "numbers": {"squeeze_n_finger_0": 1.0}}})


def test_differing_outcomes_at_half_the_step_are_marginal_with_both_results():
    seen: list[tuple[float, int]] = []

    def run(dt: float, its: int) -> Trajectory:
        seen.append((dt, its))
        return _traj("held" if dt >= 1e-3 else "ejected", dt, its)

    out = verified(run, 1e-3, 50)
    assert seen == [(1e-3, 50), (1e-3 / REFINE_FACTOR, 50 * REFINE_FACTOR)]
    assert out.outcome == "marginal"
    assert out.metadata["verify"]["outcomes"] == ["held", "ejected"]
    assert "held at dt 1 ms / 50 iterations" in out.reason and "ejected at dt 0.5 ms / 100" in out.reason


def test_agreeing_outcomes_stand_and_record_the_check():
    out = combine(_traj("caged", 1e-3, 50), _traj("caged", 5e-4, 100))
    assert out.outcome == "caged" and out.metadata["verify"]["agree"] is True


def test_the_comparison_counts_every_class_and_the_marginal_verdicts():
    rows = [{"object": "a", "mass_g": 1.0, "mechanism": "m", "seed": 0, "outcome": o, "verify_outcomes": v}
            for o, v in (("held", "held / held"), ("marginal", "held / ejected"), ("caged", "caged / caged"))]
    c = Comparison(rows, ["a"], ["m"], "lift", verify=True)
    counts = c.counts()["m"]
    assert list(counts)[:7] == ["diverged", "missed", "ejected", "dropped", "pulled_in", "held", "caged"]
    assert counts["held"] == 1 and counts["caged"] == 1 and counts["marginal"] == 1 and counts["ejected"] == 0
    assert c.marginal_count() == 1
    assert "marginal verdicts" in c.summary() and "1 of 3" in c.summary()
    table = c.taxonomy_table()
    head = table.splitlines()[0]
    assert "pulled_in" in head and "marginal" in head and "diverged" in head
