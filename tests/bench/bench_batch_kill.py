"""How long the workers, fork server and resource tracker of `studio batch --workers 2` outlive a kill -9
of the driver. Prints one figure per run. Usage: .venv/bin/python tests/bench/bench_batch_kill.py [RUNS]"""

from __future__ import annotations

import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SWEEP = ('[fields]\nproximal_length_mm = { start = 45.0, stop = 75.0, num = 400 }\n'
         '[outputs]\nexport = { formats = ["stl"], resolution = "draft" }\n')


def _children(pid: int) -> set[int]:
    out = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.add(int(entry.name))
            except (OSError, IndexError, ValueError):
                pass
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except OSError:
        return False


def run_once(folder: Path) -> tuple[int, float]:
    sweep = folder / "sweep.toml"
    sweep.write_text(SWEEP)
    driver = subprocess.Popen([sys.executable, "-m", "studio.cli", "batch", str(sweep), "--workers", "2",
                               "--json", "--out", str(folder / "out")], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    procs: set[int] = set()
    while len(procs) < 4 and driver.poll() is None:  # fork server, resource tracker, two workers
        helpers = _children(driver.pid)
        procs = helpers | {w for h in helpers for w in _children(h)}
        time.sleep(0.05)
    time.sleep(2.0)  # let the workers take designs
    driver.send_signal(signal.SIGKILL)
    t0 = time.perf_counter()
    driver.wait()
    while any(_alive(p) for p in procs) and time.perf_counter() - t0 < 120:
        time.sleep(0.01)
    return len(procs), time.perf_counter() - t0


if __name__ == "__main__":
    for i in range(int(sys.argv[1]) if len(sys.argv) > 1 else 3):
        with tempfile.TemporaryDirectory() as tmp:
            n, seconds = run_once(Path(tmp))
            print(f"run {i + 1}: {n} helper processes all gone {seconds:.2f} s after kill -9 of the driver")
