"""SessionWorker: the one thread that runs a tab's Session calls, latest-wins per job key."""

from __future__ import annotations

import threading
import traceback
from collections import OrderedDict
from collections.abc import Callable

ErrorHandler = Callable[[str, BaseException], None]


class SessionWorker:
    """Runs jobs one at a time on a single daemon thread.

    A job submitted under a key that is still waiting replaces the waiting one (latest wins), so a
    fast slider drag cannot queue a backlog of rebuilds. Jobs with different keys run in the order
    they were last submitted. An exception in a job goes to `on_error`, never kills the thread.

    Args:
        name: thread name (for debugging).
        on_error: called on the worker thread with the job key and the exception.
    """

    def __init__(self, name: str, on_error: ErrorHandler) -> None:
        self._on_error = on_error
        self._cv = threading.Condition()
        self._jobs: OrderedDict[str, Callable[[], None]] = OrderedDict()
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

    def discard(self, key: str) -> None:
        """Drop a waiting job (a running one finishes)."""
        with self._cv:
            self._jobs.pop(key, None)

    def is_busy(self, key: str | None = None) -> bool:
        """Whether a job (with `key`, or any) is waiting or running."""
        with self._cv:
            if key is None:
                return bool(self._jobs) or self._running is not None
            return key in self._jobs or self._running == key

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block until no job waits or runs; False on timeout."""
        with self._cv:
            return self._cv.wait_for(lambda: not self._jobs and self._running is None, timeout)

    def close(self, timeout: float = 5.0) -> None:
        """Stop after the running job; waiting jobs are dropped."""
        with self._cv:
            self._stop = True
            self._jobs.clear()
            self._cv.notify_all()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    def _run(self) -> None:
        while True:
            with self._cv:
                self._cv.wait_for(lambda: self._stop or bool(self._jobs))
                if self._stop:
                    self._running = None
                    self._cv.notify_all()
                    return
                key, fn = self._jobs.popitem(last=False)
                self._running = key
            try:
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
