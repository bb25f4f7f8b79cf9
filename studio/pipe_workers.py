"""PipeWorkers: a few worker processes for short jobs whose latency counts, each on its own pipe.

`studio.engine.ProcessPoolRunner` (concurrent.futures) moves every job through two helper
threads of the calling process (the feeder and the result manager) and every result through a
third. Each needs the interpreter lock; in a server whose tabs' threads hold it most of the time,
those hand-offs made the round trip of a 17 ms part build 46 ms (`studio serve`, 10 tabs
dragging). Here the thread that asks sends the job down a free worker's pipe and waits on it; the
result comes back to that thread and nowhere else.

Workers start like the engine's (fork server, `studio.engine.WORKER_THREAD_ENV`, ending with the
process that started them). A worker that dies takes its job with it: the call raises EngineError
and the worker is started again for the next one.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import queue
import signal
import threading
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection, wait
from typing import Any, TypeVar

from studio.engine import EngineError, start_worker, worker_environment

T = TypeVar("T")
R = TypeVar("R")


def _serve(conn: Connection, driver_pid: int) -> None:
    """A worker's loop: run `fn(item)` for every (fn, item) received, send (True, result) or (False, error)."""
    start_worker(driver_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's to handle; it closes the pipe
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        fn, item = job
        try:
            reply: tuple[bool, Any] = (True, fn(item))
        except Exception as exc:  # the caller re-raises it
            reply = (False, exc)
        try:
            conn.send(reply)
        except Exception as exc:  # an unpicklable result or error: say so in a form that pickles
            conn.send((False, EngineError(f"a worker's reply could not be sent back: {exc}")))


class _Worker:
    def __init__(self, ctx: Any) -> None:
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_serve, args=(child, os.getpid()), name="studio-pipe-worker", daemon=True)
        with worker_environment():
            self.process.start()
        child.close()

    def stop(self, timeout_s: float = 2.0) -> None:
        with contextlib.suppress(OSError, ValueError):
            self.conn.send(None)
        self.process.join(timeout_s)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(timeout_s)
        self.conn.close()


class PipeWorkers:
    """`processes` worker processes, started at once; `map` runs jobs on the free ones.

    Args:
        processes: worker processes (>= 1).
    """

    def __init__(self, processes: int) -> None:
        if processes < 1:
            raise EngineError(f"worker processes = {processes}: allowed is a whole number >= 1")
        methods = multiprocessing.get_all_start_methods()
        self._ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        self._free: queue.SimpleQueue[_Worker] = queue.SimpleQueue()
        self._all: list[_Worker] = []
        self._lock = threading.Lock()
        self._closed = False
        for _ in range(processes):
            self._add()

    def _add(self) -> None:
        worker = _Worker(self._ctx)
        with self._lock:
            self._all.append(worker)
        self._free.put(worker)

    def map(self, fn: Callable[[T], R], items: Sequence[T]) -> list[R]:
        """`[fn(x) for x in items]`, in order, on one free worker or more (waits for the first to be free)."""
        items = list(items)
        if not items:
            return []
        if self._closed:
            raise EngineError("the worker processes were closed")
        held = [self._free.get()]
        while len(held) < len(items):
            try:
                held.append(self._free.get_nowait())
            except queue.Empty:
                break
        results: list[Any] = [None] * len(items)
        errors: list[BaseException] = []
        todo = list(range(len(items)))
        busy: dict[Connection, tuple[_Worker, int]] = {}
        dead: list[_Worker] = []

        def start(worker: _Worker) -> None:
            i = todo.pop(0)
            try:
                worker.conn.send((fn, items[i]))
            except OSError as exc:
                dead.append(worker)
                errors.append(EngineError(f"a worker process is gone ({exc!r}); it is started again for the next job"))
                return
            busy[worker.conn] = (worker, i)

        try:
            for worker in held:
                if todo:
                    start(worker)
            while busy:
                for ready in wait(list(busy)):
                    worker, i = busy.pop(ready)  # type: ignore[call-overload]
                    try:
                        ok, value = worker.conn.recv()
                    except (EOFError, OSError) as exc:
                        dead.append(worker)
                        errors.append(EngineError(f"a worker process died while evaluating item {i} ({exc!r}); "
                                                  "it is started again for the next job"))
                        continue
                    if ok:
                        results[i] = value
                    else:
                        errors.append(value)
                    if todo and not errors:
                        start(worker)
        finally:
            # a worker whose reply is still due (an interrupted wait) would hand it to the next caller: replaced
            out_of_step = {id(w) for w, _ in busy.values()} | {id(w) for w in dead}
            for worker in held:
                if id(worker) in out_of_step:
                    self._replace(worker)
                else:
                    self._free.put(worker)
        if errors:
            raise errors[0]
        return results

    def _replace(self, worker: _Worker) -> None:
        with self._lock:
            if worker in self._all:
                self._all.remove(worker)
        worker.stop(0.1)
        if not self._closed:
            self._add()

    def close(self) -> None:
        """Stop every worker (idempotent)."""
        self._closed = True
        with self._lock:
            workers, self._all = self._all, []
        for worker in workers:
            worker.stop()
