"""SessionWorker: the one thread that runs a tab's Session calls, latest-wins per job key.

FairGate: the turns of all tabs' short interactive jobs, so that one busy tab cannot starve another.
"""

from __future__ import annotations

import contextlib
import threading
import time
import traceback
from collections import OrderedDict
from collections.abc import Callable, Collection, Iterator

ErrorHandler = Callable[[str, BaseException], None]


class FairGate:
    """Lets at most `slots` jobs run at once across all tabs, the least recently served tab first.

    Without it every tab's worker thread competes for the interpreter at once: with ten tabs
    rebuilding non-stop, an eleventh tab's rebuild runs at a tenth of the speed. With it a job runs
    alone (or beside `slots - 1` others) and a tab waits for at most one turn of every other busy
    tab, each of which holds a single latest-wins job (see SessionWorker).

    Args:
        slots: jobs that may run at once (about the machine's cores).
    """

    def __init__(self, slots: int = 2) -> None:
        if slots < 1:
            raise ValueError(f"slots = {slots}: allowed is a whole number >= 1")
        self.slots = slots
        self._cv = threading.Condition()
        self._free = slots
        self._waiting: dict[int, float] = {}  # owner -> when it was last served
        self._served: dict[int, float] = {}

    @contextlib.contextmanager
    def turn(self, owner: int) -> Iterator[None]:
        """Hold a slot for the duration of the block, once every tab served longer ago has had one."""
        with self._cv:
            self._waiting[owner] = self._served.get(owner, 0.0)
            self._cv.wait_for(lambda: self._free > 0 and min(self._waiting, key=self._waiting.__getitem__) == owner)
            del self._waiting[owner]
            self._free -= 1
        try:
            yield
        finally:
            with self._cv:
                self._free += 1
                self._served[owner] = time.monotonic()
                self._cv.notify_all()

    def contended(self) -> bool:
        """Whether some tab is waiting for a turn now (the CPU is short: a drag then shows coarser meshes)."""
        with self._cv:
            return bool(self._waiting)

    def forget(self, owner: int) -> None:
        with self._cv:
            self._served.pop(owner, None)


class SessionWorker:
    """Runs jobs one at a time on a single daemon thread.

    A job submitted under a key that is still waiting replaces the waiting one (latest wins), so a
    fast slider drag cannot queue a backlog of rebuilds. Jobs with different keys run in the order
    they were last submitted. An exception in a job goes to `on_error`, never kills the thread.

    A job can also be due later (`submit_after`); submitting it again moves its time (a debounce).

    Args:
        name: thread name (for debugging).
        on_error: called on the worker thread with the job key and the exception.
        gate: the server's FairGate; jobs whose key is in `gated` run in a turn of it.
        gated: the keys of short interactive jobs (long jobs such as a simulation must not hold a turn).
        pace: called before a gated job waits for its turn (the tab waits there until its last frame
            was taken to send, so it never queues a backlog of frames).
    """

    def __init__(self, name: str, on_error: ErrorHandler, gate: FairGate | None = None,
                 gated: Collection[str] = (), pace: Callable[[], object] | None = None) -> None:
        self._on_error = on_error
        self._pace = pace
        self._gate = gate
        self._gated = frozenset(gated)
        self._cv = threading.Condition()
        self._jobs: OrderedDict[str, Callable[[], None]] = OrderedDict()
        self._due: dict[str, tuple[float, Callable[[], None]]] = {}
        self._running: str | None = None
        self._stop = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    @property
    def thread(self) -> threading.Thread:
        return self._thread

    def submit(self, key: str, fn: Callable[[], None]) -> None:
        """Queue `fn` under `key`, replacing a job with that key that has not started yet."""
        with self._cv:
            if self._stop:
                return
            self._jobs.pop(key, None)
            self._jobs[key] = fn
            self._cv.notify_all()

    def submit_after(self, key: str, fn: Callable[[], None], delay_s: float) -> None:
        """Queue `fn` under `key` once `delay_s` has passed, replacing a job with that key due earlier."""
        with self._cv:
            if self._stop:
                return
            self._jobs.pop(key, None)
            self._due[key] = (time.monotonic() + delay_s, fn)
            self._cv.notify_all()

    def discard(self, key: str) -> None:
        """Drop a waiting or due job (a running one finishes)."""
        with self._cv:
            self._jobs.pop(key, None)
            self._due.pop(key, None)

    def is_busy(self, key: str | None = None) -> bool:
        """Whether a job (with `key`, or any) is waiting or running (a job due later is not counted)."""
        with self._cv:
            if key is None:
                return bool(self._jobs) or self._running is not None
            return key in self._jobs or self._running == key

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block until no job waits or runs (a job due later is not waited for); False on timeout."""
        with self._cv:
            return self._cv.wait_for(lambda: not self._jobs and self._running is None, timeout)

    def close(self, timeout: float = 5.0) -> None:
        """Stop after the running job; waiting and due jobs are dropped."""
        with self._cv:
            self._stop = True
            self._jobs.clear()
            self._due.clear()
            self._cv.notify_all()
        if self._gate is not None:
            self._gate.forget(id(self))
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    def _next(self) -> tuple[str, Callable[[], None]] | None:
        """The next job to run, waiting for one (None: stop). Called with the condition held."""
        while not self._stop:
            now = time.monotonic()
            for key, (at, fn) in list(self._due.items()):
                if at <= now:
                    del self._due[key]
                    self._jobs.pop(key, None)
                    self._jobs[key] = fn
            if self._jobs:
                return self._jobs.popitem(last=False)
            wait = min((at for at, _ in self._due.values()), default=now + 3600.0) - now
            self._cv.wait(max(wait, 0.0))
        return None

    def _run(self) -> None:
        while True:
            with self._cv:
                job = self._next()
                if job is None:
                    self._running = None
                    self._cv.notify_all()
                    return
                key, fn = job
                self._running = key
            try:
                if key in self._gated and self._pace is not None:
                    self._pace()
                if self._gate is not None and key in self._gated:
                    with self._gate.turn(id(self)):
                        fn()
                else:
                    fn()
            except BaseException as exc:  # a job's failure becomes a notification, never a dead tab
                try:
                    self._on_error(key, exc)
                except Exception:
                    traceback.print_exc()
            finally:
                with self._cv:
                    self._running = None
                    self._cv.notify_all()
