"""Columnar records of a MuJoCo trial: preallocated numpy arrays filled in place (numpy only).

`MjScene` keeps two of these: the trajectory's raw state at the record period (10 ms) and the
joint angles at every sensor period (for the hall-encoder model). A row is written into arrays
allocated ahead (grown by doubling), so recording makes no Python objects per sample; `column`
gives a read-only view of the rows written so far.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

INITIAL_ROWS = 256


class Records:
    """Named columns of fixed row shape, written in place.

    `append()` makes room for one more row and returns its index; write it through `buf[name][index]`
    (`np.take(..., out=...)` writes without a temporary). `column(name)` reads the rows so far.

    Args:
        shapes: column name -> the shape of one row of that column (() for a scalar).
    """

    def __init__(self, shapes: Mapping[str, tuple[int, ...]], rows: int = INITIAL_ROWS) -> None:
        self._shapes = dict(shapes)
        self.buf: dict[str, np.ndarray] = {k: np.zeros((rows, *s)) for k, s in self._shapes.items()}
        self._n = 0
        self._cap = rows

    def __len__(self) -> int:
        return self._n

    def names(self) -> tuple[str, ...]:
        return tuple(self._shapes)

    def append(self) -> int:
        """Room for one more row (zero-filled); its index."""
        if self._n == self._cap:
            self._cap *= 2
            for k, a in self.buf.items():
                grown = np.zeros((self._cap, *self._shapes[k]))
                grown[:len(a)] = a
                self.buf[k] = grown
        self._n += 1
        return self._n - 1

    def column(self, name: str) -> np.ndarray:
        """The rows written so far of one column (a read-only view)."""
        view = self.buf[name][:self._n]
        view.flags.writeable = False
        return view

    def last(self, name: str) -> np.ndarray:
        """The last row of one column (a read-only view)."""
        if not self._n:
            raise IndexError(f"no rows recorded in column {name!r}")
        return self.column(name)[-1]
