"""The annealing over seeds: each seed in its folder, a finished folder read (not rerun), the spread and
Q of the paper's design, and refusals of a short seed list or a folder of another budget."""

from __future__ import annotations

import json

import pytest

from studio.commands.study_extra import _anneal_text
from studio.optimise import OptimiseError
from studio.study.anneal_seeds import load_anneal_seeds, run_anneal_seeds
from studio.study.report import Gathered
from studio.study.report_inputs import anneal_part


def test_seeds_run_once_then_are_read_and_summarised(tmp_path):
    out = tmp_path / "anneal"
    first = run_anneal_seeds(out, seeds=5, iterations=0, per_object=1, objects="tennis_ball", workers=0)
    assert first.ran == [0, 1, 2, 3, 4]
    for s in range(5):
        assert {"result.json", "history.csv", "best_design.toml", "pool_analysis.json"} <= {
            p.name for p in (out / f"seed_{s}").iterdir()}
    # a finished seed folder is read as it is: mark one and see the mark come back
    result = json.loads((out / "seed_2" / "result.json").read_text())
    result["best_quality"] = 123.0
    (out / "seed_2" / "result.json").write_text(json.dumps(result))
    again = run_anneal_seeds(out, seeds=5, iterations=0, per_object=1, objects="tennis_ball", workers=0)
    assert again.ran == []
    s = again.summary()
    assert s["best_quality"]["max"] == 123.0 and s["best_quality"]["n"] == 5
    assert set(s["best_mm"]) == {"knuckle_length_mm", "proximal_length_mm", "distal_length_mm"}
    assert s["paper_quality"]["n"] == 5  # Q of 34.2/58.4/44.4 mm under each seed's planner seed
    free = s["readings"]["regression"]["ratio"]["median"]
    assert free == pytest.approx(s["free_closing_ratio"]["median"], rel=1e-6)  # the springs' own ratio
    assert (out / "anneal_summary.json").is_file() and (out / "anneal_spread.png").is_file()
    text = _anneal_text(s)
    assert "paper 34.2" in text and "the paper's design median" in text and "free motion" in text
    loaded = load_anneal_seeds(out)
    assert sorted(loaded.seeds) == [0, 1, 2, 3, 4] and len(loaded.paper_q) == 5
    # `studio report --anneal DIR` reads the folder and writes the paper design's Q elsewhere
    (out / "seed_4" / "pool_analysis.json").unlink()  # a seed whose analysis is not there (yet)
    before = sorted(p.name for p in out.rglob("*"))
    g = Gathered({})
    part = anneal_part(tmp_path / "runs", False, str(out), 0, g)
    assert sorted(p.name for p in out.rglob("*")) == before
    assert part["readings"]["regression"]["ratio"]["n"] == 4 and part["paper_quality"]["n"] == 5
    assert (tmp_path / "runs" / "anneal_summary" / "anneal_summary.json").is_file()
    assert g.figure_files["anneal_spread"].is_file() and "5 finished seeds" in g.sources["anneal"]
    with pytest.raises(OptimiseError, match="iterations=0"):
        run_anneal_seeds(out, seeds=5, iterations=2, per_object=1, objects="tennis_ball", workers=0)


def test_fewer_than_five_seeds_is_refused(tmp_path):
    with pytest.raises(OptimiseError, match="seeds=2"):
        run_anneal_seeds(tmp_path, seeds=2, iterations=0, per_object=1, objects="tennis_ball", workers=0)
