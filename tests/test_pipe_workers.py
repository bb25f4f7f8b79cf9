"""PipeWorkers (the CAD pool's processes) and one-thread geometry in worker processes."""

from __future__ import annotations

import os
import subprocess
import sys
import threading

import pytest

from cad.primitive import GEOMETRY_THREADS_ENV
from studio.engine import EngineError
from studio.pipe_workers import PipeWorkers


def square_with_pid(x: int) -> tuple[int, int]:
    return x * x, os.getpid()


def geometry_env(_: int) -> str | None:
    return os.environ.get(GEOMETRY_THREADS_ENV)  # studio.engine.WORKER_THREAD_ENV spells it out: they must agree


def die_on_three(x: int) -> int:
    if x == 3:
        os._exit(13)
    return x


def fail_on_three(x: int) -> int:
    if x == 3:
        raise ValueError("three is not allowed")
    return x


@pytest.fixture(scope="module")
def workers():
    w = PipeWorkers(2)
    yield w
    w.close()


def test_results_come_back_in_order_from_other_processes(workers):
    out = workers.map(square_with_pid, range(7))
    assert [v for v, _ in out] == [x * x for x in range(7)]
    assert os.getpid() not in {pid for _, pid in out}
    assert workers.map(square_with_pid, []) == []


def test_many_threads_share_the_workers_and_each_gets_its_own_results(workers):
    got: dict[int, list[int]] = {}

    def ask(k: int) -> None:
        got[k] = [v for v, _ in workers.map(square_with_pid, range(k, k + 5))]

    threads = [threading.Thread(target=ask, args=(k,)) for k in range(0, 60, 10)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert got == {k: [x * x for x in range(k, k + 5)] for k in range(0, 60, 10)}


def test_a_job_error_reaches_the_caller_and_the_workers_stay_usable(workers):
    with pytest.raises(ValueError, match="three"):
        workers.map(fail_on_three, range(6))
    assert workers.map(fail_on_three, [1, 2]) == [1, 2]


def test_a_dead_worker_is_a_clear_error_and_is_started_again(workers):
    with pytest.raises(EngineError, match="worker process died while evaluating item"):
        workers.map(die_on_three, [3])
    assert workers.map(die_on_three, [1, 2, 4, 5]) == [1, 2, 4, 5]


def test_workers_compute_geometry_on_one_thread(workers):
    assert set(workers.map(geometry_env, range(4))) == {"1"}


def test_a_pool_needs_a_process_and_a_closed_one_refuses_jobs():
    with pytest.raises(EngineError, match="worker processes = 0"):
        PipeWorkers(0)
    w = PipeWorkers(1)
    w.close()
    w.close()
    with pytest.raises(EngineError, match="closed"):
        w.map(square_with_pid, [1])


_THREADS_AFTER_GEOMETRY = """
import os
import cad.part as P
from studio.design import GripperDesign
before = len(os.listdir('/proc/self/task'))
for i in range(3):
    P.BUILDERS['palm'](GripperDesign(), 'draft')
print(before, len(os.listdir('/proc/self/task')))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux") or len(os.sched_getaffinity(0)) < 2,
                    reason="needs Linux's /proc and two CPUs")
def test_with_the_variable_set_no_thread_is_started_for_the_solids():
    def threads(value: str) -> tuple[int, int]:
        env = {**os.environ, GEOMETRY_THREADS_ENV: value, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
        done = subprocess.run([sys.executable, "-c", _THREADS_AFTER_GEOMETRY], env=env, capture_output=True,
                              text=True, check=True)
        before, after = map(int, done.stdout.split()[-2:])
        return before, after

    before, after = threads("1")
    assert after == before  # the solids were computed on the calling thread alone
    before, after = threads("0")
    assert after > before  # manifold3d's own pool started a helper
