"""Keeping pybullet's C-level prints (the import banner on stderr, the "argv[0]=" line on stdout) away
from the user, so that `--json` output stays JSON and an error stays one line."""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator


def _flush_c_stdio() -> None:
    """fflush(NULL): C's buffers (full ones when the output is a pipe) go to the current fds now."""
    with contextlib.suppress(OSError, AttributeError):  # no C library to ask
        ctypes.CDLL(None).fflush(None)


def _fd_of(stream: object, default: int) -> int:
    try:
        return int(stream.fileno())  # type: ignore[attr-defined]
    except (AttributeError, OSError, ValueError):  # captured or replaced: C still writes to the default fd
        return default


@contextlib.contextmanager
def quiet_c_output() -> Iterator[None]:
    """Send what C code writes to stdout and stderr inside the block to /dev/null.

    Python's and C's buffers are flushed on the way in and out, so nothing written before the
    block is lost and nothing C buffered inside it reaches the real outputs afterwards.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    _flush_c_stdio()
    fds = sorted({_fd_of(sys.stdout, 1), _fd_of(sys.stderr, 2)})
    saved: list[tuple[int, int]] = []
    try:
        with open(os.devnull, "w") as null:
            for fd in fds:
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
