"""Keeping pybullet's C-level prints (the import banner on stderr, the "argv[0]=" line on stdout) away
from the user, so that `--json` output stays JSON and an error stays one line."""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import threading
from collections.abc import Iterator

#: One redirection of the process's outputs at a time: two threads that each saved and restored fd 1
#: could restore each other's /dev/null (stdout lost for good) or let a connect print between them.
_OUTPUT_LOCK = threading.Lock()


def _flush_c_stdio() -> None:
    """fflush(NULL): C's buffers (full ones when the output is a pipe) go to the current fds now."""
    with contextlib.suppress(OSError, AttributeError):  # no C library to ask
        ctypes.CDLL(None).fflush(None)


@contextlib.contextmanager
def quiet_c_output() -> Iterator[None]:
    """Point file descriptors 1 and 2 at /dev/null inside the block, under a process-wide lock.

    The C library writes to fds 1 and 2 whatever Python's `sys.stdout` and `sys.stderr` are, so the
    descriptors themselves are redirected. Python's and C's buffers are flushed on the way in and
    out, so nothing written before the block is lost and nothing C buffered inside it leaks after.
    """
    with _OUTPUT_LOCK:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(AttributeError, OSError, ValueError):
                stream.flush()
        _flush_c_stdio()
        saved: list[tuple[int, int]] = []
        try:
            with open(os.devnull, "w") as null:
                for fd in (1, 2):
                    try:
                        saved.append((fd, os.dup(fd)))
                    except OSError:  # that output is closed: nothing to protect
                        continue
                    os.dup2(null.fileno(), fd)
                yield
                _flush_c_stdio()
        finally:
            for fd, copy in saved:
                os.dup2(copy, fd)
                os.close(copy)
