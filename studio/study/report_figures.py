"""The report's own figures (PNG bytes) from its measured inputs; matplotlib only inside the functions."""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from typing import Any

from studio.optimise import PAPER_POOL_SIZE, PAPER_PULLEY_RATIO
from studio.study.claims import pooled
from studio.study.stats import wilson_interval


def _figure(w: float, h: float) -> Any:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h), dpi=100)


def _png(fig: Any) -> bytes:
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def pool_png(pool: Mapping[str, Any]) -> bytes:
    """Grasps planned per object at the default design, with the paper's 760 / 18 per object."""
    fig = _figure(8, 3.8)
    ax = fig.add_subplot(1, 1, 1)
    names = list(pool["by_object"])
    ax.bar(range(len(names)), [pool["by_object"][n] for n in names], color="tab:blue")
    ax.axhline(PAPER_POOL_SIZE / max(pool["num_objects"], 1), color="black", ls="--",
               label=f"paper: {PAPER_POOL_SIZE} / {pool['num_objects']}")
    ax.set_xticks(range(len(names)), names, rotation=70, fontsize=7)
    ax.set_ylabel("grasps")
    ax.set_title(f"grasp pool at the default design: {pool['num_grasps']} grasps (paper {PAPER_POOL_SIZE})",
                 fontsize=10)
    ax.legend(fontsize=8)
    return _png(fig)


def readings_png(anneal: Mapping[str, Any]) -> bytes:
    """The three pulley-ratio readings over the seeds' optima (median, min-max) beside 1.35 and the springs'."""
    fig = _figure(7, 3.8)
    ax = fig.add_subplot(1, 1, 1)
    labels = {"regression": "free motion", "regression_with_stops": "with stop phases",
              "contact_regression": "two-link grasp angles"}
    rd = anneal.get("readings") or {}
    keys = [k for k in labels if k in rd and rd[k]["ratio"].get("n")]
    med = [rd[k]["ratio"]["median"] for k in keys]
    err = [[m - rd[k]["ratio"]["min"] for k, m in zip(keys, med, strict=True)],
           [rd[k]["ratio"]["max"] - m for k, m in zip(keys, med, strict=True)]]
    ax.bar(range(len(keys)), med, yerr=err, capsize=6, color="tab:green")
    ax.axhline(PAPER_PULLEY_RATIO, color="black", ls="--", label=f"paper {PAPER_PULLEY_RATIO}")
    springs = (anneal.get("free_closing_ratio") or {}).get("median")
    if springs is not None and math.isfinite(springs):
        ax.axhline(springs, color="tab:red", ls=":", label=f"springs' (r2·k1)/(r1·k2) {springs:.3f}")
    ax.set_xticks(range(len(keys)), [labels[k] for k in keys])
    ax.set_ylabel("dq2 / dq1")
    ax.set_title("pulley-ratio regressions over the annealing optima's pools (median, min-max over seeds)",
                 fontsize=9)
    ax.legend(fontsize=8)
    return _png(fig)


def sensing_png(sensing: Mapping[str, Any]) -> bytes:
    """The estimator's outcome against the simulator's (the confusion matrix)."""
    conf = sensing.get("confusion") or {}
    classes = [c for c in conf if any(conf[c].values()) or any(conf[o].get(c) for o in conf)]
    fig = _figure(5.5, 4.5)
    ax = fig.add_subplot(1, 1, 1)
    grid = [[conf[t].get(e, 0) for e in classes] for t in classes]
    ax.imshow(grid or [[0]], cmap="Blues")
    for i, row in enumerate(grid):
        for j, v in enumerate(row):
            ax.text(j, i, str(v), ha="center", va="center", fontsize=9)
    ax.set_xticks(range(len(classes)), classes, rotation=45, fontsize=8)
    ax.set_yticks(range(len(classes)), classes, fontsize=8)
    ax.set_xlabel("estimator (encoders and motor)")
    ax.set_ylabel("simulator")
    ax.set_title(f"grasp state: held or not right in {sensing.get('held_agreement_ratio', 0):.0%}", fontsize=10)
    return _png(fig)


def fig13_rates_png(summary: Sequence[Mapping[str, Any]]) -> bytes:
    """Ejected and held rate per network and mass, pooled over objects and gaps, with Wilson 95 % intervals."""
    nets = list(dict.fromkeys(r["network"] for r in summary))
    masses = sorted({float(r["mass_g"]) for r in summary})
    fig = _figure(9, 3.8)
    for p, cls in enumerate(("ejected", "held")):
        ax = fig.add_subplot(1, 2, p + 1)
        width = 0.8 / max(len(nets), 1)
        for i, net in enumerate(nets):
            ks = [pooled(summary, net, m, cls) for m in masses]
            rates = [k / n if n else math.nan for k, n in ks]
            ci = [wilson_interval(k, n) for k, n in ks]
            err = [[r - lo for r, (lo, _) in zip(rates, ci, strict=True)],
                   [hi - r for r, (_, hi) in zip(rates, ci, strict=True)]]
            ax.bar([j + i * width for j in range(len(masses))], rates, width, yerr=err, capsize=3, label=net)
        ax.set_xticks([j + 0.4 - width / 2 for j in range(len(masses))], [f"{m:g} g" for m in masses])
        ax.set_ylim(0, 1)
        ax.set_ylabel(f"{cls} rate")
        ax.set_title(f"{cls} (Wilson 95 %)", fontsize=10)
        if p == 0:
            ax.legend(fontsize=7)
    return _png(fig)
