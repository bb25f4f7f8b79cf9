"""run_sensitivity's bookkeeping with the measurements replaced by fakes: every variant measured once, the
annealing skipped where the planner's pool is the baseline's, a rerun measures nothing, the budget is kept."""

from __future__ import annotations

import json

import pytest

from studio.study import sensitivity
from studio.study.sensitivity_table import build_table
from studio.study.variants import SensitivityError


def _fake_trials(calls):
    def measure(task):
        v = task.variant
        calls.append(("trials", v.key))
        fig = {n: {"3": {"n": 10, "ejected": 0, "held": 5}} for n in sensitivity.FIG13_NETWORKS}
        fp = "same" if v.field in ("", "finger_friction_ratio") else f"fp-{v.key}"
        return {**sensitivity.asdict(v), "key": v.key, "budget": task.budget.name, "fig13": fig, "lift_n": 5,
                "lift_held": 2 if v.field != "palm_width_mm" else 5, "q_design": 1.0, "q_num_grasps": 10,
                "q_fingerprint": fp, "seconds": {"fig13": 0.0}}
    return measure


def _fake_anneal(calls):
    def measure(task):
        calls.append(("anneal", task.variant.key))
        return {"key": task.variant.key, "best_mm": [30.0, 60.0, 35.0],
                "fields": ["knuckle_length_mm", "proximal_length_mm", "distal_length_mm"], "best_quality": 2.0,
                "seed_quality": 1.0, "seconds": 0.0}
    return measure


def test_variants_are_measured_once_and_resumed(tmp_path, monkeypatch):
    calls: list[tuple[str, str]] = []
    monkeypatch.setattr(sensitivity, "measure_trials", _fake_trials(calls))
    monkeypatch.setattr(sensitivity, "measure_anneal", _fake_anneal(calls))
    fields = ["finger_friction_ratio", "palm_width_mm", "distal_open_stop_deg"]
    run = sensitivity.run_sensitivity(tmp_path, quick=True, fields=fields, workers=0)
    keys = [r["key"] for r in run.rows]
    assert keys[0] == "baseline" and len(keys) == 7
    # distal_open_stop_deg +20 % clamps to its default 0: listed, not measured
    assert ("trials", "distal_open_stop_deg__plus20") not in calls
    annealed = {k for kind, k in calls if kind == "anneal"}
    assert annealed == {"baseline", "palm_width_mm__minus20", "palm_width_mm__plus20", "distal_open_stop_deg__minus20"}
    friction = json.loads((tmp_path / "variants" / "finger_friction_ratio__plus20.json").read_text())
    assert friction["anneal"] is None and "bit-identical" in friction["anneal_note"]
    table = build_table(run.rows, run.skipped_fields, run.budget.to_dict())
    assert set(table.deciding) == {"palm_width_mm"}  # hold rate 5/5 against the baseline's 2/5
    assert table.lines[1]["anneal_best_q"] == 2.0  # the baseline's annealing, not rerun
    calls.clear()
    again = sensitivity.run_sensitivity(tmp_path, quick=True, fields=fields, workers=0)
    assert calls == [] and again.ran == 0 and [r["key"] for r in again.rows] == keys
    with pytest.raises(SensitivityError, match="measured with budget anneal_iterations=3, not 5"):
        sensitivity.run_sensitivity(tmp_path, quick=False, fields=fields, workers=0)


def test_a_variant_that_cannot_be_measured_is_a_failed_row(tmp_path):
    budget = sensitivity.Budget("broken", {"networks": ("no_such_network",)}, ("mug",), 1, 1, 1, 1)
    v = sensitivity.variants(["palm_width_mm"])[0][1]
    row = sensitivity.measure_trials(sensitivity.VariantTask(v, budget, str(tmp_path)))
    assert row["failed"] and "no_such_network" in row["note"] and row["anneal"] is None
    base = {"field": "", "direction": "baseline", "fig13": {}, "lift_n": 5, "lift_held": 1, "q_design": 1.0,
            "anneal": None}
    table = build_table([base, row])
    assert table.lines[1]["hold_rate_library_change"] != table.lines[1]["hold_rate_library_change"]  # NaN
    assert table.deciding == {}
