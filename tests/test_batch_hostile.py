"""Sweeps under hostile values: error rows instead of aborts, counts refused before allocating, and no
worker left running after the driver is killed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from studio.batch import SweepError, load_sweep, parse_sweep, run_sweep
from studio.cli import main


def test_one_infinite_value_is_an_error_row_while_the_rest_complete(tmp_path: Path) -> None:
    sweep = parse_sweep({"fields": {"sensor_resolution_bits": [10, float("inf"), 12, float("nan"), 10**400]},
                         "outputs": {"derived": True}})
    result = run_sweep(sweep, tmp_path)
    status = [r["status"] for r in result.rows]
    assert status == ["ok", "error", "ok", "error", "error"]
    assert "out of range" in result.rows[1]["error"] and len(result.rows[4]["error"]) < 300


def test_the_batch_command_turns_an_inf_value_into_an_error_row(tmp_path: Path, capsys) -> None:
    sweep = tmp_path / "s.toml"
    sweep.write_text("[fields]\nsensor_resolution_bits = [10, inf, 12]\n[outputs]\nderived = true\n")
    assert main(["batch", str(sweep), "--workers", "0", "--out", str(tmp_path / "out"), "--json"]) == 0
    out = capsys.readouterr().out
    assert '"num_errors": 1' in out


_PARSE_BILLION = textwrap.dedent("""
    import resource, sys
    resource.setrlimit(resource.RLIMIT_AS, (2 * 1024**3, 2 * 1024**3))  # a regression fails, not the machine
    from studio.batch import SweepError, parse_sweep
    spec = {"num": {"start": 10.0, "stop": 12.0, "num": 1_000_000_000}, "random": {"random": 1_000_000_000}}
    try:
        parse_sweep({"fields": {"proximal_length_mm": spec[sys.argv[1]]}, "outputs": {"derived": True}})
    except SweepError as exc:
        print(exc.key, "|", exc)
""")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="bounds the memory with RLIMIT_AS")
@pytest.mark.parametrize("kind", ["num", "random"])
def test_a_billion_values_are_refused_before_anything_is_allocated(kind) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-c", _PARSE_BILLION, kind], capture_output=True, text=True,
                          timeout=300, env=env)
    assert done.returncode == 0, done.stderr[-500:]
    key, _, message = done.stdout.partition(" | ")
    assert key.startswith("fields.proximal_length_mm") and "max_designs=10000" in message


@pytest.mark.parametrize(("spec", "needle"), [
    ({"start": float("inf"), "stop": 12.0, "num": 3}, "not a finite number"),
    ({"start": 10.0, "stop": float("nan"), "num": 3}, "not a finite number"),
    ({"random": 3, "lo": float("-inf")}, "not a finite number"),
    ({"random": 3, "lo": 8.2, "hi": 8.7}, "no usable whole numbers"),
    ({"random": 3, "seed": 10**400}, "seed="),
])
def test_non_finite_range_ends_are_a_sweep_error(spec, needle) -> None:
    with pytest.raises(SweepError, match=needle):
        parse_sweep({"fields": {"sensor_resolution_bits": spec}, "outputs": {"derived": True}})


def test_max_designs_has_a_ceiling() -> None:
    with pytest.raises(SweepError, match="from 1 to 1000000"):
        parse_sweep({"sweep": {"max_designs": 10**12}, "fields": {}, "outputs": {"derived": True}})


def test_a_sweep_file_that_is_a_fifo_is_refused_without_blocking(tmp_path: Path, fifo_reader) -> None:
    fifo = tmp_path / "sweep.toml"
    os.mkfifo(fifo)
    error = fifo_reader(fifo, load_sweep)
    assert isinstance(error, SweepError) and "FIFO" in str(error)


def test_a_sweep_file_nested_deeply_is_a_sweep_error(tmp_path: Path) -> None:
    path = tmp_path / "sweep.toml"
    path.write_text("[fields]\nproximal_length_mm = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(SweepError, match="nested too deeply"):
        load_sweep(path)


_DRIVER = textwrap.dedent("""
    import sys
    from studio.batch import parse_sweep, run_sweep
    from studio.engine import ProcessPoolRunner

    def slow_progress(done, total):
        print("progress", done, flush=True)

    sweep = parse_sweep({"fields": {"proximal_length_mm": {"start": 45.0, "stop": 75.0, "num": 400}},
                         "outputs": {"export": {"formats": ["stl"], "resolution": "draft"}}})
    with ProcessPoolRunner(2) as runner:
        run_sweep(sweep, sys.argv[1], runner, progress=slow_progress)
""")


def _children_of(pid: int) -> set[int]:
    out = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[1]) == pid:
            out.add(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc to find the workers")
def test_killing_a_two_worker_batch_leaves_no_worker_running(tmp_path: Path) -> None:
    driver = subprocess.Popen([sys.executable, "-c", _DRIVER, str(tmp_path / "out")], stdout=subprocess.PIPE,
                              text=True)
    try:
        assert driver.stdout is not None
        while "progress" not in driver.stdout.readline():  # the workers have started and answered
            assert driver.poll() is None, "the driver ended before the kill"
        helpers = _children_of(driver.pid)  # fork server and resource tracker
        workers = {w for h in helpers for w in _children_of(h)}
        assert len(workers) >= 2, (helpers, workers)
    finally:
        driver.send_signal(signal.SIGKILL)
        driver.wait(timeout=60)
    left = helpers | workers
    deadline = time.monotonic() + 60  # a bound on waiting, not a measured time: the watch checks every 0.5 s
    while time.monotonic() < deadline and any(_alive(p) for p in left):
        time.sleep(0.1)
    assert not [p for p in left if _alive(p)], "processes left running after the driver was killed"
