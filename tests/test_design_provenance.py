"""Provenance of every design field: paper (with its section), derived (from what) or assumed (with the reason)."""

from __future__ import annotations

import json

from studio.cli import main
from studio.design import FIELD_SPECS, SOURCES


def test_every_field_says_where_its_default_comes_from():
    for name, spec in FIELD_SPECS.items():
        assert spec.source in SOURCES, name
        assert len(spec.source_note) > 10, name
        if spec.source == "paper":
            assert "§" in spec.source_note, name  # the section it comes from


def test_the_paper_fields_are_the_papers_numbers_and_the_open_stop_is_an_assumption():
    assert FIELD_SPECS["knuckle_length_mm"].source == "paper" and "34.2" in FIELD_SPECS["knuckle_length_mm"].source_note
    assert FIELD_SPECS["motor_stall_torque_nm"].source == "paper"
    open_stop = FIELD_SPECS["proximal_open_stop_deg"]
    assert open_stop.source == "assumed" and "no open angle" in open_stop.source_note


def test_design_fields_prints_the_provenance(capsys):
    assert main(["design", "fields", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    assert rows["distal_spring_nmm_per_rad"]["source"] == "derived"
    assert main(["design", "fields"]) == 0
    out = capsys.readouterr().out
    assert "[paper] §IV: the optimum 58.4 mm" in out and "of 48 fields" in out


def test_the_browser_panels_put_the_mark_beside_each_slider_and_the_reason_in_the_hint():
    import pytest

    pytest.importorskip("viser")
    from studio.server.panels import _hint, panel_label

    spec = FIELD_SPECS["palm_width_mm"]
    assert panel_label(spec) == "Palm width [mm] · assumed"
    assert spec.source_note in _hint(spec)
