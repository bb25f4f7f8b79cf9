"""The scripts in examples/ run as a user runs them and produce what they say."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

from studio.grasp.pool import GraspPool
from studio.sim.trajectory import Trajectory

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def run_example(name: str, *args: str, cwd: Path) -> str:
    done = subprocess.run([sys.executable, str(EXAMPLES / name), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_the_batch_export_example_writes_stl_parts_and_a_table_for_each_design(tmp_path):
    out = run_example("batch_export.py", "--out", "sweep", cwd=tmp_path)
    assert "4 computed, 0 skipped, 0 refused" in out
    with open(tmp_path / "sweep" / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4
    for row in rows:
        stls = sorted((tmp_path / "sweep" / "designs" / row["design_id"]).rglob("*.stl"))
        assert int(row["export.files"]) >= len(stls) >= 5
        assert all(p.stat().st_size > 1000 for p in stls)
    again = run_example("batch_export.py", "--out", "sweep", cwd=tmp_path)
    assert "0 computed, 4 skipped" in again


def test_the_plan_and_score_example_saves_the_pool_it_reports(tmp_path):
    out = run_example("plan_and_score.py", "--objects", "mug", "--per-object", "3", "--out", "pool.npz", cwd=tmp_path)
    pool = GraspPool.load(tmp_path / "pool.npz")
    assert f"{len(pool)} grasps on 1 objects, total quality {pool.total_quality():.4g}" in out
    assert "first grasp of mug: volume" in out


def test_the_simulate_example_reports_the_outcome_of_the_trajectory_it_saves(tmp_path):
    out = run_example("simulate_grasp.py", "--object", "tennis_ball", "--out", "close.npz", cwd=tmp_path)
    traj = Trajectory.load(tmp_path / "close.npz")
    assert f"close tennis_ball with movable_pulley: {traj.outcome} ({traj.reason})" in out
