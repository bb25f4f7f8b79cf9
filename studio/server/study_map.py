"""How the Study tab draws a map: an HTML heat-map whose cells show their rates on hover, and the same
cells as clickable tiles in the 3-D view (viser reports clicks on scene nodes, not on GUI HTML)."""

from __future__ import annotations

import html
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import viser

from studio.session.study import DIFFERENCE, StudyMap

#: The board stands upright left of the gripper's start, facing the studio's initial camera (which looks
#: from (0.17, -0.27) m toward the origin): its rows run along BOARD_U, its columns up world z.
BOARD_YAW_RAD = math.atan2(0.17, 0.27)
BOARD_U = np.array([math.cos(BOARD_YAW_RAD), math.sin(BOARD_YAW_RAD), 0.0])
BOARD_WXYZ = (math.cos(BOARD_YAW_RAD / 2), 0.0, 0.0, math.sin(BOARD_YAW_RAD / 2))
BOARD_ORIGIN_M = -0.27 * BOARD_U + np.array([0.0, 0.0, 0.02])
TILE_W_M, TILE_H_M = 0.024, 0.010  # along the diameters (world x) and the gaps (world z)
NO_DATA_RGB = (200, 200, 200)

CellClick = Callable[[float, float], None]


def cell_rgb(value: float, signed: bool) -> tuple[int, int, int]:
    """Colour of a rate (0..1: white to red) or of a difference (−1..1: blue, white, red); grey if NaN."""
    if not math.isfinite(value):
        return NO_DATA_RGB
    v = max(-1.0, min(1.0, value)) if signed else max(0.0, min(1.0, value))
    if v >= 0:
        return 255, int(round(255 * (1 - v))), int(round(255 * (1 - v)))
    return int(round(255 * (1 + v))), int(round(255 * (1 + v))), 255


def _tip(m: StudyMap, i: int, j: int, describe: Callable[[float, float], str]) -> str:
    d, g = m.diameters_mm[i], m.gaps_mm[j]
    v = m.value[j, i]
    what = "difference" if m.network == DIFFERENCE else m.metric
    head = f"{what}: {v:+.0%}" if m.network == DIFFERENCE and math.isfinite(v) else (
        f"{what}: {v:.0%}" if math.isfinite(v) else f"{what}: no trial started")
    return f"{head}\n{describe(d, g)}"


def map_html(m: StudyMap, describe: Callable[[float, float], str]) -> str:
    """The map as an HTML table: a row per palm gap, a column per diameter; hover a cell for its rates."""
    signed = m.network == DIFFERENCE
    head = "".join(f"<th style='padding:1px 3px'>{d:g}</th>" for d in m.diameters_mm)
    body = []
    for j in reversed(range(len(m.gaps_mm))):
        cells = []
        for i in range(len(m.diameters_mm)):
            v = m.value[j, i]
            r, g, b = cell_rgb(float(v), signed)
            text = "" if not math.isfinite(v) else (f"{v:+.0%}" if signed else f"{v:.0%}")
            tip = html.escape(_tip(m, i, j, describe), quote=True)
            cells.append(f"<td title=\"{tip}\" style='background:rgb({r},{g},{b});text-align:center;"
                         f"font-size:10px;padding:1px 2px;cursor:help'>{text}</td>")
        body.append(f"<tr><th style='font-size:10px;padding:1px 3px'>{m.gaps_mm[j]:.0f}</th>{''.join(cells)}</tr>")
    title = (f"{m.metric} rate, sequential minus movable pulley" if signed else f"{m.metric} rate, {m.network}")
    return (f"<div style='font-size:11px'><b>{html.escape(title)}</b> (mass {html.escape(m.mass)} g)"
            "<table style='border-collapse:collapse;margin-top:4px'>"
            f"<tr><th style='font-size:10px'>gap \\ Ø mm</th>{head}</tr>{''.join(body)}</table>"
            "<div style='color:#666'>Rows: palm gap [mm]; columns: cylinder diameter [mm]. Hover a cell for every "
            "class with its 95 % interval; click its tile in the 3-D view to replay a trial of it.</div></div>")


class StudyTiles:
    """The map's cells as flat boxes on the table beside the gripper; a click calls `on_click(d, gap)`."""

    def __init__(self, scene: viser.SceneApi) -> None:
        self.scene = scene
        self.handles: list[object] = []
        self.cells: list[tuple[float, float]] = []

    def show(self, m: StudyMap, on_click: CellClick) -> None:
        self.clear()
        signed = m.network == DIFFERENCE
        for j, g in enumerate(m.gaps_mm):
            for i, d in enumerate(m.diameters_mm):
                pos = BOARD_ORIGIN_M + i * TILE_W_M * BOARD_U + (0.0, 0.0, j * TILE_H_M)
                h = self.scene.add_box(f"/study/tile_{i}_{j}", color=cell_rgb(float(m.value[j, i]), signed),
                                       dimensions=(TILE_W_M * 0.92, 0.002, TILE_H_M * 0.88), wxyz=BOARD_WXYZ,
                                       position=tuple(pos))
                h.on_click(self._click(on_click, d, g))
                self.handles.append(h)
                self.cells.append((d, g))
        for i, d in enumerate(m.diameters_mm):
            self.handles.append(self.scene.add_label(
                f"/study/d_{i}", f"Ø{d:g}",
                position=tuple(BOARD_ORIGIN_M + i * TILE_W_M * BOARD_U + (0.0, 0.0, -1.5 * TILE_H_M))))
        self.handles.append(self.scene.add_label(
            "/study/gap_axis", "palm gap ↑ (click a tile to replay)",
            position=tuple(BOARD_ORIGIN_M + (0.0, 0.0, (len(m.gaps_mm) + 1) * TILE_H_M))))

    @staticmethod
    def _click(on_click: CellClick, d: float, g: float) -> Callable[[Any], None]:
        def handler(_event: Any) -> None:
            on_click(d, g)

        return handler

    def clear(self) -> None:
        for h in self.handles:
            h.remove()  # type: ignore[attr-defined]
        self.handles, self.cells = [], []
