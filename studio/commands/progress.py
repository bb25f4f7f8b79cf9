"""The CLI's one progress bar: rich on stderr, shown from the first update on, or a silent no-op."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn


@contextmanager
def progress_bar(label: str, enabled: bool = True, *, transient: bool = False,
                 counts: bool = True) -> Iterator[Callable[..., None]]:
    """Yield `update(done, total, **fields)`; the fields are shown after the bar as "name value".

    Args:
        label: the bar's description.
        enabled: False gives a no-op `update` (for --json, or when stderr is no terminal).
        transient: clear the bar when done.
        counts: show "done/total" (True) or a percentage (False, for fractions of 1).
    """
    if not enabled:
        yield lambda done, total, **fields: None
        return
    # rich is loaded only when a bar is shown, so `studio --help` and --json runs do not pay for it

    amount = MofNCompleteColumn() if counts else TextColumn("{task.percentage:>3.0f}%")
    bar = Progress(TextColumn("{task.description}"), BarColumn(), amount, TimeElapsedColumn(),
                   TextColumn("{task.fields[info]}"), console=Console(file=sys.stderr), transient=transient)
    task = None

    def update(done: float, total: float, **fields: object) -> None:
        nonlocal task
        if task is None:
            bar.start()
            task = bar.add_task(label, total=total, info="")
        info = "  ".join(f"{k} {v}" for k, v in fields.items())
        bar.update(task, completed=done, total=total, info=info)

    try:
        yield update
    finally:
        if task is not None:
            bar.stop()
