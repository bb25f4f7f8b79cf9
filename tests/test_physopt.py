"""The physics optimisation (--objective hold|pareto): Wilson interval, --vary, determinism across runners,
resume after an interruption, constraints. Tiny budgets: one object, one grasp, generations of 4."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import pytest

from studio.cli import main
from studio.design import GripperDesign
from studio.engine import InProcessRunner, make_runner
from studio.errors import JobCancelledError
from studio.optimise import OptimiseError
from studio.optimise.physics import Evaluation, PhysicsBudget, evaluate_designs
from studio.optimise.physopt import choose, front_of
from studio.optimise.search import SearchSettings, budget_for, open_study, search
from studio.optimise.variables import VARY_GROUPS, parse_vary
from studio.study.stats import wilson_interval

OBJECT = ["tennis_ball"]


def _settings(objective: str = "hold", vary: str = "", generations: int = 2) -> SearchSettings:
    return SearchSettings(objective, budget_for(objective, OBJECT, 1, 1, "mujoco", 2), vary=vary or (),
                          population=4, generations=generations, seed=3)


def _history(out: Path, settings: SearchSettings, runner, base: GripperDesign | None = None, **kw) -> str:
    result = search(settings, out, runner, base, cross_check_engine=False, **kw)
    return result.history_csv()


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> str:
    """The uninterrupted in-process run every other run is compared with."""
    with InProcessRunner() as runner:
        return _history(tmp_path_factory.mktemp("ref"), _settings(), runner)


def test_the_hold_rate_comes_with_the_studys_wilson_interval():
    cons = {"design_rules": 0.0, "printable": 0.0, "bed_overflow_mm": -1.0}
    ev = Evaluation({"x": 1.0}, True, cons, "", held=5, trials=10)
    assert ev.hold_rate == 0.5 and ev.hold_interval == wilson_interval(5, 10)
    lo, hi = ev.hold_interval
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    assert all(math.isnan(v) for v in Evaluation({}, False, cons, "not simulated").hold_interval)


def test_vary_expands_groups_and_refuses_a_field_it_cannot_vary_in_one_line():
    assert parse_vary("pulleys,palm_width_mm") == (*VARY_GROUPS["pulleys"], "palm_width_mm")
    assert parse_vary(["palm", "palm_width_mm"]) == ("palm_width_mm",)
    for bad, why in (("link_width_mm", "not variable"), ("flux", "unknown"), ("distal_length_mm", "always varied")):
        with pytest.raises(OptimiseError) as e:
            parse_vary(f"pulleys,{bad}")
        msg = str(e.value)
        assert bad in msg and why in msg and "tendon_force_limit_n" in msg and "\n" not in msg


def test_the_cli_refuses_a_bad_vary_field_with_one_line_and_exit_2(tmp_path, capsys):
    assert main(["optimise", "--objective", "hold", "--vary", "pulleys,bogus_field", "--workers", "0",
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bogus_field" in err and "allowed:" in err and "palm_width_mm" in err


def test_the_same_seed_gives_the_same_history_on_one_and_two_workers(tmp_path, reference):
    rows = list(csv.DictReader(io.StringIO(reference)))
    assert len(rows) == 8 and {r["generation"] for r in rows} == {"0", "1"}
    assert all(r["trials"] == "1" and r["feasible"] == "1" for r in rows)
    with make_runner(workers=2) as runner:
        assert _history(tmp_path / "two", _settings(), runner) == reference


def test_an_interrupted_run_resumes_to_the_uninterrupted_history(tmp_path, reference):
    out = tmp_path / "run"
    calls = [0]

    def stop_in_the_second_generation() -> bool:
        calls[0] += 1
        return calls[0] > 6  # tasks of the first generation done, the second half-evaluated

    with InProcessRunner() as runner:
        with pytest.raises(JobCancelledError):
            _history(out, _settings(), runner, cancel=stop_in_the_second_generation)
        study = open_study(_settings(), out, GripperDesign())
        states = [t.state.name for t in study.get_trials(deepcopy=False)]
        assert states.count("COMPLETE") == 4 and states.count("RUNNING") == 4
        assert _history(out, _settings(), runner) == reference


def test_a_run_interrupted_while_asking_resumes_to_the_same_history(tmp_path, reference):
    from studio.optimise.search import _ask_generation

    out = tmp_path / "run"
    settings = _settings()
    study = open_study(settings, out, GripperDesign())
    _ask_generation(study, settings, 2)  # two of the first generation's four asked, then "killed"
    with InProcessRunner() as runner:
        assert _history(out, settings, runner) == reference


def test_a_run_directory_with_other_settings_is_refused(tmp_path):
    open_study(_settings(), tmp_path, GripperDesign())
    with pytest.raises(OptimiseError, match="other settings"):
        open_study(SearchSettings("hold", budget_for("hold", OBJECT, 2, 1, "mujoco"), population=4,
                                  generations=2, seed=3), tmp_path, GripperDesign())


def test_an_infeasible_candidate_is_recorded_with_its_reason_and_never_chosen(tmp_path):
    base = GripperDesign(bed_x_mm=100.0, bed_y_mm=100.0)  # the palm fits only when narrower than ~63 mm
    with InProcessRunner() as runner:
        result = search(_settings("pareto", vary="palm"), tmp_path, runner, base, cross_check_engine=False)
    rows = list(csv.DictReader(io.StringIO(result.history_csv())))
    bad = [r for r in rows if r["feasible"] == "0"]
    assert bad, "a palm-width range of 50-140 mm on a 100 mm bed must give infeasible candidates"
    for r in bad:
        assert float(r["c_bed_overflow_mm"]) > 0 and "does not fit the bed: palm" in r["reason"]
        assert r["on_front"] == "0" and r["hold_rate"] == "" and r["trials"] == "0"
    if result.chosen is not None:
        assert result.history[result.chosen].feasible
    assert all(result.history[i].feasible for i in result.front)


def test_a_design_the_rules_refuse_is_infeasible_and_loses_to_any_feasible_one():
    budget = PhysicsBudget.of(OBJECT, per_object=1)
    with InProcessRunner() as runner:
        (ev,) = evaluate_designs(GripperDesign(), ["proximal_pulley_radius_mm"], [[12.0]], budget, runner)
    assert not ev.feasible and ev.constraints["design_rules"] > 0 and "proximal_pulley_radius_mm" in ev.reason
    good = Evaluation({"x": 1.0}, True, {"design_rules": 0, "printable": 0, "bed_overflow_mm": -1}, "", held=0,
                      trials=4, quality=0.0, mass_g=200.0, closing_time_s=2.0, aperture_mm=100.0)
    great_but_unprintable = Evaluation({"x": 2.0}, False, {"design_rules": 0, "printable": 1, "bed_overflow_mm": -1},
                                       "not a sound solid: palm", held=4, trials=4, quality=9.0, mass_g=1.0,
                                       closing_time_s=0.1, aperture_mm=200.0)
    history = [great_but_unprintable, good]
    objectives = (("hold_rate", "maximize"), ("quality", "maximize"))
    assert front_of(history, objectives) == (1,) and choose(history, front_of(history, objectives)) == 1
    assert math.isnan(ev.hold_rate)



def test_a_two_worker_dask_cluster_gives_the_local_history(tmp_path, reference, dask_cluster):
    with make_runner(scheduler=dask_cluster.scheduler_address) as runner:
        assert _history(tmp_path / "dask", _settings(), runner) == reference


def test_the_cli_writes_the_run_directory_and_cross_checks_the_chosen_design(tmp_path, capsys):
    import json

    out = tmp_path / "run"
    assert main(["optimise", "--objective", "hold", "--objects", "tennis_ball", "--per-object", "1",
                 "--population", "2", "--iterations", "2", "--seed", "1", "--workers", "0", "--out", str(out),
                 "--holdout-seeds", "1", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    for name in ("history.csv", "pareto.csv", "pareto.png", "best_design.toml", "result.json", "outcomes.csv",
                 "study.journal"):
        assert (out / name).stat().st_size > 0, name
    assert data["settings"]["budget"]["engine"] == "mujoco" and data["num_evaluations"] == 2
    held_out = {"chosen/mujoco held-out", "paper/mujoco held-out"}
    assert set(data["cross_check"]) == {"chosen/pybullet", "paper/mujoco", "paper/pybullet", *held_out}
    assert all(data["cross_check"][k]["trials"] == 1 for k in held_out)  # 1 object x 1 grasp x 1 new seed
    assert {r["design"] for r in data["outcomes"]} == {"chosen/mujoco", "chosen/pybullet", "paper/mujoco",
                                                       "paper/pybullet", *held_out}
    assert main(["optimise", "--vary", "palm", "--workers", "0", "--out", str(out)]) == 2
    assert "--vary is for --objective hold or pareto" in capsys.readouterr().err
    assert main(["optimise", "--holdout-seeds", "2", "--workers", "0", "--out", str(out)]) == 2
    assert "--holdout-seeds is for --objective hold or pareto" in capsys.readouterr().err
    assert main(["optimise", "--objective", "hold", "--holdout-seeds", "-1", "--workers", "0",
                 "--out", str(tmp_path / "neg")]) == 2
    err = capsys.readouterr().err
    assert "holdout_seeds=-1 is not allowed" in err and len(err.strip().splitlines()) == 1


def test_held_out_seeds_are_the_seeds_after_the_searchs_own():
    """first_seed=1 plans and lifts exactly what the second seed of a two-seed task does (new grasps),
    and a budget's first_seed reaches the tasks of an evaluation."""
    from collections import Counter

    from studio.optimise.physics import ObjectTask, trial_object

    design = GripperDesign()
    a = trial_object(ObjectTask(design.to_dict(), OBJECT[0], 1, 2, "mujoco", 1))
    b = trial_object(ObjectTask(design.to_dict(), OBJECT[0], 1, 1, "mujoco", 1, first_seed=1))
    assert (a.seeds, b.seeds) == ((0, 1), (1,))
    assert len(a.outcomes) == 2 and b.outcomes == a.outcomes[1:]
    later = PhysicsBudget.of(OBJECT, per_object=1, seeds=1, q_per_object=1, first_seed=1)
    with InProcessRunner() as runner:
        (one,) = evaluate_designs(design, [], [[]], later, runner)
    assert one.trials == 1 and one.outcomes[OBJECT[0]] == dict(Counter(b.outcomes))
    assert later.to_dict()["first_seed"] == 1 and "first_seed" not in PhysicsBudget.of(OBJECT).to_dict()
    with pytest.raises(OptimiseError, match="first_seed=-1"):
        PhysicsBudget.of(OBJECT, first_seed=-1)


@pytest.mark.filterwarnings("ignore::optuna.exceptions.ExperimentalWarning")  # PartialFixedSampler
def test_a_design_proposed_again_reuses_its_evaluation_and_is_not_simulated(tmp_path, monkeypatch):
    """Once NSGA-II has converged it proposes designs it has evaluated; those are copied, not re-simulated."""
    import optuna

    import studio.optimise.search as search_mod

    out = tmp_path / "run"
    with InProcessRunner() as runner:
        search(_settings(generations=1), out, runner, cross_check_engine=False)
        again = open_study(_settings(generations=2), out, GripperDesign()).trials[1].params
        monkeypatch.setattr(search_mod, "_sampler", lambda settings, number: optuna.samplers.PartialFixedSampler(
            again, optuna.samplers.RandomSampler(seed=number)))
        mapped: list[object] = []
        real_map = runner.map
        monkeypatch.setattr(runner, "map", lambda fn, items, **kw: (mapped.extend(items), real_map(fn, items, **kw))[1])
        result = search(_settings(generations=2), out, runner, cross_check_engine=False)
    assert mapped == []  # the four proposals of generation 2 are all trial 1's design: nothing simulated
    rows = list(csv.DictReader(io.StringIO(result.history_csv())))
    assert len(rows) == 8 and result.distinct_designs == 4
    strip = ("trial", "generation", "on_front")
    for row in rows[4:]:
        assert {k: v for k, v in row.items() if k not in strip} == {k: v for k, v in rows[1].items() if k not in strip}
    study = open_study(_settings(generations=2), out, GripperDesign())
    assert [t.user_attrs.get(search_mod.REUSED_FROM) for t in study.trials] == [None] * 4 + [1] * 4
    assert all(result.history[i].sim_s == 0.0 for i in range(4, 8)) and result.history[1].sim_s > 0
