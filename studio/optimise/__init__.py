"""The paper's design optimisation (§III-B, §IV): simulated annealing of the link lengths, the
pulley-ratio regression, and the second step that tunes pulleys and springs for simultaneous contact.

Units: mm for lengths, rad for joint angles, Q is dimensionless (the GraspIt! wrench-space volume
with torques divided by the object's radius). Pure numpy; candidate evaluations run on a
`studio.engine` runner and are pure functions of their inputs, so the driver's one random stream
makes a run reproducible whatever the number of workers.

Simulated annealing (`anneal`)
    Variables: knuckle, proximal and distal length within the paper's Table 1 (25-35, 45-75,
    25-45 mm), from `studio.design.optimisable_fields()`. Seed: the bounds' mean (30, 60, 35 mm).
    Objective: maximise Q = Σ wrench-space volume of the force-closed grasps of a grasp pool that
    is re-planned for every candidate (the contacts depend on the link lengths); the planner's
    seed is the same for every candidate (common random numbers), so Q differences come from the
    design. A candidate whose grasps are rejected (fingers collide, the object does not fit, the
    fingers cannot wrap) scores the volumes of the grasps that remain, and the rejection reasons
    are counted in the history.

    Temperature schedule (GraspIt!'s Ingber schedule, `simAnn.cpp`): T_k = T0·exp(-c·k^(1/D)),
    k = 0..K-1, D = 3 variables, c chosen so that T_{K-1} = T_end; defaults T0 = 0.45, T_end = 0.02.
    The temperature is dimensionless: it is compared with relative drops of Q.

    Acceptance (Metropolis on the relative drop): a candidate at least as good as the current one
    is accepted; a worse one with probability exp(-(Q_cur - Q_new) / (T_k · Q_ref)), where Q_ref is
    the best Q found so far. So at the start a 10 % drop is accepted with p ≈ 0.80, at the end with
    p ≈ 0.007. Before any candidate scores above 0, every candidate is accepted (a random walk).

    Proposals: Gaussian around the current point, σ_i = s_k·(hi_i - lo_i) with the step ratio
    s_k falling linearly with the temperature from 0.15 to 0.02; reflected into the bounds and
    rounded to the field's 0.1 mm step (so a repeated candidate is looked up, not re-planned).

Pulley-ratio regression (`fit_pulley_ratio`)
    ρ̂ = ΣΔq1Δq2 / ΣΔq1² through the origin over free-motion increments (both samples before any
    link of that finger is blocked), with the uncentred R² = 1 - Σ(Δq2 - ρ̂Δq1)² / ΣΔq2² that
    belongs to a no-intercept fit. Physics, stated honestly: with a floating pulley and the
    quasi-static closing law, free closing obeys r_j·f/2 = k_j·(q_j + preload_j), so
    dq2/dq1 = (r2·k1)/(r1·k2) exactly; the regression over free motion recovers what the design's
    springs and pulleys impose (`FingerMechanism.free_closing_ratio`), not an independent fact.

Modules: `studio.optimise.anneal` (schedule, acceptance, proposals, the annealing run),
`studio.optimise.objective` (the grasp-pool objective and its tasks), `studio.optimise.regression`
(the pulley-ratio fits and a pool's analysis), `studio.optimise.tuning` (the §III-B second step),
`studio.optimise.paper` (the paper's figures). Their public names are re-exported here.
"""

from studio.optimise.anneal import (
    AnnealResult,
    AnnealSchedule,
    AnnealStep,
    acceptance_probability,
    anneal,
    convergence_png,
    propose,
    reflect_into,
    snap_to_step,
)
from studio.optimise.objective import (
    CONTACT_CLASSES,
    REASON_SHORTFALL,
    CandidateScore,
    GraspPoolObjective,
    Objective,
    ObjectPool,
    OptimiseError,
    PoolTask,
    classify_contacts,
    contact_lag_mm,
    plan_object,
    resolve_object_names,
    score_design,
)
from studio.optimise.paper import PAPER_ITERATIONS, PAPER_LENGTHS_MM, PAPER_POOL_SIZE, PAPER_PULLEY_RATIO
from studio.optimise.regression import (
    PoolAnalysis,
    PulleyRatioFit,
    analyse_pool,
    fit_contact_ratio,
    fit_pulley_ratio,
    histories_of,
)
from studio.optimise.tuning import DEFAULT_TUNING_GRID, MechanismTuning, TuningCandidate, tune_mechanism

__all__ = [
    "CONTACT_CLASSES", "DEFAULT_TUNING_GRID", "PAPER_ITERATIONS", "PAPER_LENGTHS_MM", "PAPER_POOL_SIZE",
    "PAPER_PULLEY_RATIO", "REASON_SHORTFALL", "AnnealResult", "AnnealSchedule", "AnnealStep", "CandidateScore",
    "GraspPoolObjective", "MechanismTuning", "ObjectPool", "Objective", "OptimiseError", "PoolAnalysis", "PoolTask",
    "PulleyRatioFit", "TuningCandidate", "acceptance_probability", "analyse_pool", "anneal", "classify_contacts",
    "contact_lag_mm", "convergence_png", "fit_contact_ratio", "fit_pulley_ratio", "histories_of", "plan_object",
    "propose", "reflect_into", "resolve_object_names", "score_design", "snap_to_step", "tune_mechanism",
]
