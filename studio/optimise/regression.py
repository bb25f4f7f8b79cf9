"""The pulley-ratio regression and the analysis of one design's pool; see `studio.optimise`."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from studio.design import GripperDesign
from studio.engine import Runner
from studio.mechanism import FingerMechanism
from studio.optimise.objective import GraspPoolObjective, ObjectPool, runner_or_local
from studio.optimise.paper import PAPER_POOL_SIZE, PAPER_PULLEY_RATIO

# ---------------------------------------------------------------- pulley-ratio regression


@dataclass(frozen=True)
class PulleyRatioFit:
    """ρ̂ = ΣΔq1Δq2/ΣΔq1² over free-motion increments, with the uncentred R² and the counts."""

    ratio: float
    r_squared: float
    num_used: int  # histories (finger closings) that gave at least one sample
    num_histories: int  # histories offered (two per grasp: one per finger)
    num_samples: int  # free-motion increments used
    num_excluded: int  # increments excluded (a link blocked at either end, or no motion)

    def to_dict(self) -> dict[str, Any]:
        return dict(vars(self))


def fit_pulley_ratio(histories: Iterable[tuple[np.ndarray, np.ndarray]],
                     joint_limits_rad: Sequence[float] | None = None,
                     open_stops_rad: Sequence[float] = (0.0, 0.0)) -> PulleyRatioFit:
    """Regress distal on proximal joint displacement through the origin over free motion.

    Args:
        histories: per finger closing, `(q, free)`: q (T, 2) proximal and distal angles [rad] in
            time order, free (T,) True while neither link of that finger is blocked by contact.
        joint_limits_rad: the joints' flexion stops. When given, an increment that starts or
            ends with a joint at one of its stops (the open stop `open_stops_rad`, where the spring
            preload holds it until the tendon force overcomes it, or the flexion stop) is excluded
            too: a stop blocks that link as a contact does. None: the contact masks only.
        open_stops_rad: the joints' open stops.

    Returns:
        The fit; ratio and R² are NaN when no free-motion increment exists.
    """
    x_parts: list[np.ndarray] = []
    y_parts: list[np.ndarray] = []
    num_h = num_g = excluded = 0
    limits = None if joint_limits_rad is None else np.asarray(joint_limits_rad, dtype=float) - 1e-9
    opens = np.asarray(open_stops_rad, dtype=float) + 1e-9
    for q, free in histories:
        q = np.asarray(q, dtype=float)
        free = np.asarray(free, dtype=bool)
        num_h += 1
        if len(q) < 2:
            continue
        d = np.diff(q, axis=0)
        ok = free[1:] & free[:-1] & (np.abs(d).sum(axis=1) > 0)
        if limits is not None:
            at_stop = (q <= opens) | (q >= limits)
            ok &= ~at_stop[1:].any(axis=1) & ~at_stop[:-1].any(axis=1)
        excluded += int((~ok).sum())
        if ok.any():
            num_g += 1
            x_parts.append(d[ok, 0])
            y_parts.append(d[ok, 1])
    if not x_parts:
        return PulleyRatioFit(math.nan, math.nan, 0, num_h, 0, excluded)
    return _fit_through_origin(np.concatenate(x_parts), np.concatenate(y_parts), num_g, num_h, excluded)


def fit_contact_ratio(contact_q_rad: np.ndarray) -> PulleyRatioFit:
    """q2 on q1 through the origin over the final angles of fingers whose both links touch.

    The closing ratio at which both links of those fingers would have reached the object
    together (springs' preload aside): a figure about the objects, not about the springs. Only
    fingers where both links touched are seen, so it leans towards ratios above the design's.
    """
    q = np.asarray(contact_q_rad, dtype=float).reshape(-1, 2)
    if not len(q):
        return PulleyRatioFit(math.nan, math.nan, 0, 0, 0, 0)
    return _fit_through_origin(q[:, 0], q[:, 1], len(q), len(q), 0)


def _fit_through_origin(x: np.ndarray, y: np.ndarray, num_g: int, num_h: int, excluded: int) -> PulleyRatioFit:
    sxx, sxy, syy = float(x @ x), float(x @ y), float(y @ y)
    if sxx <= 0:
        return PulleyRatioFit(math.nan, math.nan, num_g, num_h, len(x), excluded)
    ratio = sxy / sxx
    ss_res = float(((y - ratio * x) ** 2).sum())
    r2 = 1.0 - ss_res / syy if syy > 0 else math.nan
    return PulleyRatioFit(ratio, r2, num_g, num_h, len(x), excluded)


def histories_of(pools: Iterable[ObjectPool]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every finger closing of every grasp, for `fit_pulley_ratio`."""
    return [h for p in pools for h in p.histories]


# ---------------------------------------------------------------- analysing one design's pool


@dataclass(frozen=True)
class PoolAnalysis:
    """One design's grasp pool: Q, contact classes and the pulley-ratio regression beside theory."""

    design: GripperDesign
    quality: float
    num_grasps: int
    num_force_closure: int
    contact_classes: Mapping[str, int]
    mean_contact_lag_mm: float
    reasons: Mapping[str, int]
    fit: PulleyRatioFit  # free motion: no contact, no joint at a stop
    fit_with_stops: PulleyRatioFit  # the contact masks only (keeps the preload onset and stop phases)
    contact_fit: PulleyRatioFit
    pulley_ratio: float  # r1 / r2
    free_closing_ratio: float  # what the springs and pulleys impose on free closing

    def to_dict(self) -> dict[str, Any]:
        return {
            "quality": self.quality, "num_grasps": self.num_grasps, "num_force_closure": self.num_force_closure,
            "contact_classes": dict(self.contact_classes), "mean_contact_lag_mm": self.mean_contact_lag_mm,
            "reasons": dict(self.reasons),
            "regression": self.fit.to_dict(), "regression_with_stops": self.fit_with_stops.to_dict(),
            "contact_regression": self.contact_fit.to_dict(),
            "pulley_ratio_r1_over_r2": self.pulley_ratio,
            "free_closing_ratio": self.free_closing_ratio, "paper_pulley_ratio": PAPER_PULLEY_RATIO,
            "paper_pool_size": PAPER_POOL_SIZE,
        }


def analyse_pool(design: GripperDesign, objects: Sequence[str] | str = "all", per_object: int = 42,
                 seed: int = 0, runner: Runner | None = None) -> PoolAnalysis:
    """Plan the design's pool once, with joint histories, and regress the pulley ratio over it."""
    objective = GraspPoolObjective(objects, per_object=per_object, seed=seed)
    with runner_or_local(runner) as run:
        pools = objective.pools(design, run, keep_histories=True)
    score = objective.combine(design, pools)
    return PoolAnalysis(
        design=design, quality=score.quality, num_grasps=score.num_grasps,
        num_force_closure=score.num_force_closure, contact_classes=dict(score.extra["contact_classes"]),
        mean_contact_lag_mm=score.extra["mean_contact_lag_mm"],
        reasons=dict(score.reasons), fit=fit_pulley_ratio(histories_of(pools), design.joint_limits_rad,
                                                          design.open_stops_rad),
        fit_with_stops=fit_pulley_ratio(histories_of(pools)),
        contact_fit=fit_contact_ratio(np.concatenate([p.contact_q_rad for p in pools]) - design.open_stops_rad),
        pulley_ratio=design.pulley_ratio, free_closing_ratio=FingerMechanism.from_design(design).free_closing_ratio(),
    )
