"""`studio simulate` and `studio compare` through `studio.cli.main`."""

from __future__ import annotations

import json

import pytest

from studio.cli import main
from studio.sim.trajectory import Trajectory


@pytest.mark.slow
def test_simulate_close_saves_a_trajectory_and_prints_its_outcome_as_json(tmp_path, capsys):
    out = tmp_path / "t.npz"
    code = main(["simulate", "--object", "golf_ball", "--mechanism", "coupled", "--trial", "close",
                 "--seed", "3", "--out", str(out), "--json"])
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert data["mechanism"] == "coupled" and data["object"] == "golf_ball" and data["seed"] == 3
    assert data["outcome"] in ("held", "caged", "ejected", "missed")
    assert Trajectory.load(out).outcome == data["outcome"]


def test_simulate_an_unknown_object_exits_2_with_one_line(capsys):
    assert main(["simulate", "--object", "teapot", "--trial", "close"]) == 2
    err = capsys.readouterr().err.strip()
    assert "teapot" in err and len(err.splitlines()) == 1


def test_simulate_a_bad_design_override_exits_2(capsys):
    assert main(["simulate", "--object", "golf_ball", "--set", "tendon_force_limit_n=9999"]) == 2
    assert "tendon_force_limit_n" in capsys.readouterr().err


def test_compare_rejects_an_unknown_mechanism_with_exit_2(capsys):
    assert main(["compare", "--objects", "golf_ball", "--mechanisms", "gears"]) == 2
    assert "gears" in capsys.readouterr().err


@pytest.mark.slow
def test_compare_writes_csv_and_markdown_with_one_row_per_object_and_mechanism(tmp_path, capsys):
    code = main(["compare", "--objects", "golf_ball", "--mechanisms", "movable_pulley,sequential",
                 "--trial", "close", "--workers", "1", "--out", str(tmp_path), "--json"])
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert [(r["object"], r["mechanism"]) for r in data["rows"]] == [
        ("golf_ball", "movable_pulley"), ("golf_ball", "sequential")]
    csv_lines = (tmp_path / "comparison.csv").read_text().splitlines()
    assert len(csv_lines) == 3 and csv_lines[0].startswith("object,mass_g,mechanism")
    md = (tmp_path / "comparison.md").read_text()
    assert "| golf_ball |" in md and "movable_pulley" in md


@pytest.mark.slow
def test_simulate_json_on_a_real_stdout_is_only_json():
    """pybullet prints "argv[0]=" from C on every connect; a pipe must still carry nothing but JSON."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "studio.cli", "simulate", "--object", "ping_pong_ball",
                           "--trial", "close", "--json"], capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["object"] == "ping_pong_ball"
