"""uPlot charts of a trial (joint angles, tendon force, contact forces, hall sensors) with a time cursor."""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
import viser

COLORS = ("#e8743b", "#f2b134", "#3b7dd8", "#5fb3e8")
CURSOR_COLOR = "#555555"
#: Cursor redraws per second at most while a replay plays (each sends the chart's data again).
CURSOR_HZ = 8.0


class TrajectoryPlots:
    """Four charts against time; `set_cursor(t)` draws a vertical line at the replay time.

    The cursor is one more series that is NaN except at two samples inserted at t (one at the
    bottom and one at the top of the chart), so it needs no client-side code.
    """

    def __init__(self, gui: viser.GuiApi, titles: tuple[str, ...]) -> None:
        """Charts are added inside the GUI container that is current when this is constructed."""
        self.gui = gui
        self.container = gui.add_folder("Plots")
        self.titles = titles
        self.handles: dict[str, Any] = {}
        self._data: dict[str, tuple[np.ndarray, np.ndarray, tuple[float, float]]] = {}
        self._lock = threading.Lock()
        self._last_draw = 0.0
        self.cursor_t: float | None = None
        with self.container:
            self.markdown = gui.add_markdown("*Run a simulation to see its plots here.*")

    def set_series(self, t_s: np.ndarray, series: dict[str, tuple[list[str], np.ndarray]]) -> None:
        """Show a trial's series (title -> (labels, (T, S) values))."""
        with self._lock, self.container:
            self.markdown.visible = False
            for title, (labels, values) in series.items():
                values = np.asarray(values, dtype=float)
                finite = values[np.isfinite(values)]
                lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
                pad = max(0.05 * (hi - lo), 1e-3)
                yr = (lo - pad, hi + pad)
                self._data[title] = (np.asarray(t_s, dtype=float), values, yr)
                data = self._assemble(title, None)
                old = self.handles.pop(title, None)
                if old is not None:
                    old.remove()
                cfg: list[Any] = [{"label": "t [s]"}]
                cfg += [{"label": lab, "stroke": COLORS[i % len(COLORS)], "width": 1.5, "spanGaps": True}
                           for i, lab in enumerate(labels)]
                cfg.append({"label": "replay", "stroke": CURSOR_COLOR, "width": 1.0, "spanGaps": False})
                self.handles[title] = self.gui.add_uplot(
                    data, series=tuple(cfg),
                    scales={"x": {"time": False, "range": (float(t_s[0]), float(t_s[-1]))},
                            "y": {"range": yr}},
                    axes=({"label": "time [s]"}, {}),
                    title=title, height=170)

    def _assemble(self, title: str, t: float | None) -> tuple[np.ndarray, ...]:
        t_s, values, (lo, hi) = self._data[title]
        nan = np.full(len(t_s), np.nan)
        if t is None:
            return (t_s, *values.T, nan)
        k = int(np.searchsorted(t_s, t))
        x = np.concatenate([t_s[:k], [t, t], t_s[k:]])
        cols = []
        for col in values.T:
            at = float(np.interp(t, t_s, col))
            cols.append(np.concatenate([col[:k], [at, at], col[k:]]))
        cursor = np.concatenate([nan[:k], [lo, hi], nan[k:]])
        return (x, *cols, cursor)

    def set_cursor(self, t: float, *, force: bool = False) -> None:
        """Move the time cursor (throttled to CURSOR_HZ unless forced)."""
        now = time.monotonic()
        if not force and now - self._last_draw < 1.0 / CURSOR_HZ:
            return
        with self._lock:
            self._last_draw = now
            self.cursor_t = t
            for title, h in self.handles.items():
                h.data = self._assemble(title, t)
