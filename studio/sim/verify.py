"""Verdicts checked against the step: a trial rerun at half the time step and twice the solver iterations.

A physics verdict that changes when the integrator is refined says more about the integrator
than about the design (see docs/verdicts.md: time-step artefacts such as joints pushed through
their stops). `verified` runs a trial twice; where the two outcomes differ, the returned
trajectory (the first run's replay) has the outcome ``marginal`` and both verdicts in its
metadata["verify"]; where they agree, the outcome stands and the check is recorded beside it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from studio.sim.trajectory import Trajectory

#: The refined run: the time step divided and the solver iterations multiplied by this.
REFINE_FACTOR = 2

RunFn = Callable[[float, int], Trajectory]


def verified(run: RunFn, time_step_s: float, solver_iterations: int) -> Trajectory:
    """Run `run(time_step_s, solver_iterations)` and again refined; combine the two verdicts.

    Args:
        run: builds and runs the trial at a time step [s] and solver iterations (a fresh world each call).
        time_step_s: the base time step.
        solver_iterations: the base solver iterations.
    """
    base = run(time_step_s, solver_iterations)
    fine = run(time_step_s / REFINE_FACTOR, solver_iterations * REFINE_FACTOR)
    return combine(base, fine)


def combine(base: Trajectory, fine: Trajectory) -> Trajectory:
    """The base trajectory with the check recorded; outcome ``marginal`` if the two outcomes differ."""
    runs = [{"time_step_s": t.metadata.get("time_step_s"), "solver_iterations": t.metadata.get("solver_iterations"),
             "outcome": t.outcome, "reason": t.reason, "verdict": t.metadata.get("verdict")} for t in (base, fine)]
    agree = base.outcome == fine.outcome
    check = {"agree": agree, "outcomes": [base.outcome, fine.outcome], "runs": runs}
    meta = {**base.metadata, "verify": check}
    if agree:
        return dataclasses.replace(base, metadata=meta)
    b, f = (f"dt {float(t.metadata.get('time_step_s', 0.0)) * 1e3:g} ms / {t.metadata.get('solver_iterations')} "
            "iterations" for t in (base, fine))
    reason = f"marginal: {base.outcome} at {b} ({base.reason}), but {fine.outcome} at {f} ({fine.reason})"
    return dataclasses.replace(base, outcome="marginal", reason=reason, metadata=meta)
