"""The sensitivity table: each variant's metrics and their change from the baseline, the conclusions that
move, the fields that decide them, and one ranked tornado chart per metric.

Pure arithmetic on the rows `studio.study.sensitivity.measure` writes (matplotlib only inside `tornado_png`).

Rules (docs/sensitivity.md):
    * Fig. 13 conclusion, per class (ejected, held) and mass: "sequential_equal_torque higher" or
      "movable_pulley higher" when the two networks' Wilson 95 % intervals do not overlap, else "overlap";
      a variant flips it when its label differs from the baseline's;
    * a rate (the four pooled Fig. 13 rates and the library hold rate) moves beyond its interval when the
      variant's rate lies outside the baseline's Wilson 95 % interval;
    * a field decides the conclusions when either of its variants flips a label or moves a rate beyond
      its interval. Q and the annealing are ranked (tornado) but have no interval, so they decide nothing.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from studio.files import write_atomic
from studio.jsonable import finite_or_none
from studio.study.stats import intervals_separate, wilson_interval

NETS = ("movable_pulley", "sequential_equal_torque")
#: Metric name -> (label, unit) in the table order; the tornado charts are drawn in this order too.
METRICS: dict[str, tuple[str, str]] = {
    "ejected_movable_pulley": ("Fig. 13 study: movable_pulley ejected rate", ""),
    "ejected_sequential_equal_torque": ("Fig. 13 study: sequential_equal_torque ejected rate", ""),
    "held_movable_pulley": ("Fig. 13 study: movable_pulley held rate", ""),
    "held_sequential_equal_torque": ("Fig. 13 study: sequential_equal_torque held rate", ""),
    "hold_rate_library": ("library lift trials (MuJoCo): hold rate", ""),
    "q_design": ("Q at the design (grasp-pool objective)", ""),
    "anneal_best_q": ("annealing optimum: Q", ""),
    "anneal_knuckle_mm": ("annealing optimum: knuckle", "mm"),
    "anneal_proximal_mm": ("annealing optimum: proximal", "mm"),
    "anneal_distal_mm": ("annealing optimum: distal", "mm"),
}
#: Metrics that are binomial rates: (numerator, denominator) of a row.
RATES = ("ejected_movable_pulley", "ejected_sequential_equal_torque", "held_movable_pulley",
         "held_sequential_equal_torque", "hold_rate_library")


def _pooled(row: Mapping[str, Any], net: str, cls: str) -> tuple[int, int]:
    cells = (row.get("fig13") or {}).get(net, {})
    return sum(int(c[cls]) for c in cells.values()), sum(int(c["n"]) for c in cells.values())


def counts(row: Mapping[str, Any]) -> dict[str, tuple[int, int]]:
    """(k, n) of every rate metric of a measured row."""
    out = {f"{cls}_{net}": _pooled(row, net, cls) for cls in ("ejected", "held") for net in NETS}
    out["hold_rate_library"] = (int(row.get("lift_held", 0)), int(row.get("lift_n", 0)))
    return out


def metrics(row: Mapping[str, Any], baseline: Mapping[str, Any]) -> dict[str, float]:
    """Every metric of a row; a variant that was not run (no change, refused) or whose annealing was not
    rerun takes the baseline's values (`resolved_row` says which)."""
    if row.get("failed"):
        return dict.fromkeys(METRICS, math.nan)
    src = baseline if row.get("not_run") else row
    out = {m: (k / n if n else math.nan) for m, (k, n) in counts(src).items()}
    out["q_design"] = float(src.get("q_design", math.nan))
    ann = src.get("anneal") if src.get("anneal") is not None else baseline.get("anneal")
    ann = ann or {}
    best = dict(zip(ann.get("fields", []), ann.get("best_mm", []), strict=True))
    out["anneal_best_q"] = float(ann.get("best_quality", math.nan))
    for short in ("knuckle", "proximal", "distal"):
        out[f"anneal_{short}_mm"] = float(best.get(f"{short}_length_mm", math.nan))
    return out


def fig13_labels(row: Mapping[str, Any]) -> dict[str, str]:
    """'<class> @ <mass> g' -> which network's rate is higher (Wilson intervals apart) or 'overlap'."""
    fig = row.get("fig13") or {}
    masses = sorted({m for net in NETS for m in fig.get(net, {})}, key=float)
    out = {}
    for cls in ("ejected", "held"):
        for m in masses:
            a, b = (fig.get(net, {}).get(m, {"n": 0, cls: 0}) for net in NETS)
            ia, ib = wilson_interval(int(a[cls]), int(a["n"])), wilson_interval(int(b[cls]), int(b["n"]))
            if not intervals_separate(ia, ib):
                out[f"{cls} @ {m} g"] = "overlap"
            else:
                out[f"{cls} @ {m} g"] = f"{NETS[0] if ia[0] > ib[1] else NETS[1]} higher"
    return out


@dataclass(frozen=True)
class SensitivityTable:
    """The analysis: one line per variant with metrics and changes, the conclusions and the deciding fields."""

    lines: list[dict[str, Any]]
    baseline: dict[str, float]
    baseline_labels: dict[str, str]
    intervals: dict[str, tuple[float, float]]
    deciding: dict[str, list[str]]  # field -> why it decides
    skipped_fields: list[str]
    budget: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return {"baseline": self.baseline, "baseline_fig13_conclusions": self.baseline_labels,
                "baseline_intervals": {k: list(v) for k, v in self.intervals.items()},
                "deciding_fields": self.deciding, "skipped_fields": self.skipped_fields,
                "budget": self.budget, "variants": self.lines}

    def ranked(self, metric: str) -> list[tuple[str, float, float]]:
        """(field, change at -20 %, change at +20 %) ranked by the largest |change|, NaN as 0."""
        by_field: dict[str, list[float]] = {}
        for line in self.lines:
            if line["field"]:
                ch = line[f"{metric}_change"]
                slot = by_field.setdefault(line["field"], [0.0, 0.0])
                slot[0 if line["direction"].startswith("-") else 1] = 0.0 if math.isnan(ch) else ch
        return sorted(((f, lo, hi) for f, (lo, hi) in by_field.items()), key=lambda t: -max(abs(t[1]), abs(t[2])))


def build_table(rows: Sequence[Mapping[str, Any]], skipped_fields: Sequence[str] = (),
                budget: Mapping[str, Any] | None = None) -> SensitivityTable:
    """The table of `run_sensitivity`'s rows (the baseline first)."""
    base_row = rows[0]
    base = metrics(base_row, base_row)
    labels = fig13_labels(base_row)
    intervals = {m: wilson_interval(*kn) for m, kn in counts(base_row).items()}
    lines: list[dict[str, Any]] = []
    deciding: dict[str, list[str]] = {}
    for row in rows:
        values = metrics(row, base_row)
        src = base_row if row.get("not_run") else row
        flipped = [f"{k}: {labels.get(k)} -> {v}" for k, v in fig13_labels(src).items() if labels.get(k) != v]
        beyond = [f"{m} {values[m]:.3f} outside [{intervals[m][0]:.3f}, {intervals[m][1]:.3f}]" for m in RATES
                  if not math.isnan(values[m]) and not intervals[m][0] <= values[m] <= intervals[m][1]]
        line: dict[str, Any] = {"field": row["field"], "direction": row["direction"], "value": row.get("value"),
                                "default": row.get("default"), "note": row.get("note", ""),
                                "anneal_note": row.get("anneal_note", "")}
        for m, v in values.items():
            line[m] = v
            line[f"{m}_change"] = v - base[m]
        line["flips"] = "; ".join(flipped)
        line["beyond_interval"] = "; ".join(beyond)
        line["seconds"] = sum((row.get("seconds") or {}).values())
        lines.append(line)
        if row["field"] and (flipped or beyond):
            deciding.setdefault(row["field"], []).extend(f"{row['direction']}: {w}" for w in flipped + beyond)
    return SensitivityTable(lines, base, labels, intervals, deciding, list(skipped_fields), dict(budget or {}))


def csv_text(table: SensitivityTable) -> str:
    cols = ["field", "direction", "value", "default", *(c for m in METRICS for c in (m, f"{m}_change")),
            "flips", "beyond_interval", "note", "anneal_note", "seconds"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for line in table.lines:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in line.items()})
    return buf.getvalue()


def tornado_png(table: SensitivityTable, metric: str, top: int = 20) -> bytes:
    """A ranked tornado chart of one metric's change at -20 % and +20 % of each field, largest first."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    everything = table.ranked(metric)
    ranked = everything[:top]
    label, unit = METRICS[metric]
    if len(everything) > top:
        label += f" (the {top} largest of {len(everything)} fields)"
    fig = Figure(figsize=(8, 0.9 + 0.32 * max(len(ranked), 1)), dpi=100)
    ax = fig.add_subplot(1, 1, 1)
    y = list(range(len(ranked)))[::-1]
    ax.barh(y, [lo for _, lo, _ in ranked], color="tab:blue", label="-20 %")
    ax.barh(y, [hi for _, _, hi in ranked], color="tab:orange", alpha=0.8, label="+20 %")
    ax.set_yticks(y, [f for f, _, _ in ranked], fontsize=8)
    ax.axvline(0.0, color="black", lw=0.8)
    base = table.baseline.get(metric, math.nan)
    ax.set_xlabel(f"change from the baseline {base:.4g}{(' ' + unit) if unit else ''}")
    ax.set_title(label, fontsize=10)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def save_table(table: SensitivityTable, out_dir: str | Path, *, plots: bool = True) -> dict[str, Path]:
    """sensitivity.csv, sensitivity.json and (with plots) tornado_<metric>.png for every metric."""
    out = Path(out_dir)
    files = {"csv": write_atomic(out / "sensitivity.csv", csv_text(table)),
             "json": write_atomic(out / "sensitivity.json",
                                  json.dumps(finite_or_none(table.to_dict()), indent=1) + "\n")}
    if plots:
        for m in METRICS:
            files[f"tornado_{m}"] = write_atomic(out / f"tornado_{m}.png", tornado_png(table, m))
    return files


def load_table(out_dir: str | Path) -> dict[str, Any]:
    """The saved sensitivity.json of a finished analysis."""
    return dict(json.loads((Path(out_dir) / "sensitivity.json").read_text(encoding="utf-8")))
