"""How well the grasp-state estimator (`studio.sensing`) sees what the simulator knows: scores per trial
and over a set of trials, library trials run through `studio.engine`, and the encoder sweep.

The truth of a trial is its trajectory: a link touches when the object's normal force on it exceeds
the trial's contact threshold; closing ends when the palm starts to rise (the lift) or at the last
sample; the true width is the lateral distance between the two fingers' contact points in the
palm frame at that instant (mm, the closing plane of `studio.planar`). The estimator sees only the
sensor readings (`studio.sim.signals`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from studio.design import GripperDesign
from studio.engine import Runner
from studio.sensing import LINKS, OUTCOMES, EstimatorParams, EstimatorRun, run_estimator
from studio.sensors import HallEncoder
from studio.sim.compare import Cell
from studio.sim.signals import estimator_for, signals_from_trajectory, trajectory_design
from studio.sim.trajectory import Trajectory
from studio.sim.trial import CONTACT_FORCE_N

#: The simulator's outcome as the estimator's class (outcomes not listed are not scored).
TRUTH_CLASS: dict[str, str] = {
    "held": "held", "pulled_in": "held", "missed": "empty", "ejected": "ejected", "caged": "ejected",
    "dropped": "slipped",
}
#: The palm has started the lift once it rose this far [m].
LIFT_START_M = 0.0005
#: The encoder sweep: one field at a time around the design's value.
SWEEP_VALUES: dict[str, tuple[float, ...]] = {
    "sensor_resolution_bits": (8, 9, 10, 12, 14),
    "sensor_noise_deg": (0.0, 0.1, 0.25, 0.5, 1.0, 2.0),
    "sensor_rate_hz": (10.0, 20.0, 50.0, 100.0, 200.0),
}
LINK_NAMES = tuple(f"finger_{i}_{LINKS[j]}" for i in range(2) for j in range(2))


@dataclass(frozen=True, eq=False)
class TrialScore:
    """One trial: the estimator's verdict beside the truth."""

    object_name: str
    seed: int
    sim_outcome: str
    truth: str | None  # the simulator's outcome as an estimator class (None: not scored)
    estimated: str
    close_end_t_s: float
    event: np.ndarray  # (2, 2, 3) per link at the end of closing: [true positive, false positive, false negative]
    samples: np.ndarray  # (2, 2, 3) the same counted over every tick
    delay_ms: np.ndarray  # (2, 2) detection delay of a contact both see at the end of closing (NaN: n/a)
    width_error_mm: float  # estimated minus true width (NaN: not both grasped)
    position_error_mm: tuple[float, float]  # (lateral x, depth z) estimated minus true
    reason: str

    @property
    def agrees(self) -> bool:
        return self.truth == self.estimated


def close_end_index(traj: Trajectory) -> int:
    """The last sample before the palm starts to rise (the last sample if it never does)."""
    z = traj.positions_m[:, traj.body_index("palm"), 2]
    risen = np.nonzero(z - z[0] > LIFT_START_M)[0]
    return int(risen[0]) - 1 if len(risen) else len(z) - 1


def true_contacts(traj: Trajectory) -> np.ndarray:
    """(T, 2, 2) bool: each finger link touches the object (the trial's contact threshold)."""
    return np.asarray(traj.contact_force_n > CONTACT_FORCE_N)


def true_width(traj: Trajectory, k: int, contacts: np.ndarray) -> tuple[float, tuple[float, float]]:
    """Lateral distance [mm] of the fingers' contact points at sample k and their midpoint (x, z)."""
    if not contacts.any(axis=1).all():
        return math.nan, (math.nan, math.nan)
    pos, wxyz = traj.pose("palm", k)
    R = _rotation(wxyz)
    pts = []
    for i in range(2):
        world = traj.contact_point_m[k, i][contacts[i]]
        local = (world - pos) @ R * 1e3  # R^T (p - o), row-wise
        pts.append(local.mean(axis=0)[[0, 2]])
    mid = 0.5 * (pts[0] + pts[1])
    return float(pts[1][0] - pts[0][0]), (float(mid[0]), float(mid[1]))


def _rotation(wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = (float(v) for v in wxyz)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _onset(flags: np.ndarray, k: int) -> int:
    """First index of the run of True that contains index k."""
    start = k
    while start > 0 and flags[start - 1]:
        start -= 1
    return start


def score_trial(traj: Trajectory, encoder: HallEncoder | None = None,
                params: EstimatorParams | None = None, design: GripperDesign | None = None) -> TrialScore:
    """Run the estimator on one trial (recorded readings, or re-read by `encoder`) and score it."""
    return _score(traj, encoder, params, design)[0]


def _score(traj: Trajectory, encoder: HallEncoder | None, params: EstimatorParams | None,
           design: GripperDesign | None) -> tuple[TrialScore, EstimatorRun]:
    design = design or trajectory_design(traj)
    params = params or estimator_for(traj, design)
    run = run_estimator(params, signals_from_trajectory(traj, encoder, design=design))
    truth = true_contacts(traj)
    k = close_end_index(traj)
    belief = run.contacts
    event = np.zeros((2, 2, 3), dtype=int)
    samples = np.zeros((2, 2, 3), dtype=int)
    delay = np.full((2, 2), np.nan)
    for i in range(2):
        for j in range(2):
            b, t = belief[:, i, j], truth[:, i, j]
            samples[i, j] = [int(np.sum(b & t)), int(np.sum(b & ~t)), int(np.sum(~b & t))]
            event[i, j] = [int(b[k] and t[k]), int(b[k] and not t[k]), int(t[k] and not b[k])]
            if b[k] and t[k]:
                delay[i, j] = (traj.t_s[_onset(b, k)] - traj.t_s[_onset(t, k)]) * 1e3
    w_true, p_true = true_width(traj, k, truth[k])
    e = run.estimate
    return TrialScore(
        object_name=str(traj.metadata.get("object")), seed=int(traj.metadata.get("seed", 0)),
        sim_outcome=traj.outcome, truth=TRUTH_CLASS.get(traj.outcome), estimated=e.outcome,
        close_end_t_s=float(traj.t_s[k]), event=event, samples=samples, delay_ms=delay,
        width_error_mm=e.width_mm - w_true,
        position_error_mm=(e.position_mm[0] - p_true[0], e.position_mm[1] - p_true[1]), reason=e.reason), run


def score_run(traj: Trajectory) -> tuple[TrialScore, EstimatorRun]:
    """A trial's score and the estimator's run on its recorded readings (the replay's sensor view)."""
    return _score(traj, None, None, None)


def verdict_beside_truth(traj: Trajectory) -> dict[str, Any]:
    """The estimator's verdict on a trial, JSON-ready, with the simulator's outcome beside it."""
    score, run = _score(traj, None, None, None)
    return run.estimate.to_dict() | {
        "simulator_outcome": traj.outcome, "simulator_as_estimator_class": score.truth,
        "agrees": score.agrees if score.truth is not None else None,
        "width_error_mm": _num(score.width_error_mm)}


# ---------------------------------------------------------------- many trials


@dataclass(frozen=True)
class DetectionReport:
    """Scores over many trials (see `summarise`)."""

    num_trials: int
    num_scored: int
    agreement_ratio: float
    held_agreement_ratio: float  # the same on the firmware's first question only: held, or not
    confusion: dict[str, dict[str, int]]  # truth class -> estimated -> count
    links: dict[str, dict[str, float | None]]  # per link: event/sample precision and recall
    delay_ms: dict[str, float | None]  # median, p90, max over links both see
    width_error_mm: dict[str, float | None]  # mean |e|, max |e|, mean e, n
    position_error_mm: dict[str, float | None]
    disagreements: list[dict[str, str]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {"num_trials": self.num_trials, "num_scored": self.num_scored,
                "agreement_ratio": self.agreement_ratio, "held_agreement_ratio": self.held_agreement_ratio,
                "confusion": self.confusion, "links": self.links,
                "delay_ms": self.delay_ms, "width_error_mm": self.width_error_mm,
                "position_error_mm": self.position_error_mm, "disagreements": self.disagreements}


def summarise(scores: Sequence[TrialScore]) -> DetectionReport:
    """Agreement, the confusion matrix, per-link precision/recall, delays and width errors."""
    scored = [s for s in scores if s.truth is not None]
    confusion = {c: {e: 0 for e in OUTCOMES} for c in OUTCOMES}
    for s in scored:
        assert s.truth is not None
        confusion[s.truth][s.estimated] += 1
    agree = sum(s.agrees for s in scored)
    links: dict[str, dict[str, float | None]] = {}
    for n, name in enumerate(LINK_NAMES):
        i, j = divmod(n, 2)
        ev = np.sum([s.event[i, j] for s in scores], axis=0) if scores else np.zeros(3)
        sa = np.sum([s.samples[i, j] for s in scores], axis=0) if scores else np.zeros(3)
        links[name] = {"precision": _ratio(ev[0], ev[0] + ev[1]), "recall": _ratio(ev[0], ev[0] + ev[2]),
                       "true_contacts": int(ev[0] + ev[2]),
                       "sample_precision": _ratio(sa[0], sa[0] + sa[1]), "sample_recall": _ratio(sa[0], sa[0] + sa[2])}
    delays = np.array([d for s in scores for d in s.delay_ms.ravel() if np.isfinite(d)])
    widths = np.array([s.width_error_mm for s in scores if np.isfinite(s.width_error_mm)])
    pos = np.array([s.position_error_mm for s in scores if np.all(np.isfinite(s.position_error_mm))])
    return DetectionReport(
        num_trials=len(scores), num_scored=len(scored), agreement_ratio=_ratio(agree, len(scored)) or 0.0,
        held_agreement_ratio=_ratio(sum((s.truth == "held") == (s.estimated == "held") for s in scored),
                                    len(scored)) or 0.0,
        confusion=confusion, links=links,
        delay_ms={"median": _stat(np.median, delays), "p90": _stat(lambda a: np.percentile(a, 90), delays),
                  "max": _stat(np.max, delays), "n": float(len(delays))},
        width_error_mm={"mean_abs": _stat(lambda a: np.mean(np.abs(a)), widths),
                        "max_abs": _stat(lambda a: np.max(np.abs(a)), widths),
                        "mean": _stat(np.mean, widths), "n": float(len(widths))},
        position_error_mm={"lateral_mean_abs": _stat(lambda a: np.mean(np.abs(a[:, 0])), pos),
                           "depth_mean_abs": _stat(lambda a: np.mean(np.abs(a[:, 1])), pos)},
        disagreements=[{"object": s.object_name, "seed": str(s.seed), "simulator": s.sim_outcome,
                        "estimator": s.estimated, "reason": s.reason} for s in scored if not s.agrees])


def _ratio(a: float, b: float) -> float | None:
    return float(a) / float(b) if b else None


def _stat(fn: Callable[[np.ndarray], Any], a: np.ndarray) -> float | None:
    return float(fn(a)) if len(a) else None


def _num(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def simulate_cell(cell: Cell) -> Trajectory | str:
    """One library trial (a worker's job): its trajectory, or the simulator's error as text."""
    from objects.library import get_object
    from studio.design import design_from_mapping
    from studio.errors import SimulationError
    from studio.sim.trial import run_trial

    try:
        return run_trial(design_from_mapping(cell.design), get_object(cell.object_name), cell.trial,
                         mechanism=cell.mechanism, seed=cell.seed, approach=cell.approach, engine=cell.engine)
    except SimulationError as exc:
        return f"{cell.object_name} seed {cell.seed}: {exc}"


def run_trials(design: GripperDesign, objects: Sequence[str], seeds: Sequence[int], runner: Runner, *,
               trial: str = "lift", mechanism: str | None = None, engine: str = "pybullet",
               progress: Callable[[int, int], None] | None = None) -> tuple[list[Trajectory], list[str]]:
    """Simulate every (object, seed) on the runner (pybullet or mujoco); returns the trajectories and the errors."""
    cells = [Cell(design.to_dict(), name, mechanism or design.mechanism, trial, int(seed), engine=engine)
             for seed in seeds for name in objects]
    results = runner.map(simulate_cell, cells, progress)
    return [r for r in results if isinstance(r, Trajectory)], [r for r in results if isinstance(r, str)]


def sweep_sensors(trajs: Sequence[Trajectory], runner: Runner | None = None,
                  values: dict[str, tuple[float, ...]] | None = None) -> list[dict[str, Any]]:
    """Re-read every trial with other encoders (one field at a time) and score the estimator, which
    is rebuilt for each encoder. The true angles are recorded at the trajectory's rate, so a faster
    encoder than that gains only its shorter still window."""
    settings = [(name, v) for name, vals in (values or SWEEP_VALUES).items() for v in vals]
    jobs = [_SweepJob(traj, tuple(settings)) for traj in trajs]
    per_trial = runner.map(_score_settings, jobs) if runner is not None else [_score_settings(j) for j in jobs]
    rows = []
    for n, (name, v) in enumerate(settings):
        scores = [trial_scores[n] for trial_scores in per_trial]
        rep = summarise(scores)
        ev = np.sum([s.event for s in scores], axis=(0, 1, 2)) if scores else np.zeros(3)
        rows.append({"field": name, "value": v, "agreement_ratio": rep.agreement_ratio,
                     "contact_precision": _ratio(ev[0], ev[0] + ev[1]),
                     "contact_recall": _ratio(ev[0], ev[0] + ev[2]),
                     "delay_median_ms": rep.delay_ms["median"],
                     "width_error_mean_abs_mm": rep.width_error_mm["mean_abs"]})
    return rows


@dataclass(frozen=True)
class _SweepJob:
    traj: Trajectory
    settings: tuple[tuple[str, float], ...]


def _score_settings(job: _SweepJob) -> list[TrialScore]:
    """One trial re-read and scored under every sensor setting (a worker's job)."""
    base = trajectory_design(job.traj)
    out = []
    for name, v in job.settings:
        design = base.replace(**{name: v})
        out.append(score_trial(job.traj, HallEncoder.from_design(design), estimator_for(job.traj, design), design))
    return out


def sensor_view(traj: Trajectory) -> tuple[dict[str, Any], np.ndarray] | None:
    """For the replay: the estimator's verdict beside the simulator's (as `verdict_beside_truth`)
    and its per-tick contact beliefs (T, 2, 2); None for a trial it does not read (pick_place)."""
    if traj.metadata.get("trial") not in ("close", "lift"):
        return None
    score, run = _score(traj, None, None, None)
    return run.estimate.to_dict() | {"simulator_outcome": traj.outcome, "agrees": score.agrees
                                     if score.truth is not None else None}, run.contacts
