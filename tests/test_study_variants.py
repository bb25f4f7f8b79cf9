"""The sensitivity's variants and its table: ±20 % of every assumed numeric field, the zero-default rule,
clamping, and the conclusions, deciding fields and tornado ranking computed from measured rows."""

from __future__ import annotations

import math

import pytest

from studio.design import FIELD_SPECS, GripperDesign
from studio.study.sensitivity_table import build_table, csv_text, fig13_labels, save_table
from studio.study.variants import SensitivityError, assumed_fields, move, variants


def test_every_assumed_numeric_field_moves_both_ways():
    numeric, skipped = assumed_fields()
    assert "motor_rating_side" in skipped and "finger_friction_ratio" in numeric
    assert all(FIELD_SPECS[n].source == "assumed" for n in numeric)
    vs, _ = variants()
    assert vs[0].key == "baseline" and len(vs) == 1 + 2 * len(numeric)
    by = {v.key: v for v in vs}
    assert by["finger_friction_ratio__minus20"].value == pytest.approx(0.64)
    assert by["finger_friction_ratio__plus20"].value == pytest.approx(0.96)
    assert by["palm_width_mm__plus20"].value == pytest.approx(108.0)


def test_zero_default_moves_by_the_range_and_clamps():
    spec = FIELD_SPECS["distal_open_stop_deg"]  # default 0, range -30..0
    assert GripperDesign().distal_open_stop_deg == 0
    low, note = move(spec, 0.0, "-20%")
    assert low == pytest.approx(-6.0) and "range" in note
    high, note = move(spec, 0.0, "+20%")
    assert high == 0 and "clamped" in note and "no change" in note
    vs, _ = variants(["distal_open_stop_deg"])
    assert [v.runnable for v in vs[1:]] == [True, False]
    with pytest.raises(SensitivityError, match="motor_rating_side"):
        variants(["motor_rating_side"])


def _row(field, direction, ej_seq, held_lib, q=1.0, note=""):
    fig = {"movable_pulley": {"3": {"n": 20, "ejected": 0, "held": 10}},
           "sequential_equal_torque": {"3": {"n": 20, "ejected": ej_seq, "held": 10}}}
    return {"field": field, "direction": direction, "value": 1.0, "default": 1.0, "note": note, "fig13": fig,
            "lift_n": 18, "lift_held": held_lib, "q_design": q,
            "anneal": {"fields": ["knuckle_length_mm", "proximal_length_mm", "distal_length_mm"],
                       "best_mm": [30.0, 60.0, 35.0], "best_quality": q}}


def test_table_finds_the_fields_that_decide_and_ranks_them(tmp_path):
    rows = [_row("", "baseline", 1, 6),
            _row("a", "-20%", 12, 6), _row("a", "+20%", 1, 6),          # flips the Fig. 13 label
            _row("b", "-20%", 1, 16), _row("b", "+20%", 1, 6, q=3.0),   # hold rate beyond the interval
            _row("c", "-20%", 2, 7), _row("c", "+20%", 1, 5),           # within every interval
            {"field": "d", "direction": "+20%", "value": 0, "default": 0, "not_run": True,
             "note": "no change after clamping and rounding: the baseline's metrics"}]
    assert fig13_labels(rows[0]) == {"ejected @ 3 g": "overlap", "held @ 3 g": "overlap"}
    assert fig13_labels(rows[1])["ejected @ 3 g"] == "sequential_equal_torque higher"
    t = build_table(rows, ["motor_rating_side"], {"name": "test"})
    assert set(t.deciding) == {"a", "b"}
    assert t.ranked("hold_rate_library")[0][0] == "b"
    assert t.ranked("q_design")[0] == ("b", 0.0, pytest.approx(2.0))
    d = next(line for line in t.lines if line["field"] == "d")
    assert d["hold_rate_library_change"] == 0.0  # the baseline's metrics
    assert not math.isnan(t.baseline["anneal_best_q"])
    text = csv_text(t)
    assert text.splitlines()[0].startswith("field,direction,value,default,ejected_movable_pulley,")
    files = save_table(t, tmp_path)
    assert (tmp_path / "tornado_hold_rate_library.png").read_bytes()[:4] == b"\x89PNG"
    assert "sensitivity.json" in str(files["json"])
