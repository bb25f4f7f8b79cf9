"""The execution engine: in-process, local process pool and Dask give the same ordered results."""

from __future__ import annotations

import math
import os

import pytest

from studio.engine import (
    DaskRunner,
    EngineError,
    InProcessRunner,
    ProcessPoolRunner,
    make_runner,
)
from studio.errors import JobCancelledError


def slow_square_with_pid(x: int) -> tuple[int, int]:
    """A pure function whose later items finish first on a pool (to catch reordering)."""
    total = 0.0
    for i in range((20 - x) * 2000):
        total += math.sin(i)
    return x * x, os.getpid()


def thread_env(_: int) -> tuple[str | None, str | None]:
    return os.environ.get("OPENBLAS_NUM_THREADS"), os.environ.get("OMP_NUM_THREADS")


def die_on_three(x: int) -> int:
    if x == 3:
        os._exit(13)  # a crash in native code looks like this to the parent
    return x


def fail_on_three(x: int) -> int:
    if x == 3:
        raise ValueError("three is not allowed")
    return x


def test_in_process_runner_maps_in_order_and_reports_progress() -> None:
    calls: list[tuple[int, int]] = []
    with InProcessRunner() as runner:
        out = runner.map(slow_square_with_pid, range(5), progress=lambda d, t: calls.append((d, t)))
    assert [v for v, _ in out] == [0, 1, 4, 9, 16]
    assert {pid for _, pid in out} == {os.getpid()}
    assert calls == [(1, 5), (2, 5), (3, 5), (4, 5), (5, 5)]


def test_process_pool_keeps_item_order_and_uses_other_processes() -> None:
    with ProcessPoolRunner(2) as runner:
        out = runner.map(slow_square_with_pid, range(12))
        again = runner.map(slow_square_with_pid, range(3))
    assert [v for v, _ in out] == [x * x for x in range(12)]
    assert os.getpid() not in {pid for _, pid in out}
    assert [v for v, _ in again] == [0, 1, 4]


def test_pool_workers_run_single_threaded_blas_and_the_parent_environment_is_untouched(monkeypatch) -> None:
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    with ProcessPoolRunner(2) as runner:
        assert set(runner.map(thread_env, range(4))) == {("1", "1")}
    assert "OPENBLAS_NUM_THREADS" not in os.environ and "OMP_NUM_THREADS" not in os.environ


def test_process_pool_never_forks() -> None:
    runner = ProcessPoolRunner(2)
    assert runner.context in ("forkserver", "spawn")
    with pytest.raises(EngineError, match="fork"):
        ProcessPoolRunner(2, context="fork")


def test_a_worker_exception_reaches_the_caller() -> None:
    with ProcessPoolRunner(2) as runner, pytest.raises(ValueError, match="three"):
        runner.map(fail_on_three, range(6))


def test_a_dead_worker_is_a_clear_error_and_the_pool_recovers() -> None:
    with ProcessPoolRunner(2) as runner:
        with pytest.raises(EngineError, match="worker process died"):
            runner.map(die_on_three, range(6))
        assert runner.map(die_on_three, [1, 2]) == [1, 2]


def test_progress_callback_can_cancel_a_pool_job() -> None:
    seen: list[int] = []

    def progress(done: int, total: int) -> None:
        seen.append(done)
        if done == 2:
            raise JobCancelledError("stop")

    with ProcessPoolRunner(2) as runner:
        with pytest.raises(JobCancelledError):
            runner.map(slow_square_with_pid, range(40), progress=progress)
        # the pool stays usable after a cancelled job
        assert [v for v, _ in runner.map(slow_square_with_pid, [2, 3])] == [4, 9]
    assert seen == [1, 2]


def test_make_runner_chooses_the_backend_from_the_options() -> None:
    assert isinstance(make_runner(0), InProcessRunner)
    assert isinstance(make_runner(1), InProcessRunner)
    pool = make_runner(2)
    assert isinstance(pool, ProcessPoolRunner) and pool.workers == 2
    pool.close()
    with pytest.raises(EngineError, match="not both"):
        make_runner(2, scheduler="tcp://127.0.0.1:1")
    with pytest.raises(EngineError, match="workers=-1"):
        make_runner(-1)



def test_dask_cluster_with_two_workers_gives_the_local_results(dask_cluster) -> None:
    with InProcessRunner() as local:
        expected = [v for v, _ in local.map(slow_square_with_pid, range(10))]
    progress: list[int] = []
    with make_runner(scheduler=dask_cluster.scheduler_address) as runner:
        assert isinstance(runner, DaskRunner) and runner.workers == 2
        out = runner.map(slow_square_with_pid, range(10), progress=lambda d, t: progress.append(d))
    assert [v for v, _ in out] == expected
    assert len({pid for _, pid in out}) >= 1 and os.getpid() not in {pid for _, pid in out}
    assert progress == list(range(1, 11))


def test_an_unreachable_scheduler_is_a_clear_error() -> None:
    pytest.importorskip("distributed")
    with pytest.raises(EngineError, match="cannot reach the Dask scheduler"):
        DaskRunner("tcp://127.0.0.1:9", timeout_s=1.0)
