"""The ejection maps: heat maps over cylinder diameter x palm gap, pooled over masses and seeds."""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from studio.files import write_atomic
from studio.study.tables import ALL

Row = dict[str, Any]


def _grid(map_rows: Sequence[Row], network: str, cls: str) -> tuple[list[float], list[float], np.ndarray]:
    rows = [r for r in map_rows if r["network"] == network and r["mass_g"] == ALL]
    ds = sorted({float(r["diameter_mm"]) for r in rows})
    gs = sorted({float(r["gap_mm"]) for r in rows})
    grid = np.full((len(gs), len(ds)), np.nan)
    for r in rows:
        v = r[f"{cls}_rate"]
        if r["n"] and v is not None and not (isinstance(v, float) and math.isnan(v)):
            grid[gs.index(float(r["gap_mm"])), ds.index(float(r["diameter_mm"]))] = float(v)
    return ds, gs, grid


def _panel(fig: Any, ax: Any, ds: list[float], gs: list[float], grid: np.ndarray, title: str, cmap: str,
           vmin: float) -> None:
    masked = np.ma.masked_invalid(grid)
    im = ax.imshow(masked, origin="lower", aspect="auto", cmap=cmap, vmin=vmin, vmax=1.0,
                   extent=(-0.5, len(ds) - 0.5, -0.5, len(gs) - 0.5))
    ax.set_xticks(range(len(ds)), [f"{d:g}" for d in ds])
    step = max(1, len(gs) // 8)
    ax.set_yticks(range(0, len(gs), step), [f"{g:.0f}" for g in gs[::step]])
    ax.set_xlabel("cylinder diameter [mm]")
    ax.set_ylabel("palm gap [mm]")
    ax.set_title(title, fontsize=9)
    for (i, j), v in np.ndenumerate(grid):  # the number in each cell; "-": no simulated trial (no_start)
        ax.text(j, i, "-" if math.isnan(v) else f"{v:.2f}", ha="center", va="center", fontsize=7,
                color="black" if math.isnan(v) else "white" if (v - vmin) / (1.0 - vmin) < 0.5 else "black")
    ax.set_facecolor("white")
    fig.colorbar(im, ax=ax, fraction=0.046)


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()


def write_maps(map_rows: Sequence[Row], networks: Sequence[str], out_dir: Path) -> dict[str, Path]:
    """map_<network>.png (ejected and held rate) per network and map_difference.png (sequential minus
    movable_pulley ejected rate); nothing if the study has no cylinders."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    if not any(r["network"] in networks for r in map_rows):
        return {}
    out: dict[str, Path] = {}
    for net in networks:
        fig, axes = plt.subplots(1, 2, figsize=(10.0, 3.8), layout="constrained")
        for ax, cls in zip(axes, ("ejected", "held"), strict=True):
            ds, gs, grid = _grid(map_rows, net, cls)
            _panel(fig, ax, ds, gs, grid, f"{net}: {cls} rate", "magma" if cls == "ejected" else "viridis", 0.0)
        out[f"map_{net}"] = write_atomic(out_dir / f"map_{net}.png", _png(fig))
        plt.close(fig)
    if "sequential" in networks and "movable_pulley" in networks:
        ds, gs, seq = _grid(map_rows, "sequential", "ejected")
        _, _, mp = _grid(map_rows, "movable_pulley", "ejected")
        fig, ax = plt.subplots(figsize=(5.2, 3.8), layout="constrained")
        _panel(fig, ax, ds, gs, seq - mp, "ejected rate: sequential minus movable_pulley", "coolwarm", -1.0)
        out["map_difference"] = write_atomic(out_dir / "map_difference.png", _png(fig))
        plt.close(fig)
    return out
