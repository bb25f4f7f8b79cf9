"""The study's tables from its trial rows: the summary per cell, the map over diameter x gap, the CSVs
and the conclusion, every sentence of which is computed from the numbers."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from studio.sim.outcome import OUTCOME_CLASSES
from studio.study.config import CYLINDER_PREFIX, EQUAL_TORQUE
from studio.study.stats import intervals_separate, median, rate, wilson_interval
from studio.study.tasks import ERROR, NO_START

Row = dict[str, Any]
TRIAL_COLUMNS = ("network", "object", "diameter_mm", "mass_g", "gap_mm", "seed", "outcome", "first_contact",
                 "contact_order", "squeeze_n_finger_0", "squeeze_n_finger_1", "approach_displacement_mm",
                 "displacement_mm", "contact_lost_s", "reason")
ALL = "all"


def outcome_counts(rows: Iterable[Row]) -> Row:
    """n (simulated trials that started), no_start, error, proximal_first fraction, and for every class of
    the taxonomy its count, rate and Wilson 95 % interval."""
    rows = list(rows)
    ran = [r for r in rows if r["outcome"] not in (NO_START, ERROR)]
    n = len(ran)
    out: Row = {"n": n, "no_start": sum(r["outcome"] == NO_START for r in rows),
                "error": sum(r["outcome"] == ERROR for r in rows),
                "proximal_first": round(rate(sum(r["first_contact"] == "proximal" for r in ran), n), 4)}
    for c in OUTCOME_CLASSES:
        k = sum(r["outcome"] == c for r in ran)
        lo, hi = wilson_interval(k, n)
        out.update({c: k, f"{c}_rate": round(rate(k, n), 4), f"{c}_lo": round(lo, 4), f"{c}_hi": round(hi, 4)})
    return out


def _group(rows: Iterable[Row], key: Callable[[Row], tuple[Any, ...]]) -> dict[tuple[Any, ...], list[Row]]:
    out: dict[tuple[Any, ...], list[Row]] = {}
    for r in rows:
        out.setdefault(key(r), []).append(r)
    return out


def summary_rows(rows: Sequence[Row]) -> list[Row]:
    """Per network x object x mass (in trial order): counts, rates and intervals, medians."""
    out = []
    for (net, obj, mass), cell in _group(rows, lambda r: (r["network"], r["object"], r["mass_g"])).items():
        ran = [r for r in cell if r["outcome"] not in (NO_START, ERROR)]
        out.append({"network": net, "object": obj, "diameter_mm": cell[0]["diameter_mm"], "mass_g": mass,
                    **outcome_counts(cell),
                    "median_approach_displacement_mm": round(median(r["approach_displacement_mm"] for r in ran), 3),
                    "median_contact_lost_s": round(median(r["contact_lost_s"] for r in ran), 3)})
    return out


def map_rows(rows: Sequence[Row]) -> list[Row]:
    """Per network x cylinder diameter x gap, pooled over masses and seeds (mass 'all'), then per mass."""
    cyl = [r for r in rows if str(r["object"]).startswith(CYLINDER_PREFIX)]
    out = []
    for pooled in (True, False):
        def key(r: Row, p: bool = pooled) -> tuple[Any, ...]:
            return r["network"], r["diameter_mm"], r["gap_mm"], ALL if p else r["mass_g"]

        groups = _group(cyl, key)
        for (net, d, gap, mass), cell in groups.items():
            c = outcome_counts(cell)
            out.append({"network": net, "diameter_mm": d, "gap_mm": gap, "mass_g": mass, "n": c["n"],
                        "no_start": c["no_start"], "proximal_first": c["proximal_first"],
                        **{f"{k}_rate": c[f"{k}_rate"] for k in OUTCOME_CLASSES}})
    return out


def csv_text(rows: Sequence[Row], columns: Sequence[str] | None = None) -> str:
    cols = list(columns or (rows[0].keys() if rows else ()))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None or (isinstance(r.get(k), float) and math.isnan(r[k])) else r[k])
                    for k in cols})
    return buf.getvalue()


def _pooled(rows: Sequence[Row], network: str, mass: float) -> Row:
    return outcome_counts(r for r in rows if r["network"] == network and r["mass_g"] == mass)


def _fmt(c: Row, cls: str) -> str:
    return (f"{c[cls]}/{c['n']} = {c[f'{cls}_rate']:.0%} [{c[f'{cls}_lo']:.0%}, {c[f'{cls}_hi']:.0%}]"
            if c["n"] else "no trials")


def _versus(rows: Sequence[Row], a: str, b: str, cls: str, mass: float) -> str:
    ca, cb = _pooled(rows, a, mass), _pooled(rows, b, mass)
    if not ca["n"] or not cb["n"]:
        return f"- {cls} at {mass:g} g: {a} {_fmt(ca, cls)}, {b} {_fmt(cb, cls)}: not comparable."
    sep = intervals_separate((ca[f"{cls}_lo"], ca[f"{cls}_hi"]), (cb[f"{cls}_lo"], cb[f"{cls}_hi"]))
    if sep:
        more = a if ca[f"{cls}_rate"] > cb[f"{cls}_rate"] else b
        verdict = f"the intervals separate: {more} is {cls} more often"
    else:
        verdict = "the intervals overlap: the difference is not resolved by these trials"
    return f"- {cls} at {mass:g} g: {a} {_fmt(ca, cls)} vs {b} {_fmt(cb, cls)}; {verdict}."


def conclusion_text(rows: Sequence[Row], networks: Sequence[str], masses: Sequence[float]) -> str:
    """The conclusion as the numbers give it (Wilson 95 % intervals, pooled over objects, gaps, seeds)."""
    ran = [r for r in rows if r["outcome"] not in (NO_START, ERROR)]
    lines = ["# Fig. 13 study: conclusion", "",
             f"{len(rows)} trials; {len(ran)} simulated, {sum(r['outcome'] == NO_START for r in rows)} no_start "
             f"(object overlapping the open gripper, excluded), {sum(r['outcome'] == ERROR for r in rows)} errors "
             "(excluded). Rates are pooled over objects, palm gaps and seeds; brackets are Wilson 95 % intervals.",
             ""]
    pairs = [("sequential", "movable_pulley"), (EQUAL_TORQUE, "movable_pulley"), (EQUAL_TORQUE, "sequential")]
    for a, b in pairs:
        if a in networks and b in networks:
            lines += [f"## {a} vs {b}", ""]
            lines += [_versus(rows, a, b, cls, m) for m in masses for cls in ("ejected", "held")]
            lines.append("")
    lines += ["## Every network", "",
              "| network | mass [g] | n | proximal first | held | ejected | caged | pulled_in |",
              "|---|---:|---:|---:|---|---|---|---|"]
    for net in networks:
        for m in masses:
            c = _pooled(rows, net, m)
            pf = f"{c['proximal_first']:.0%}" if c["n"] else "-"
            lines.append(f"| {net} | {m:g} | {c['n']} | {pf} | " + " | ".join(
                _fmt(c, k) for k in ("held", "ejected", "caged", "pulled_in")) + " |")
    return "\n".join(lines) + "\n"


def summary_table(summary: Sequence[Row]) -> str:
    """A plain-text table of the summary for the terminal."""
    cols = ("held", "caged", "ejected", "pulled_in", "dropped", "missed", "diverged")
    head = f"{'network':24s} {'object':24s} {'mass':>6s} {'n':>4s} {'nost':>4s} {'prox1':>6s} " + " ".join(
        f"{c[:8]:>8s}" for c in cols)
    lines = [head]
    for r in summary:
        pf = "-" if r["n"] == 0 else f"{r['proximal_first']:.2f}"
        lines.append(f"{r['network']:24s} {r['object']:24s} {r['mass_g']:6g} {r['n']:4d} {r['no_start']:4d} "
                     f"{pf:>6s} " + " ".join(f"{r[c]:8d}" for c in cols))
    return "\n".join(lines)
