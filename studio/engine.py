"""Where many independent evaluations run: in-process, a local process pool, or a Dask cluster.

One interface, `Runner.map(fn, items, progress)`, for every batch job (candidate designs, grasp
pools, sweep points). Results come back in the order of `items` whatever finished first, so a
caller that keeps its randomness in the driver and sends workers pure functions of their inputs
gets the same answer with one worker, two workers or a cluster. This module is the only place
that imports dask; it does so lazily, so the core runs without the optional `dask` extra.

* `InProcessRunner` (workers 0 or 1): a plain loop, for tests, debugging and tiny jobs.
* `ProcessPoolRunner` (the default): `concurrent.futures.ProcessPoolExecutor` with a
  `forkserver` (or `spawn`) context; never `fork`, because a forked child would inherit the
  parent's pybullet client, viser server threads and locks. Worker processes start with one
  BLAS/OpenMP thread and one geometry thread each (`WORKER_THREAD_ENV`, as Dask's nanny does for
  its workers), so that N workers on N cores do not oversubscribe them with each worker's own pool.
* `DaskRunner` (`scheduler="tcp://host:8786"`): `distributed.Client(address)` on an existing
  cluster; the cluster's workers need this package installed.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any, Protocol, TypeVar

from studio.errors import StudioError

T = TypeVar("T")
R = TypeVar("R")

#: `progress(done, total)` after each finished item; it may raise (e.g. JobCancelledError) to stop.
Progress = Callable[[int, int], None]

#: Environment of newly started worker processes (a value the user has set is kept).
#: Also one thread for manifold3d's solids (cad.primitive.GEOMETRY_THREADS_ENV, read when cad is imported).
WORKER_THREAD_ENV: dict[str, str] = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                                     "STUDIO_GEOMETRY_THREADS": "1"}


@contextmanager
def worker_environment() -> Iterator[None]:
    """Set `WORKER_THREAD_ENV` (where unset) while worker processes are started, then restore."""
    saved = {k: os.environ.get(k) for k in WORKER_THREAD_ENV}
    for k, v in WORKER_THREAD_ENV.items():
        os.environ.setdefault(k, v)
    try:
        yield
    finally:
        for k, old in saved.items():
            if old is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = old


#: How often a worker checks that the process that started the pool is still alive.
WATCH_INTERVAL_S = 0.5

_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _process_alive(pid: int) -> bool:
    """True while `pid` runs (a zombie, killed and not yet reaped, counts as gone)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            state = fh.read().rsplit(b")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True  # no /proc (not Linux): the signal test above is all there is
    return state not in (b"Z", b"X")


def _watch_driver(driver_pid: int, parent_pid: int) -> None:
    while True:
        time.sleep(WATCH_INTERVAL_S)
        if os.getppid() != parent_pid or not _process_alive(driver_pid):
            os._exit(1)  # the driver is gone (even by SIGKILL): nobody will read this worker's results


def start_worker(driver_pid: int) -> None:
    """Initializer of every pool worker: end the worker soon after the driving process dies.

    On Linux the kernel sends SIGKILL when the worker's parent (the fork server) exits
    (PR_SET_PDEATHSIG); everywhere, a daemon thread checks the driver's pid every
    `WATCH_INTERVAL_S`, so a `kill -9` of `studio batch` leaves no worker behind.
    """
    parent_pid = os.getppid()
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):  # no prctl: the thread below remains
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        if os.getppid() != parent_pid:  # pragma: no cover - the parent died before prctl took effect
            os._exit(1)
    threading.Thread(target=_watch_driver, args=(driver_pid, parent_pid), name="studio-driver-watch",
                     daemon=True).start()


class EngineError(StudioError):
    """The execution backend could not be set up (names the option and what is allowed)."""


class Runner(Protocol):
    """Runs a pure function over many items; see the module docstring for the backends."""

    #: How many evaluations run at once (1 for the in-process runner).
    workers: int
    #: Short human description, e.g. "2 local processes" or "dask tcp://10.0.0.2:8786".
    description: str

    def map(self, fn: Callable[[T], R], items: Iterable[T], progress: Progress | None = None) -> list[R]:
        """`[fn(x) for x in items]`, in order; `progress(done, total)` after each one."""
        ...

    def imap(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[tuple[int, R]]:
        """Yield `(index, fn(items[index]))` as each finishes (any order); for incremental saving."""
        ...

    def close(self) -> None:
        """Release the workers (idempotent)."""
        ...

    def __enter__(self) -> Runner: ...

    def __exit__(self, *exc: object) -> None: ...


class _RunnerBase:
    workers: int = 1
    description: str = ""

    def map(self, fn: Callable[[T], R], items: Iterable[T], progress: Progress | None = None) -> list[R]:
        seq = list(items)
        out: list[Any] = [None] * len(seq)
        done = 0
        results = self.imap(fn, seq)
        try:
            for index, value in results:
                out[index] = value
                done += 1
                if progress is not None:
                    progress(done, len(seq))
        finally:
            close = getattr(results, "close", None)
            if close is not None:
                close()
        return out

    def imap(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[tuple[int, R]]:
        raise NotImplementedError

    def close(self) -> None:
        return None

    def __enter__(self) -> Any:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.description}>"


class InProcessRunner(_RunnerBase):
    """Evaluate in the calling process, one item after another."""

    def __init__(self) -> None:
        self.workers = 1
        self.description = "in-process"

    def imap(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[tuple[int, R]]:
        for index, item in enumerate(items):
            yield index, fn(item)


class ProcessPoolRunner(_RunnerBase):
    """A local pool of worker processes, started on first use and kept until `close()`.

    Args:
        workers: number of processes (>= 1).
        context: multiprocessing start method, "forkserver" (default on Linux) or "spawn".
    """

    def __init__(self, workers: int, context: str | None = None) -> None:
        if workers < 1:
            raise EngineError(f"workers={workers} is not allowed for a process pool; allowed: >= 1")
        methods = multiprocessing.get_all_start_methods()
        method = context or ("forkserver" if "forkserver" in methods else "spawn")
        if method not in ("forkserver", "spawn") or method not in methods:
            allowed = ", ".join(m for m in methods if m != "fork")
            raise EngineError(f"process start method {method!r} is not allowed; allowed: {allowed}")
        self.workers = workers
        self.context = method
        self.description = f"{workers} local process{'es' if workers > 1 else ''} ({method})"
        self._pool: ProcessPoolExecutor | None = None

    def _executor(self) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers, mp_context=multiprocessing.get_context(self.context),
                initializer=start_worker, initargs=(os.getpid(),),
            )
        return self._pool

    def imap(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[tuple[int, R]]:
        seq = list(items)
        if not seq:
            return
        pool = self._executor()
        # Keep a bounded window in flight: cancelling a half-done job then frees workers quickly
        # and the parent never holds every pickled item at once.
        window = 4 * self.workers
        pending: dict[Future[Any], int] = {}
        next_index = 0
        try:
            while next_index < len(seq) or pending:
                while next_index < len(seq) and len(pending) < window:
                    # submit() starts missing worker processes (and the fork server) synchronously
                    with worker_environment():
                        pending[pool.submit(fn, seq[next_index])] = next_index
                    next_index += 1
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in sorted(finished, key=pending.__getitem__):
                    index = pending.pop(fut)
                    try:
                        value = fut.result()
                    except BrokenProcessPool as exc:
                        self._discard_pool()
                        raise EngineError(f"a worker process died while evaluating item {index} ({exc}); "
                                          "the pool will be restarted on the next job") from None
                    yield index, value
        finally:
            for fut in pending:
                fut.cancel()

    def _discard_pool(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class DaskRunner(_RunnerBase):
    """Evaluate on an existing Dask distributed cluster.

    Args:
        address: the scheduler's address, e.g. "tcp://127.0.0.1:8786"; or an existing
            `distributed.Client` (then `close()` leaves it open).
        timeout_s: how long to wait for the scheduler to answer.
    """

    def __init__(self, address: Any, timeout_s: float = 10.0) -> None:
        try:
            import distributed
        except ImportError:
            raise EngineError(
                "scheduler given but dask is not installed; install the optional extra: "
                "pip install 'gripper-studio[dask]'"
            ) from None
        self._owns_client = isinstance(address, str)
        if self._owns_client:
            try:
                self._client = distributed.Client(address, timeout=f"{timeout_s}s")
            except (OSError, TimeoutError) as exc:
                raise EngineError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None
        else:
            self._client = address
        self.address = str(self._client.scheduler.address)
        info = self._client.scheduler_info()
        self.workers = max(1, sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values()))
        self.description = f"dask {self.address} ({self.workers} worker threads)"

    def imap(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[tuple[int, R]]:
        from distributed import as_completed

        seq = list(items)
        if not seq:
            return
        # pure=False: never reuse a result cached under the same key from another caller's job.
        futures = self._client.map(fn, seq, pure=False)
        index_of = {fut.key: i for i, fut in enumerate(futures)}
        try:
            for fut in as_completed(futures):
                yield index_of[fut.key], fut.result()
        finally:
            self._client.cancel(futures)

    def close(self) -> None:
        if self._owns_client and self._client is not None:
            self._client.close()
            self._owns_client = False


def default_workers() -> int:
    """The default pool size: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def make_runner(workers: int | None = None, scheduler: str | None = None) -> Runner:
    """The runner for `--workers N` / `--scheduler ADDRESS`.

    Args:
        workers: 0 or 1 runs in-process; N >= 2 a local pool of N processes; None the default
            (a pool with one process per available CPU, or in-process on a 1-CPU machine).
        scheduler: address of an existing Dask scheduler; excludes `workers`.

    Returns:
        A runner; use it as a context manager so its workers are released.

    Raises:
        EngineError: both options given, a negative worker count, or dask missing.
    """
    if scheduler is not None:
        if workers is not None:
            raise EngineError("give either workers or a scheduler address, not both")
        return DaskRunner(scheduler)
    if workers is None:
        workers = default_workers()
    if workers < 0:
        raise EngineError(f"workers={workers} is not allowed; allowed: 0 or 1 (in-process) or more")
    if workers <= 1:
        return InProcessRunner()
    return ProcessPoolRunner(workers)
