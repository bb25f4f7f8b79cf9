"""`studio design …` through main(argv): output, JSON, exit code 2 with one clear line."""

from __future__ import annotations

import json

import pytest

from studio.cli import main


def test_design_show_prints_the_design_and_derived_quantities(capsys):
    assert main(["design", "show"]) == 0
    out = capsys.readouterr().out
    assert "proximal_length_mm" in out and "pulley ratio r1/r2        1.350" in out
    assert "ejection risk" in out and "stall tendon force" in out


def test_design_show_json_has_the_design_and_derived_numbers(capsys):
    assert main(["design", "show", "--json", "--set", "proximal_length_mm=60", "--set", "mechanism=coupled"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["design"]["proximal_length_mm"] == 60.0
    assert data["derived"]["mechanism"] == "coupled"
    assert data["derived"]["free_closing_ratio"] == pytest.approx(8.1 / 6.0)
    assert data["derived"]["stall_tendon_force_n"] == 40.0


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["design", "show", "--set", "proximal_length_mm=90"],
         "proximal_length_mm=90.0 is out of range; allowed: 45 to 75"),
        (["design", "show", "--set", "proximal_lenght_mm=60"], "Did you mean proximal_length_mm"),
        (["design", "show", "--set", "mechanism=gears"], "choose one of: movable_pulley"),
        (["design", "show", "--bogus"], "unrecognized arguments: --bogus"),
        (["design", "check", "/nonexistent/d.toml"], "cannot read design file"),
    ],
)
def test_bad_input_prints_one_line_and_exits_2(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err
    assert err.count("\n") == 1 and err.startswith("error: ")


def test_design_check_accepts_a_valid_file_and_refuses_an_unknown_key(tmp_path, capsys):
    good = tmp_path / "good.toml"
    good.write_text("schema_version = 1\ndistal_length_mm = 30.0\n")
    assert main(["design", "check", str(good), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["valid"] is True
    bad = tmp_path / "bad.json"
    bad.write_text('{"schema_version": 1, "distal_len": 30}')
    assert main(["design", "check", str(bad)]) == 2
    assert "distal_len" in capsys.readouterr().err


def test_design_show_reads_a_design_file(tmp_path, capsys):
    f = tmp_path / "d.json"
    f.write_text('{"knuckle_length_mm": 30.0}')
    assert main(["design", "show", "--design", str(f), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["design"]["knuckle_length_mm"] == 30.0


def test_every_subcommand_has_help_listing_its_options(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert "design" in out
    with pytest.raises(SystemExit):
        main(["design", "show", "--help"])
    out = capsys.readouterr().out
    assert "--set" in out and "--design" in out and "--json" in out and "proximal_length_mm" in out


def test_design_fields_lists_every_field_with_bounds(capsys):
    assert main(["design", "fields", "--json"]) == 0
    fields = json.loads(capsys.readouterr().out)
    names = {f["name"] for f in fields}
    assert {"knuckle_length_mm", "mechanism", "tendon_force_limit_n"} <= names
