"""Simulated annealing, its schedule and acceptance rule, and the pulley-ratio regression."""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from studio.design import GripperDesign, load_design, optimisable_fields
from studio.engine import InProcessRunner, ProcessPoolRunner
from studio.errors import JobCancelledError
from studio.optimise import (
    AnnealSchedule,
    CandidateScore,
    acceptance_probability,
    anneal,
    fit_pulley_ratio,
    propose,
    reflect_into,
    snap_to_step,
)

SPECS = optimisable_fields()


# ---------------------------------------------------------------- a synthetic objective


def bump_term(task: tuple[float, float, float]) -> float:
    """One coordinate's share of a Gaussian bump: ((x - peak) / width)²."""
    x, peak, width = task
    return ((x - peak) / width) ** 2


@dataclass(frozen=True)
class BumpObjective:
    """Q = exp(-Σ((x_i - peak_i)/width_i)²): one task per coordinate, a known optimum."""

    peak: tuple[float, float, float] = (33.0, 52.0, 40.0)
    width: tuple[float, float, float] = (4.0, 12.0, 8.0)
    evaluate = staticmethod(bump_term)

    def tasks(self, design: GripperDesign) -> list[tuple[float, float, float]]:
        xs = (design.knuckle_length_mm, design.proximal_length_mm, design.distal_length_mm)
        return [(x, p, w) for x, p, w in zip(xs, self.peak, self.width, strict=True)]

    def combine(self, design: GripperDesign, results: Any) -> CandidateScore:
        reasons = {"far from the peak": 1} if sum(results) > 1 else {}
        return CandidateScore(quality=math.exp(-sum(results)), num_grasps=3, reasons=reasons)

    def describe(self) -> dict[str, Any]:
        return {"name": "bump", "peak": list(self.peak)}


# ---------------------------------------------------------------- schedule and acceptance


def test_the_temperature_follows_ingbers_schedule_from_t0_to_t_end() -> None:
    s = AnnealSchedule(t_start=0.45, t_end=0.02, dimension=3)
    c = math.log(0.45 / 0.02) / 199 ** (1 / 3)
    assert s.cooling_rate(200) == pytest.approx(c)
    assert s.temperature(0, 200) == pytest.approx(0.45)
    assert s.temperature(8, 200) == pytest.approx(0.45 * math.exp(-c * 2.0))
    assert s.temperature(199, 200) == pytest.approx(0.02)
    temps = [s.temperature(k, 200) for k in range(200)]
    assert all(a > b for a, b in zip(temps, temps[1:], strict=False))


def test_the_step_shrinks_with_the_temperature() -> None:
    s = AnnealSchedule()
    assert s.step_ratio(s.t_start) == pytest.approx(0.15)
    assert s.step_ratio(s.t_end) == pytest.approx(0.02)
    assert s.step_ratio((s.t_start + s.t_end) / 2) == pytest.approx(0.085)


def test_the_acceptance_rule_on_known_numbers() -> None:
    # better or equal: always
    assert acceptance_probability(1.0, 1.2, 0.1, 1.2) == 1.0
    assert acceptance_probability(1.0, 1.0, 0.1, 1.0) == 1.0
    # a 10 % drop at T = 0.45 relative to the best Q: exp(-0.1/0.45) = 0.8007
    assert acceptance_probability(1.0, 0.9, 0.45, 1.0) == pytest.approx(0.80074, abs=1e-5)
    # the same drop late (T = 0.02): exp(-5) = 0.0067
    assert acceptance_probability(1.0, 0.9, 0.02, 1.0) == pytest.approx(math.exp(-5))
    # the drop is measured against the best Q found, here twice the current one
    assert acceptance_probability(1.0, 0.9, 0.45, 2.0) == pytest.approx(math.exp(-0.1 / 0.9))
    # nothing has scored yet: a random walk
    assert acceptance_probability(0.0, 0.0, 0.45, 0.0) == 1.0


def test_reflection_and_snapping_keep_candidates_on_the_grid_inside_the_bounds() -> None:
    assert reflect_into(36.0, 25.0, 35.0) == pytest.approx(34.0)
    assert reflect_into(23.0, 25.0, 35.0) == pytest.approx(27.0)
    assert reflect_into(47.0, 25.0, 35.0) == pytest.approx(27.0)
    knuckle = SPECS[0]
    assert snap_to_step(30.04, knuckle) == 30.0
    assert snap_to_step(30.06, knuckle) == 30.1
    for z in (-50.0, -3.0, 0.3, 3.0, 50.0):
        x = propose((30.0, 60.0, 35.0), SPECS, 0.15, (z, -z, z))
        for v, spec in zip(x, SPECS, strict=True):
            assert spec.lo is not None and spec.hi is not None
            assert spec.lo <= v <= spec.hi
            assert abs(v * 10 - round(v * 10)) < 1e-9


# ---------------------------------------------------------------- annealing


def test_annealing_stays_in_bounds_and_climbs_from_the_seed_towards_a_known_peak() -> None:
    result = anneal(GripperDesign(), iterations=120, seed=4, objective=BumpObjective())
    assert result.seed_design.knuckle_length_mm == 30.0
    assert result.seed_design.proximal_length_mm == 60.0
    assert result.seed_design.distal_length_mm == 35.0
    for step in result.history:
        for v, spec in zip(step.candidate_mm, SPECS, strict=True):
            assert spec.lo is not None and spec.hi is not None
            assert spec.lo <= v <= spec.hi
    assert result.best_quality > result.seed_quality
    assert result.best_quality > 0.9
    for got, peak, tol in zip(result.best_mm, (33.0, 52.0, 40.0), (1.5, 4.0, 3.0), strict=True):
        assert abs(got - peak) <= tol
    # the best design carries the other fields of the design it started from
    assert result.best_design.proximal_pulley_radius_mm == GripperDesign().proximal_pulley_radius_mm
    assert len(result.history) == 121
    assert [s.best_quality for s in result.history] == sorted(s.best_quality for s in result.history)
    assert result.reason_totals.get("far from the peak", 0) >= 1


def test_same_seed_same_run_with_one_and_two_workers() -> None:
    a = anneal(iterations=30, seed=11, objective=BumpObjective(), runner=InProcessRunner())
    with ProcessPoolRunner(2) as pool:
        b = anneal(iterations=30, seed=11, objective=BumpObjective(), runner=pool)
    assert a.history == b.history
    assert a.best_design == b.best_design
    c = anneal(iterations=30, seed=12, objective=BumpObjective())
    assert [s.candidate_mm for s in c.history] != [s.candidate_mm for s in a.history]


def test_a_repeated_candidate_is_looked_up_not_re_evaluated() -> None:
    calls: list[int] = []

    @dataclass(frozen=True)
    class Counting(BumpObjective):
        def tasks(self, design: GripperDesign) -> list[tuple[float, float, float]]:
            calls.append(1)
            return super().tasks(design)

    result = anneal(iterations=150, seed=2, objective=Counting())
    cached = sum(s.cached for s in result.history)
    assert cached > 0
    assert len(calls) == result.num_evaluations == len(result.history) - cached


def test_progress_reports_every_iteration_and_cancel_stops_the_run() -> None:
    seen: list[tuple[int, float]] = []
    anneal(iterations=5, seed=0, objective=BumpObjective(),
           progress=lambda s: seen.append((s.iteration, s.best_quality)))
    assert [i for i, _ in seen] == [0, 1, 2, 3, 4, 5]
    with pytest.raises(JobCancelledError):
        anneal(iterations=50, seed=0, objective=BumpObjective(), cancel=lambda: len(seen) > 8,
               progress=lambda s: seen.append((s.iteration, s.best_quality)))
    assert len(seen) == 9


def test_the_result_saves_history_plot_and_a_loadable_best_design(tmp_path: Path) -> None:
    result = anneal(iterations=10, seed=1, objective=BumpObjective())
    paths = result.save(tmp_path)
    rows = list(csv.DictReader(io.StringIO(paths["history"].read_text())))
    assert len(rows) == 11
    assert {"iteration", "knuckle_length_mm", "proximal_length_mm", "distal_length_mm", "Q", "accepted",
            "temperature"} <= set(rows[0])
    assert float(rows[0]["Q"]) == pytest.approx(result.seed_quality)
    assert paths["plot"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert load_design(paths["best_design"]) == result.best_design
    comparison = {c["field"]: c for c in result.to_dict()["comparison"]}
    assert comparison["proximal_length_mm"]["paper_mm"] == 58.4


# ---------------------------------------------------------------- pulley-ratio regression


def synthetic_closing(ratio: float, rng: np.random.Generator, block_at: int, length: int = 30,
                      noise: float = 0.0, blocked: str = "proximal") -> tuple[np.ndarray, np.ndarray]:
    """Both joints close at dq2/dq1 = ratio until one link is blocked; then the other takes the travel."""
    dq1 = np.full(length, 0.02)
    dq2 = ratio * dq1 + noise * rng.standard_normal(length)
    if blocked == "proximal":
        dq1[block_at:], dq2[block_at:] = 0.0, 0.05
    else:
        dq1[block_at:], dq2[block_at:] = 0.04, 0.0
    q = np.vstack([np.zeros(2), np.cumsum(np.stack([dq1, dq2], axis=1), axis=0)])
    free = np.arange(length + 1) <= block_at
    return q, free


def test_the_regression_recovers_a_known_ratio_and_excludes_blocked_samples() -> None:
    rng = np.random.default_rng(0)
    histories = [synthetic_closing(1.35, rng, block_at=int(b), blocked=("proximal", "distal")[i % 2])
                 for i, b in enumerate(rng.integers(5, 25, 40))]
    fit = fit_pulley_ratio(histories)
    assert fit.ratio == pytest.approx(1.35, rel=1e-12)
    assert fit.r_squared == pytest.approx(1.0)
    assert fit.num_used == fit.num_histories == 40
    assert fit.num_samples == sum(int(free.sum()) - 1 for _, free in histories)
    assert fit.num_excluded == sum(len(free) - int(free.sum()) for _, free in histories)
    # with every sample counted as free, the blocked-proximal samples drag the fit elsewhere
    everything = fit_pulley_ratio([(q, np.ones(len(q), bool)) for q, _ in histories])
    assert abs(everything.ratio - 1.35) > 0.1 and everything.r_squared < fit.r_squared


def test_the_regression_reports_r_squared_below_one_for_noisy_data() -> None:
    rng = np.random.default_rng(1)
    histories = [synthetic_closing(0.9, rng, block_at=20, noise=0.005) for _ in range(30)]
    fit = fit_pulley_ratio(histories)
    assert fit.ratio == pytest.approx(0.9, abs=0.03)
    # uncentred R² = 1 - σ² / E[Δq2²] = 1 - 0.005² / (0.018² + 0.005²) ≈ 0.93
    assert fit.r_squared == pytest.approx(0.93, abs=0.03)


def test_the_regression_without_free_motion_says_so() -> None:
    q = np.array([[0.0, 0.0], [0.0, 0.1]])
    fit = fit_pulley_ratio([(q, np.array([False, False]))])
    assert math.isnan(fit.ratio) and fit.num_samples == 0 and fit.num_used == 0 and fit.num_histories == 1


# ---------------------------------------------------------------- on the real grasp planner

#: small, quick objects that the default design also wraps (balls are only pinched from above)
SMALL_OBJECTS = ("apple", "mug")


def test_annealing_on_a_small_pool_stays_in_bounds_and_beats_its_seed() -> None:
    # open stops at parallel: with the splayed default, these 12 proposals do not beat the seed's Q
    result = anneal(GripperDesign(proximal_open_stop_deg=0.0), SMALL_OBJECTS, iterations=12, seed=2, per_object=8)
    assert result.best_quality > result.seed_quality > 0
    for step in result.history:
        for v, spec in zip(step.candidate_mm, SPECS, strict=True):
            assert spec.lo is not None and spec.hi is not None
            assert spec.lo <= v <= spec.hi
    assert result.objective["objects"] == list(SMALL_OBJECTS)
    assert sum(result.reason_totals.values()) > 0  # two-contact pinches and the like are counted


def test_the_objective_scores_what_the_grasp_pool_totals() -> None:
    from studio.grasp.pool import build_pool
    from studio.optimise import GraspPoolObjective, score_design

    design = GripperDesign().replace(proximal_length_mm=55.0)
    objective = GraspPoolObjective(SMALL_OBJECTS, per_object=6, seed=2)
    with InProcessRunner() as runner:
        score = score_design(objective, design, runner)
    pool = build_pool(design, list(SMALL_OBJECTS), per_object=6, seed=2)
    assert score.quality == pytest.approx(pool.total_quality(), rel=1e-12)
    assert score.num_grasps == len(pool)
    assert score.num_force_closure == int(pool.force_closure.sum())


def test_a_real_pool_run_is_the_same_with_one_and_two_workers() -> None:
    a = anneal(iterations=4, seed=5, objects=SMALL_OBJECTS, per_object=5, runner=InProcessRunner())
    with ProcessPoolRunner(2) as pool:
        b = anneal(iterations=4, seed=5, objects=SMALL_OBJECTS, per_object=5, runner=pool)
    assert a.history == b.history



def test_a_local_dask_cluster_with_two_workers_gives_the_local_run(dask_cluster) -> None:
    from studio.engine import make_runner

    local = anneal(iterations=3, seed=8, objects=SMALL_OBJECTS, per_object=5, runner=InProcessRunner())
    with make_runner(scheduler=dask_cluster.scheduler_address) as runner:
        remote = anneal(iterations=3, seed=8, objects=SMALL_OBJECTS, per_object=5, runner=runner)
    assert remote.history == local.history
    assert remote.best_design == local.best_design


def test_the_free_motion_regression_recovers_what_the_springs_impose() -> None:
    from studio.mechanism import FingerMechanism
    from studio.optimise import analyse_pool

    # a distal spring twice as stiff halves r2·k1/(r1·k2): 6·20/(8.1·22) = 0.673, not the pulleys' 1.35
    design = GripperDesign().replace(distal_spring_nmm_per_rad=22.0)
    # the lying bottles are wrapped from above after free motion; small objects are only pinched
    # by the fingertips before the distal leaves its preloaded stop, which gives no free sample
    analysis = analyse_pool(design, ("pet_bottle_500ml_empty", "mustard_bottle"), per_object=6, seed=1)
    expected = FingerMechanism.from_design(design).free_closing_ratio()
    assert expected == pytest.approx(6.0 * 20.0 / (8.1 * 22.0))
    assert analysis.fit.ratio == pytest.approx(expected, rel=1e-6)
    assert analysis.fit.r_squared == pytest.approx(1.0, abs=1e-9)
    assert analysis.fit.num_samples > 0 and analysis.fit.num_histories == 2 * analysis.num_grasps
    assert analysis.pulley_ratio == pytest.approx(1.35)
    # keeping the samples where a joint still rests on its stop (preload onset) moves the estimate
    assert analysis.fit_with_stops.num_samples > analysis.fit.num_samples
    assert analysis.fit_with_stops.ratio != pytest.approx(expected, rel=1e-3)


def test_the_mechanism_search_picks_the_fewest_unbalanced_grasps_and_reports_refused_ones() -> None:
    from studio.optimise import tune_mechanism

    grid = {"distal_pulley_radius_mm": (3.5, 4.5, 6.0), "distal_spring_nmm_per_rad": (5.5, 11.0, 44.0)}
    tuning = tune_mechanism(GripperDesign(), SMALL_OBJECTS, per_object=8, seed=0, grid=grid)
    refused = [c for c in tuning.candidates if c.error]
    assert len(refused) == 3 and all("distal_pulley_radius_mm=3.5" in (c.error or "") for c in refused)
    valid = [c for c in tuning.candidates if not c.error]
    assert len(valid) == 6
    assert tuning.best.unbalanced_ratio == min(c.unbalanced_ratio for c in valid)
    assert tuning.best_design.distal_pulley_radius_mm == tuning.best.values["distal_pulley_radius_mm"]
    assert tuning.baseline.values == {"distal_pulley_radius_mm": 6.0, "distal_spring_nmm_per_rad": 11.0}
    ratios = {c.free_closing_ratio for c in valid}
    assert len(ratios) == 6  # the combinations really change the closing
    assert tuning.table_csv().splitlines()[0].startswith("distal_pulley_radius_mm,distal_spring_nmm_per_rad")


def test_the_optimise_command_writes_its_files_and_prints_json(tmp_path: Path, capsys) -> None:
    import json

    from studio.cli import main

    out = tmp_path / "run"
    code = main(["optimise", "--objects", "tennis_ball", "--iterations", "3", "--per-object", "5", "--seed", "2",
                 "--workers", "0", "--out", str(out), "--json"])
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert [c["paper_mm"] for c in data["anneal"]["comparison"]] == [34.2, 58.4, 44.4]
    assert data["pool"]["paper_pulley_ratio"] == 1.35
    for name in ("history.csv", "convergence.png", "best_design.toml", "result.json", "pool_analysis.json"):
        assert (out / name).is_file()
    assert load_design(out / "best_design.toml").knuckle_length_mm == data["anneal"]["best_mm"][0]


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--objects", "teniss_ball"], "unknown object 'teniss_ball'"),
        (["--iterations", "-1"], "iterations=-1"),
        (["--per-object", "0"], "per_object=0"),
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "not allowed with argument"),
    ],
)
def test_the_optimise_command_exits_2_with_one_line_on_bad_input(tmp_path: Path, capsys, argv, needle) -> None:
    from studio.cli import main

    code = main(["optimise", "--workers", "0", "--out", str(tmp_path), *argv] if "--workers" not in argv
                else ["optimise", "--out", str(tmp_path), *argv])
    assert code == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1


def test_the_contact_lag_is_the_tendon_travel_between_the_two_link_contacts() -> None:
    from studio.mechanism import FingerMechanism
    from studio.optimise import contact_lag_mm

    mech = FingerMechanism.from_design(GripperDesign())
    q = np.array([[0.0, 0.0], [0.1, 0.13], [0.2, 0.27], [0.2, 0.5]])
    free = np.array([True, True, True, False])
    # movable pulley: travel (r1 q1 + r2 q2) / 2; after the proximal contact only the distal turns
    assert contact_lag_mm(mech, q, free, q[-1]) == pytest.approx(6.0 * (0.5 - 0.27) / 2)
    assert contact_lag_mm(mech, q, np.ones(4, bool), q[-1]) == 0.0
