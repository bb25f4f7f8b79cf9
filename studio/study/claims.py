"""The paper's numeric claims and the explicit rules that turn our numbers into a verdict for each.

Pure arithmetic on plain dicts (the measured inputs of `studio report`, `studio.study.report_inputs`), so
a verdict can be checked on synthetic numbers. Every verdict is one of VERDICTS and is computed here from
the numbers; no verdict is written by hand. The rules are listed in `Claim.rule` and printed beside the
report's table (docs/report.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from studio.optimise import PAPER_LENGTHS_MM, PAPER_POOL_SIZE, PAPER_PULLEY_RATIO
from studio.study.stats import intervals_separate, wilson_interval

REPRODUCED, DIFFERS, REFUTED, NOT_RESOLVED = "reproduced", "differs", "refuted", "not resolved"
VERDICTS = (REPRODUCED, DIFFERS, REFUTED, NOT_RESOLVED)
#: Tolerances of the rules (docs/report.md says why each is what it is).
LENGTH_TOLERANCE_MM = 2.0
POOL_TOLERANCE_RATIO = 0.05
RATIO_TOLERANCE = 0.10
RATIO_MIN_R2 = 0.8
SPRINGS_MATCH = 0.005
SENSING_THRESHOLD = 0.9
MIN_SEEDS = 5


@dataclass(frozen=True)
class Claim:
    """One numeric claim of the paper: where it is, what it says, the verdict rule and the figure."""

    id: str
    section: str
    statement: str
    paper_value: str
    rule: str
    figure: str  # key of the figure that shows it


@dataclass(frozen=True)
class Row:
    """The report's line for one claim."""

    claim: Claim
    ours: str
    verdict: str
    why: str


Inputs = Mapping[str, Any]

CLAIMS: tuple[Claim, ...] = (
    Claim("link_lengths", "§IV, Table 1", "simulated annealing of Q within Table 1's bounds gives the link lengths",
          "knuckle 34.2 / proximal 58.4 / distal 44.4 mm",
          f"reproduced: with at least {MIN_SEEDS} seeds, every paper length lies within our optima's [min, max] "
          f"widened by {LENGTH_TOLERANCE_MM:g} mm; differs: one lies outside; not resolved: fewer seeds",
          "anneal_spread"),
    Claim("pool_size", "§III-B", "a pool of 760 grasps planned over 18 household objects", "760 grasps",
          f"reproduced: our pool at the default design is within {POOL_TOLERANCE_RATIO:.0%} of 760; differs: outside",
          "pool"),
    Claim("pulley_ratio_design", "§IV", "the gripper is built with the pulley ratio r1/r2 = 1.35", "1.35",
          "reproduced: the default design's r1/r2 is 1.35 to 0.5 %; differs: otherwise", "pulley_readings"),
    Claim("pulley_ratio_regression", "§IV", "a regression of the joint angles over the grasps gives r1/r2 = 1.35",
          "1.35",
          f"reproduced: the reading that depends on the objects (final angles of two-link grasps) is within "
          f"{RATIO_TOLERANCE:.0%} of 1.35 with R² ≥ {RATIO_MIN_R2}; differs: outside with R² ≥ {RATIO_MIN_R2}; not "
          "resolved: R² below (not a line); the free-motion reading is reported but decides nothing when it equals "
          f"the springs' own (r2·k1)/(r1·k2) to {SPRINGS_MATCH:.1%}", "pulley_readings"),
    Claim("grasp_state_sensing", "§II, §IV", "the joint hall sensors (and the motor) tell the grasp state",
          "stated, no rate given",
          f"reproduced: the Wilson 95 % interval of the held-or-not agreement with the simulator lies above "
          f"{SENSING_THRESHOLD:.0%}; differs: it lies below; not resolved: it straddles {SENSING_THRESHOLD:.0%}",
          "sensing"),
    Claim("fig13", "§IV, Fig. 13", "closing the links one by one ejects a light object that the movable pulley holds",
          "ejection with sequential closing, none with the movable pulley",
          "the claim is about light objects, so the lightest mass studied decides. reproduced: there the sequential "
          "network (equal torque when studied) is ejected more often than movable_pulley, Wilson 95 % intervals "
          "apart; differs: that holds only at heavier masses; refuted: movable_pulley is ejected more often, "
          "intervals apart, at some mass and the reverse nowhere; not resolved: the intervals overlap at every mass",
          "fig13"),
    Claim("ejection_map", "§IV, Fig. 13", "where the ejection happens: it depends on the object's size and where it "
          "sits in the hand", "shown for one object",
          "reproduced: some (diameter, palm gap) cell of the study's map has sequential ejected more often than "
          "movable_pulley with Wilson intervals apart; refuted: only the reverse occurs; not resolved: no cell "
          "separates", "ejection_map"),
    Claim("assumed_values", "§II-IV, values left out",
          "the conclusions hold for the values the paper does not give (ours are assumptions)", "not given",
          "reproduced: no assumed field moved ±20 % flips a Fig. 13 or hold-rate conclusion or moves a rate beyond "
          "its Wilson interval; not resolved: some field does (they are listed)", "sensitivity"),
)


def _fmt(x: Any, digits: int = 3) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{float(x):.{digits}g}"


def _spread(s: Mapping[str, Any] | None, unit: str = "") -> str:
    if not s or not s.get("n"):
        return "n/a"
    return f"{_fmt(s['median'])}{unit} (min {_fmt(s['min'])}, max {_fmt(s['max'])}, n {s['n']})"


def link_lengths(inp: Inputs) -> tuple[str, str, str]:
    a = inp.get("anneal")
    if not a or not a.get("seeds"):
        return "not measured", NOT_RESOLVED, "no annealing run was given or finished"
    ours = "; ".join(f"{f.split('_')[0]} {_spread(a['best_mm'][f], ' mm')}" for f in PAPER_LENGTHS_MM)
    ours += f"; Q {_spread(a['best_quality'])}, the paper's design Q {_spread(a.get('paper_quality'))}"
    if len(a["seeds"]) < MIN_SEEDS:
        return ours, NOT_RESOLVED, f"{len(a['seeds'])} seed(s) finished, fewer than {MIN_SEEDS}: the spread is unknown"
    outside = [f for f, v in PAPER_LENGTHS_MM.items()
               if not a["best_mm"][f]["min"] - LENGTH_TOLERANCE_MM <= v <= a["best_mm"][f]["max"] + LENGTH_TOLERANCE_MM]
    if not outside:
        return ours, REPRODUCED, "every paper length lies within our seeds' range"
    pq, bq = (a.get("paper_quality") or {}).get("median"), a["best_quality"]["median"]
    why = f"outside our seeds' range: {', '.join(f.split('_')[0] for f in outside)}"
    if pq is not None and bq:
        why += f"; our objective scores the paper's design {_fmt(pq)} against our optima's median {_fmt(bq)}"
    return ours, DIFFERS, why


def pool_size(inp: Inputs) -> tuple[str, str, str]:
    p = inp.get("pool")
    if not p:
        return "not measured", NOT_RESOLVED, "no pool was planned"
    n = int(p["num_grasps"])
    ours = f"{n} grasps on {p['objects_with_grasps']} of {p['num_objects']} objects ({p['per_object']} asked each)"
    off = abs(n - PAPER_POOL_SIZE) / PAPER_POOL_SIZE
    if off <= POOL_TOLERANCE_RATIO:
        return ours, REPRODUCED, f"{off:.1%} from 760 (the size follows from the grasps asked per object)"
    return ours, DIFFERS, f"{off:.1%} from 760: objects without grasps or grasps the planner could not find"


def pulley_ratio_design(inp: Inputs) -> tuple[str, str, str]:
    d = inp.get("design") or {}
    r = d.get("pulley_ratio")
    if r is None:
        return "not measured", NOT_RESOLVED, "no design given"
    ours = f"r1/r2 = {_fmt(r, 4)}; the springs impose {_fmt(d.get('free_closing_ratio'), 4)} on free closing"
    if abs(r / PAPER_PULLEY_RATIO - 1) <= SPRINGS_MATCH:
        return ours, REPRODUCED, "a design input, taken from the paper"
    return ours, DIFFERS, "the design's radii give another ratio"


def pulley_ratio_regression(inp: Inputs) -> tuple[str, str, str]:
    a = inp.get("anneal") or {}
    rd = a.get("readings") or {}
    contact, free = rd.get("contact_regression"), rd.get("regression")
    if not contact or not contact["ratio"].get("n"):
        return "not measured", NOT_RESOLVED, "no pool analysis of an annealing optimum was found"
    names = {"regression": "free motion", "regression_with_stops": "with preload/stop phases",
             "contact_regression": "final angles of two-link grasps"}
    ours = "; ".join(f"{names[k]} {_spread(v['ratio'])} (R² median {_fmt(v['r_squared']['median'])})"
                     for k, v in rd.items() if v["ratio"].get("n"))
    springs = (a.get("free_closing_ratio") or {}).get("median")
    note = ""
    if free and springs and abs(free["ratio"]["median"] / springs - 1) <= SPRINGS_MATCH:
        note = f"the free-motion reading is the springs' own {_fmt(springs, 4)}, not evidence about the objects; "
    ratio, r2 = contact["ratio"]["median"], contact["r_squared"]["median"]
    if r2 is None or not math.isfinite(r2) or r2 < RATIO_MIN_R2:
        return ours, NOT_RESOLVED, note + f"the grasp-angle reading is not a line (R² {_fmt(r2)})"
    if abs(ratio / PAPER_PULLEY_RATIO - 1) <= RATIO_TOLERANCE:
        return ours, REPRODUCED, note + "the grasp-angle reading agrees with 1.35"
    return ours, DIFFERS, note + f"the grasp-angle reading gives {_fmt(ratio)}"


def grasp_state_sensing(inp: Inputs) -> tuple[str, str, str]:
    s = inp.get("sensing")
    if not s or not s.get("num_scored"):
        return "not measured", NOT_RESOLVED, "no sensing trials were run"
    n = int(s["num_scored"])
    k = round(float(s["held_agreement_ratio"]) * n)
    lo, hi = wilson_interval(k, n)
    ours = (f"held or not right in {k} of {n} ({lo:.0%}-{hi:.0%}); every outcome right in "
            f"{round(float(s['agreement_ratio']) * n)} of {n} ({s.get('engine', '')} lift trials)")
    if lo >= SENSING_THRESHOLD:
        return ours, REPRODUCED, f"the interval lies above {SENSING_THRESHOLD:.0%}"
    if hi < SENSING_THRESHOLD:
        return ours, DIFFERS, f"the interval lies below {SENSING_THRESHOLD:.0%}"
    return ours, NOT_RESOLVED, f"the interval straddles {SENSING_THRESHOLD:.0%}"


def pooled(summary: Sequence[Mapping[str, Any]], network: str, mass: float, cls: str) -> tuple[int, int]:
    rows = [r for r in summary if r["network"] == network and float(r["mass_g"]) == float(mass)]
    return sum(int(r[cls]) for r in rows), sum(int(r["n"]) for r in rows)


def _sequential(networks: Sequence[str]) -> str | None:
    return next((n for n in ("sequential_equal_torque", "sequential") if n in networks), None)


def fig13(inp: Inputs) -> tuple[str, str, str]:
    st = inp.get("study")
    summary = (st or {}).get("summary") or []
    nets = sorted({r["network"] for r in summary})
    seq = _sequential(nets)
    if not summary or seq is None or "movable_pulley" not in nets:
        return "not measured", NOT_RESOLVED, "no study with movable_pulley and a sequential network"
    parts: list[str] = []
    seq_more: list[str] = []
    mp_more: list[str] = []
    for m in sorted({float(r["mass_g"]) for r in summary}):
        (ka, na), (kb, nb) = pooled(summary, seq, m, "ejected"), pooled(summary, "movable_pulley", m, "ejected")
        ia, ib = wilson_interval(ka, na), wilson_interval(kb, nb)
        parts.append(f"{m:g} g: {seq} {ka}/{na} vs movable_pulley {kb}/{nb}")
        if na and nb and intervals_separate(ia, ib):
            (seq_more if ka / na > kb / nb else mp_more).append(f"{m:g} g")
    ours = "ejected " + "; ".join(parts)
    lightest = f"{min(float(r['mass_g']) for r in summary):g} g"
    if lightest in seq_more:
        return ours, REPRODUCED, f"{seq} ejected more often, intervals apart, at {', '.join(seq_more)}"
    if seq_more:
        return ours, DIFFERS, (f"{seq} is ejected more often, intervals apart, only at {', '.join(seq_more)}; at "
                               f"{lightest}, the light case the paper describes, the intervals overlap")
    if mp_more:
        return ours, REFUTED, f"movable_pulley ejected more often, intervals apart, at {', '.join(mp_more)}"
    return ours, NOT_RESOLVED, "the Wilson intervals overlap at every mass"


def ejection_map(inp: Inputs) -> tuple[str, str, str]:
    rows = [r for r in ((inp.get("study") or {}).get("map_rows") or []) if str(r.get("mass_g")) == "all"]
    seq = _sequential(sorted({r["network"] for r in rows}))
    if not rows or seq is None:
        return "not measured", NOT_RESOLVED, "no map of a study with a sequential network"
    cells: dict[tuple[float, float], dict[str, tuple[int, int]]] = {}
    for r in rows:
        k = round(float(r["ejected_rate"] or 0.0) * int(r["n"])) if r["n"] else 0
        cells.setdefault((float(r["diameter_mm"]), float(r["gap_mm"])), {})[r["network"]] = (k, int(r["n"]))
    seq_more = mp_more = 0
    for c in cells.values():
        if seq in c and "movable_pulley" in c and c[seq][1] and c["movable_pulley"][1]:
            ia, ib = wilson_interval(*c[seq]), wilson_interval(*c["movable_pulley"])
            if intervals_separate(ia, ib):
                seq_more += ia[0] > ib[1]
                mp_more += ib[0] > ia[1]
    ejecting = sum(1 for c in cells.values() if c.get(seq, (0, 0))[0])
    ours = (f"{len(cells)} (diameter, gap) cells; {seq} ejects in {ejecting}; intervals apart: {seq} more in "
            f"{seq_more}, movable_pulley more in {mp_more}")
    if seq_more:
        return ours, REPRODUCED, f"{seq_more} cell(s) where {seq} ejects more, intervals apart"
    if mp_more:
        return ours, REFUTED, f"only cells where movable_pulley ejects more ({mp_more})"
    return ours, NOT_RESOLVED, "no cell's intervals separate"


def assumed_values(inp: Inputs) -> tuple[str, str, str]:
    s = inp.get("sensitivity")
    if not s:
        return "not measured", NOT_RESOLVED, "no sensitivity analysis was given or run"
    deciding = s.get("deciding_fields") or {}
    n = len({v["field"] for v in s.get("variants", []) if v["field"]})
    ours = f"{n} fields moved ±20 %; deciding: {', '.join(deciding) or 'none'}"
    if not deciding:
        return ours, REPRODUCED, "no variant flips a conclusion or leaves an interval"
    return ours, NOT_RESOLVED, "the conclusions depend on values the paper does not give: " + ", ".join(deciding)


RULES: dict[str, Callable[[Inputs], tuple[str, str, str]]] = {
    "link_lengths": link_lengths, "pool_size": pool_size, "pulley_ratio_design": pulley_ratio_design,
    "pulley_ratio_regression": pulley_ratio_regression, "grasp_state_sensing": grasp_state_sensing,
    "fig13": fig13, "ejection_map": ejection_map, "assumed_values": assumed_values,
}


def evaluate(inputs: Inputs) -> list[Row]:
    """A row per claim of CLAIMS, its verdict computed by the claim's rule."""
    rows = []
    for c in CLAIMS:
        ours, verdict, why = RULES[c.id](inputs)
        assert verdict in VERDICTS
        rows.append(Row(c, ours, verdict, why))
    return rows
