"""Bad options exit 2 with one line and the reason, instead of hanging or printing a traceback."""

from __future__ import annotations

import subprocess
import sys

import pytest

from studio.cli import main


@pytest.mark.parametrize(("argv", "needle"), [
    (["serve", "--port", "99999"], "out of range; allowed: 0 to 65535"),
    (["serve", "--port", "-1"], "out of range; allowed: 0 to 65535"),
    (["serve", "--port", "http"], "not a port number"),
    (["serve", "--host", "8.8.8.8", "--port", "0"], "cannot listen there"),
    (["serve", "--host", "no-such-host.invalid", "--port", "0"], "cannot resolve"),
    (["serve", "--cad-processes", "-1"], "out of range; allowed: 0 to 64"),
    (["serve", "--cad-processes", "two"], "not a whole number"),
    (["compare", "--mechanisms", ","], "names no mechanism"),
    (["compare", "--objects", " , "], "names no object"),
    (["simulate", "--object", "mug", "--seed", "-1"], "out of range; allowed: 0 to 4294967295"),
    (["simulate", "--object", "mug", "--seed", str(2**32)], "out of range"),
    (["plan", "--seed", "-1"], "out of range"),
    (["optimise", "--seed", "-3"], "out of range"),
    (["compare", "--seed", "x"], "not a whole number"),
])
def test_a_bad_option_is_one_line_and_exit_2(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert needle in err


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=300)


def test_importing_and_connecting_the_physics_prints_no_banner_on_either_output():
    done = _run("-c", "from studio.sim.world import World; World()")
    assert done.returncode == 0 and done.stdout == "" and done.stderr == ""


def test_a_simulate_error_is_exactly_one_line_on_stdout_and_stderr_together():
    done = subprocess.run([sys.executable, "-m", "studio.cli", "simulate", "--object", "no_such_thing"],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=300)
    assert done.returncode == 2
    assert done.stdout.count("\n") == 1 and done.stdout.startswith("error: "), done.stdout


def test_a_simulate_error_after_the_physics_loaded_is_one_line(tmp_path):
    script = ("import studio.sim.world, sys\nfrom studio.cli import main\n"
              "sys.exit(main(['simulate', '--object', 'mug', '--set', 'sensor_resolution_bits=inf']))")
    done = subprocess.run([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          text=True, timeout=300)
    assert done.returncode == 2
    assert done.stdout == "error: sensor_resolution_bits=inf is out of range; allowed: 8 to 16\n"
