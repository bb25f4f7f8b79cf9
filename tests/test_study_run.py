"""A tiny Fig. 13 study end to end in MuJoCo, in this process: files, summary vs trials.jsonl, resume."""

from __future__ import annotations

import json

import pytest

from studio.sim.outcome import OUTCOME_CLASSES
from studio.study import StudyConfig, StudyError, load_study, representative_trial, run_study
from studio.study.store import TRIALS_FILE
from studio.study.tasks import NO_START

TINY = StudyConfig(networks=("movable_pulley", "sequential"), objects=(), cylinders_mm=(60.0,), masses_g=(3.0,),
                   gaps=2, seeds=1)
FILES = ("config.json", "trials.jsonl", "trials.csv", "summary.csv", "summary.json", "map.csv", "conclusion.md",
         "map_movable_pulley.png", "map_sequential.png", "map_difference.png")


class StopError(Exception):
    pass


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    out = tmp_path_factory.mktemp("whole")
    return out, run_study(TINY, out, workers=0)


def _lines(out):
    return [json.loads(line) for line in (out / TRIALS_FILE).read_text().splitlines()]


def test_a_tiny_study_writes_every_file_and_its_summary_matches_the_trials(whole):
    out, result = whole
    for name in FILES:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    rows = _lines(out)
    assert len(rows) == TINY.num_tasks() == 4 and result.ran == 4
    assert json.loads((out / "summary.json").read_text())[0]["network"] == "movable_pulley"
    for s in result.summary:
        cell = [r for r in rows if r["network"] == s["network"] and r["object"] == s["object"]
                and r["mass_g"] == s["mass_g"]]
        ran = [r for r in cell if r["outcome"] not in (NO_START, "error")]
        assert s["n"] == len(ran) and s["no_start"] == sum(r["outcome"] == NO_START for r in cell)
        assert all(c in s and f"{c}_rate" in s and f"{c}_lo" in s and f"{c}_hi" in s for c in OUTCOME_CLASSES)
        assert sum(s[c] for c in OUTCOME_CLASSES) == s["n"]
        for c in OUTCOME_CLASSES:
            assert s[c] == sum(r["outcome"] == c for r in ran)
            assert s[f"{c}_lo"] <= (s[f"{c}_rate"] if s["n"] else 0.0) <= s[f"{c}_hi"]
    assert "median_approach_displacement_mm" in result.summary[0] and "median_contact_lost_s" in result.summary[0]
    assert {r["mass_g"] for r in result.map_rows} == {"all", 3.0}
    assert "sequential" in result.conclusion and "movable_pulley" in result.conclusion
    loaded = load_study(out)
    assert loaded.summary == result.summary and loaded.conclusion == result.conclusion
    assert set(loaded.figures) == {"map_movable_pulley", "map_sequential", "map_difference"}


def test_representative_trial_is_the_modal_outcome_of_its_cell(whole):
    _, result = whole
    r = result.trials[0]
    task = representative_trial(result, r["network"], r["object"], r["diameter_mm"], r["mass_g"], r["gap_mm"])
    assert task.key == r["key"] and task.engine == "mujoco"
    with pytest.raises(StudyError, match="no trial"):
        representative_trial(result, "coupled", r["object"], r["diameter_mm"], r["mass_g"], r["gap_mm"])


def test_an_interrupted_study_resumes_running_only_the_missing_trials(whole, tmp_path):
    _, reference = whole
    calls = []

    def stop_after_two(done, total):
        calls.append(done)
        if len(calls) == 2:
            raise StopError

    with pytest.raises(StopError):
        run_study(TINY, tmp_path, workers=0, progress=stop_after_two)
    assert len(_lines(tmp_path)) == 2
    resumed = run_study(TINY, tmp_path, workers=0)
    assert resumed.ran == 2 and len(_lines(tmp_path)) == 4
    assert resumed.summary == reference.summary and resumed.map_rows == reference.map_rows
    assert (tmp_path / "summary.csv").read_text() == (reference.out_dir / "summary.csv").read_text()
    again = run_study(TINY, tmp_path, workers=0)
    assert again.ran == 0


def test_another_study_in_the_same_folder_is_refused(whole):
    out, _ = whole
    with pytest.raises(StudyError, match=r"gaps: 2 != 3") as err:
        run_study(TINY.replace(gaps=3), out, workers=0)
    assert "\n" not in str(err.value)
