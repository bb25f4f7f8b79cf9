"""`studio study sensitivity|anneal` and `studio report` on the command line: registered, and bad options
refused on one line with exit 2 before any work."""

from __future__ import annotations

import pytest

from studio.cli import main


def _refused(capsys, argv, *needles):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    for n in needles:
        assert n in err
    return err


def test_subcommands_are_registered(capsys):
    with pytest.raises(SystemExit):
        main(["study", "--help"])
    out = capsys.readouterr().out
    assert "sensitivity" in out and "anneal" in out and "fig13" in out
    with pytest.raises(SystemExit):
        main(["report", "--help"])
    assert "--static" in capsys.readouterr().out


def test_bad_options_are_refused(capsys, tmp_path):
    _refused(capsys, ["study", "sensitivity", "--fields", "motor_rating_side", "--out", str(tmp_path / "s")],
             "motor_rating_side", "allowed")
    _refused(capsys, ["study", "sensitivity", "--fields", "no_such_field", "--out", str(tmp_path / "s")],
             "no_such_field")
    _refused(capsys, ["study", "anneal", "--seeds", "2", "--out", str(tmp_path / "a")], "seeds=2", "5 or more")
    _refused(capsys, ["report"], "--out")


def test_help_prints_single_per_cent_signs(capsys):
    with pytest.raises(SystemExit):
        main(["study", "sensitivity", "--help"])
    out = capsys.readouterr().out
    assert "-20 %" in out and "%%" not in out
