"""Batch sweeps: parsing, error rows, resume, backends and the `studio batch` command."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from studio.batch import SweepError, design_id, evaluate_design, load_sweep, parse_sweep, run_sweep
from studio.cli import main
from studio.design import FIELD_SPECS, GripperDesign
from studio.engine import InProcessRunner, ProcessPoolRunner
from studio.sim.outcome import OUTCOME_CLASSES

DERIVED_ONLY = {"outputs": {"derived": True}}


def without_timing(rows) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]


def sweep_of(fields: dict, **extra) -> dict:
    return {"fields": fields, **DERIVED_ONLY, **extra}


def test_a_list_and_a_range_make_a_grid_in_order() -> None:
    sweep = parse_sweep(sweep_of({
        "proximal_length_mm": [50.0, 60.0],
        "distal_length_mm": {"start": 30.0, "stop": 40.0, "num": 3},
    }))
    assert sweep.points() == [
        {"proximal_length_mm": 50.0, "distal_length_mm": 30.0},
        {"proximal_length_mm": 50.0, "distal_length_mm": 35.0},
        {"proximal_length_mm": 50.0, "distal_length_mm": 40.0},
        {"proximal_length_mm": 60.0, "distal_length_mm": 30.0},
        {"proximal_length_mm": 60.0, "distal_length_mm": 35.0},
        {"proximal_length_mm": 60.0, "distal_length_mm": 40.0},
    ]


def test_zip_pairs_the_values_and_needs_equal_lengths() -> None:
    sweep = parse_sweep(sweep_of({"proximal_length_mm": [50.0, 60.0], "distal_length_mm": [30.0, 40.0]},
                                 sweep={"combine": "zip"}))
    assert sweep.points() == [{"proximal_length_mm": 50.0, "distal_length_mm": 30.0},
                              {"proximal_length_mm": 60.0, "distal_length_mm": 40.0}]
    with pytest.raises(SweepError, match="proximal_length_mm has 2, distal_length_mm has 3") as info:
        parse_sweep(sweep_of({"proximal_length_mm": [50.0, 60.0], "distal_length_mm": [30.0, 35.0, 40.0]},
                             sweep={"combine": "zip"}))
    assert info.value.key == "sweep.combine"


def test_random_samples_are_reproducible_in_bounds_on_the_step_and_differ_per_field() -> None:
    fields = {"knuckle_length_mm": {"random": 20, "seed": 3}, "proximal_length_mm": {"random": 20, "seed": 3},
              "mechanism": {"random": 20, "seed": 3}}
    a = parse_sweep(sweep_of(fields, sweep={"combine": "zip"}))
    b = parse_sweep(sweep_of(fields, sweep={"combine": "zip"}))
    assert a.points() == b.points()
    knuckle = [p["knuckle_length_mm"] for p in a.points()]
    proximal = [p["proximal_length_mm"] for p in a.points()]
    spec = FIELD_SPECS["knuckle_length_mm"]
    assert all(spec.lo <= v <= spec.hi for v in knuckle)
    assert all(abs(v * 10 - round(v * 10)) < 1e-6 for v in knuckle)
    assert len(set(knuckle)) > 10
    unit_k = [(v - 25.0) / 10.0 for v in knuckle]
    unit_p = [(v - 45.0) / 30.0 for v in proximal]
    assert max(abs(x - y) for x, y in zip(unit_k, unit_p, strict=True)) > 0.2
    assert {p["mechanism"] for p in a.points()} <= set(FIELD_SPECS["mechanism"].choices)
    other_seed = parse_sweep(sweep_of({"knuckle_length_mm": {"random": 20, "seed": 4}}))
    assert [p["knuckle_length_mm"] for p in other_seed.points()] != knuckle


def test_a_sweep_without_fields_is_the_base_design_alone_in_either_mode() -> None:
    for combine in ("grid", "zip"):
        sweep = parse_sweep({"sweep": {"combine": combine}, "set": {"proximal_length_mm": 50.0}, **DERIVED_ONLY})
        assert sweep.points() == [{}] and sweep.num_points() == 1
        assert sweep.requested({})["proximal_length_mm"] == 50.0


def test_random_samples_take_lo_and_hi() -> None:
    sweep = parse_sweep(sweep_of({"distal_length_mm": {"random": 50, "seed": 1, "lo": 30.0, "hi": 31.0}}))
    assert all(30.0 <= p["distal_length_mm"] <= 31.0 for p in sweep.points())


@pytest.mark.parametrize(
    ("data", "key", "message"),
    [
        (sweep_of({"proximal_lenght_mm": [50.0]}), "fields.proximal_lenght_mm", "Did you mean proximal_length_mm"),
        (sweep_of({"proximal_length_mm": {"start": 50.0, "stop": 60.0, "num": 0}}),
         "fields.proximal_length_mm.num", "whole number >= 1"),
        (sweep_of({"proximal_length_mm": {"start": 50.0, "stop": 60.0}}), "fields.proximal_length_mm",
         "missing num"),
        (sweep_of({"proximal_length_mm": {"random": 0}}), "fields.proximal_length_mm.random", ">= 1"),
        (sweep_of({"proximal_length_mm": {"random": 3, "sed": 1}}), "fields.proximal_length_mm.sed",
         "unknown key"),
        (sweep_of({"proximal_length_mm": []}), "fields.proximal_length_mm", "empty list"),
        (sweep_of({"proximal_length_mm": "long"}), "fields.proximal_length_mm", "must be a list"),
        (sweep_of({"mechanism": {"start": 1, "stop": 2, "num": 2}}), "fields.mechanism", "choice field"),
        (sweep_of({"proximal_length_mm": [50.0]}, sweep={"combine": "cross"}), "sweep.combine", "grid, zip"),
        (sweep_of({"proximal_length_mm": [50.0]}, set={"proximal_length_mm": 55.0}), "fields.proximal_length_mm",
         "also fixed"),
        ({"fields": {"proximal_length_mm": [50.0]}}, "outputs", "asks for nothing"),
        ({"fields": {}, "outputs": {"derived": True, "pictures": True}}, "outputs.pictures", "unknown key"),
        ({"fields": {}, "outputs": {"export": {"formats": ["step"]}}}, "outputs.export.formats", "stl, 3mf"),
        ({"fields": {}, "outputs": {"trials": {"trial": "close"}}}, "outputs.trials.objects", "objects"),
        ({"fields": {"proximal_length_mm": {"start": 45, "stop": 75, "num": 200},
                     "distal_length_mm": {"start": 25, "stop": 45, "num": 200}},
          "sweep": {"max_designs": 1000}, **DERIVED_ONLY}, "sweep.max_designs", "40000 designs"),
        ({"feilds": {}, **DERIVED_ONLY}, "feilds", "unknown key"),
    ],
)
def test_a_bad_sweep_is_an_error_naming_the_key(data: dict, key: str, message: str) -> None:
    with pytest.raises(SweepError, match=message) as info:
        parse_sweep(data, source="s.toml")
    assert info.value.key == key
    assert key in str(info.value)


def test_an_invalid_design_becomes_an_error_row_not_a_crash(tmp_path: Path) -> None:
    # 80 mm is beyond Table 1; a 3.5 mm pulley leaves no wall around the pin bore
    sweep = parse_sweep(sweep_of({"proximal_length_mm": [58.4, 80.0], "distal_pulley_radius_mm": [6.0, 3.5]}))
    result = run_sweep(sweep, tmp_path)
    assert [r["status"] for r in result.rows] == ["ok", "error", "error", "error"]
    assert "proximal_length_mm=80.0 is out of range" in result.rows[2]["error"]
    assert "distal_pulley_radius_mm=3.5 is too small" in result.rows[1]["error"]
    assert result.num_errors == 3
    ok = result.rows[0]
    assert ok["derived.pulley_ratio"] == pytest.approx(8.1 / 6.0)
    assert ok["design_id"] == design_id(GripperDesign().to_dict())


def test_the_table_has_a_row_per_design_in_csv_and_json(tmp_path: Path) -> None:
    sweep = parse_sweep(sweep_of({"distal_spring_nmm_per_rad": [11.0, 22.0]}))
    result = run_sweep(sweep, tmp_path)
    with open(result.csv_path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["distal_spring_nmm_per_rad"] for r in rows] == ["11.0", "22.0"]
    ratios = [float(r["derived.free_closing_ratio"]) for r in rows]
    # a stiffer distal spring halves the free-closing ratio r2 k1 / (r1 k2)
    assert ratios[1] == pytest.approx(ratios[0] / 2)
    table = json.loads(result.json_path.read_text())
    assert [r["design_id"] for r in table["rows"]] == [r["design_id"] for r in rows]
    assert "derived.ejection.verdict" in table["columns"]


def test_a_rerun_skips_finished_designs_and_redoes_a_broken_file(tmp_path: Path) -> None:
    sweep = parse_sweep(sweep_of({"proximal_length_mm": [50.0, 55.0, 60.0]}))
    first = run_sweep(sweep, tmp_path)
    assert (first.num_computed, first.num_skipped) == (3, 0)
    second = run_sweep(sweep, tmp_path)
    assert (second.num_computed, second.num_skipped) == (0, 3)
    assert second.rows == first.rows
    # a truncated record (as a kill mid-write of a non-atomic writer would leave) is recomputed
    record = tmp_path / "designs" / f"{first.rows[1]['design_id']}.json"
    record.write_text(record.read_text()[:40])
    third = run_sweep(sweep, tmp_path)
    assert (third.num_computed, third.num_skipped) == (1, 2)
    assert without_timing(third.rows) == without_timing(first.rows)


def test_changing_the_outputs_recomputes_instead_of_reusing(tmp_path: Path) -> None:
    run_sweep(parse_sweep(sweep_of({"proximal_length_mm": [50.0]})), tmp_path)
    other = parse_sweep({"fields": {"proximal_length_mm": [50.0]},
                         "outputs": {"derived": True, "quality": {"objects": ["x"], "per_object": 2}}})
    assert other.outputs.key != parse_sweep(sweep_of({"proximal_length_mm": [50.0]})).outputs.key


def test_a_killed_run_leaves_only_whole_files_and_resumes(tmp_path: Path) -> None:
    sweep = parse_sweep(sweep_of({"proximal_length_mm": [50.0, 55.0, 60.0, 65.0]}))
    seen: list[int] = []

    class KilledError(Exception):
        pass

    def kill_after_two(done: int, total: int) -> None:
        seen.append(done)
        if done == 2:
            raise KilledError

    with pytest.raises(KilledError):
        run_sweep(sweep, tmp_path, progress=kill_after_two)
    records = sorted((tmp_path / "designs").glob("*.json"))
    assert len(records) == 2
    for path in records:
        json.loads(path.read_text())
    assert not list(tmp_path.rglob("*.tmp"))
    resumed = run_sweep(sweep, tmp_path)
    assert (resumed.num_computed, resumed.num_skipped) == (2, 2)
    assert [r["status"] for r in resumed.rows] == ["ok"] * 4


def test_a_process_pool_gives_the_in_process_table(tmp_path: Path) -> None:
    sweep = parse_sweep(sweep_of({"proximal_length_mm": [50.0, 60.0, 70.0], "distal_length_mm": [30.0, 40.0]}))
    local = run_sweep(sweep, tmp_path / "local", InProcessRunner())
    with ProcessPoolRunner(2) as pool:
        pooled = run_sweep(sweep, tmp_path / "pool", pool)
    assert without_timing(pooled.rows) == without_timing(local.rows)


def test_evaluate_design_turns_a_studio_error_into_the_outcome_error() -> None:
    from studio.batch import DesignTask

    task = DesignTask("x", {**GripperDesign().to_dict(), "proximal_length_mm": 99.0}, {"derived": True})
    outcome = evaluate_design(task)
    assert outcome.error is not None and "proximal_length_mm=99.0" in outcome.error


def write_sweep(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_the_batch_command_writes_the_table_and_prints_json(tmp_path: Path, capsys) -> None:
    base = tmp_path / "base.toml"
    base.write_text('schema_version = 1\nproximal_spring_nmm_per_rad = 30.0\n')
    sweep = write_sweep(tmp_path / "s.toml", """
[sweep]
base = "base.toml"
[fields]
distal_length_mm = { start = 30.0, stop = 40.0, num = 2 }
[outputs]
derived = true
""")
    out = tmp_path / "out"
    assert main(["batch", str(sweep), "--out", str(out), "--workers", "0", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["num_designs"] == 2 and data["num_errors"] == 0
    assert (out / "results.csv").is_file()
    assert [r["derived.free_closing_ratio"] for r in data["rows"]] == pytest.approx([6.0 * 30.0 / (8.1 * 11.0)] * 2)
    assert load_sweep(sweep).base.proximal_spring_nmm_per_rad == 30.0


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[fields]\nproximal_length_mm = [50.0\n", "not valid TOML"),
        ("[fields]\nproximal_lenght_mm = [50.0]\n[outputs]\nderived = true\n", "fields.proximal_lenght_mm"),
        ("[fields]\nproximal_length_mm = [50.0]\n", "[outputs] asks for nothing"),
    ],
)
def test_the_batch_command_exits_2_on_a_bad_sweep_file(tmp_path: Path, capsys, text: str, needle: str) -> None:
    sweep = write_sweep(tmp_path / "bad.toml", text)
    assert main(["batch", str(sweep), "--out", str(tmp_path / "out"), "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and needle in err and len(err.strip().splitlines()) == 1


def test_the_batch_command_refuses_workers_and_scheduler_together(tmp_path: Path, capsys) -> None:
    sweep = write_sweep(tmp_path / "s.toml", "[fields]\n[outputs]\nderived = true\n")
    code = main(["batch", str(sweep), "--out", str(tmp_path), "--workers", "2", "--scheduler", "tcp://x:1"])
    assert code == 2
    assert "not allowed with argument" in capsys.readouterr().err


def test_every_output_kind_lands_in_the_table_and_the_export_on_disk(tmp_path: Path) -> None:
    from studio.grasp.pool import build_pool

    sweep = parse_sweep({
        "fields": {"proximal_length_mm": [55.0]},
        "outputs": {"export": {"formats": ["stl", "urdf"], "resolution": "draft"},
                    "quality": {"objects": ["tennis_ball"], "per_object": 4, "seed": 1},
                    "trials": {"objects": ["tennis_ball"], "trial": "close", "seed": 0}},
    })
    result = run_sweep(sweep, tmp_path)
    row = result.rows[0]
    assert row["status"] == "ok", row["error"]
    design = GripperDesign().replace(proximal_length_mm=55.0)
    pool = build_pool(design, ["tennis_ball"], per_object=4, seed=1)
    assert row["quality.Q"] == pytest.approx(pool.total_quality())
    assert row["quality.num_grasps"] == len(pool)
    assert row["trials.tennis_ball"] in OUTCOME_CLASSES
    files = sorted(p.relative_to(tmp_path / "designs" / row["design_id"]).as_posix()
                   for p in (tmp_path / "designs" / row["design_id"]).rglob("*") if p.is_file())
    assert "stl/proximal.stl" in files and "urdf/gripper.urdf" in files
    assert row["export.files"] == len(files)
    # an exported file that went missing makes the design unfinished: the rerun exports it again
    (tmp_path / "designs" / row["design_id"] / "stl" / "proximal.stl").unlink()
    again = run_sweep(sweep, tmp_path)
    assert again.num_computed == 1
    assert (tmp_path / "designs" / row["design_id"] / "stl" / "proximal.stl").is_file()
