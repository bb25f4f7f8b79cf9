"""What a long Session call takes besides its arguments: a progress callback and a cancel poll."""

from __future__ import annotations

from collections.abc import Callable

from studio.errors import JobCancelledError

#: progress(fraction done 0..1, what is happening)
ProgressFn = Callable[[float, str], None]
#: progress(fraction done 0..1)
FractionFn = Callable[[float], None]
#: Polled between steps; True asks the call to stop.
CancelFn = Callable[[], bool]


def check_cancel(cancel: CancelFn | None, what: str) -> None:
    """Raise JobCancelledError when the caller asked to stop."""
    if cancel is not None and cancel():
        raise JobCancelledError(f"{what} was cancelled")
