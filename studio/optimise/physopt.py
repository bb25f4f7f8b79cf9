"""The physics optimisation's results: the front, the chosen design, its cross-check in the other engine, files.

No optuna here (`studio.optimise.search` drives the study); this module only reads Evaluations.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from studio.design import GripperDesign, design_to_text, write_atomic
from studio.engine import Runner
from studio.jsonable import finite_or_none
from studio.optimise.objective import OptimiseError
from studio.optimise.paper import PAPER_LENGTHS_MM
from studio.optimise.physics import (
    CONSTRAINTS,
    OUTCOME_COLUMNS,
    Evaluation,
    PhysicsBudget,
    evaluate_designs,
    outcome_table,
)

#: Per objective of `--objective`: (Evaluation attribute, direction) of each optimised quantity.
OBJECTIVES: dict[str, tuple[tuple[str, str], ...]] = {
    "hold": (("hold_rate", "maximize"),),
    "pareto": (("hold_rate", "maximize"), ("quality", "maximize"), ("mass_g", "minimize"),
               ("closing_time_s", "minimize"), ("aperture_mm", "maximize")),
}

#: The label's suffix of the scores on seeds the search never saw (`cross_check`'s holdout_seeds).
HELD_OUT = "held-out"

CHOICE_RULE = ("the feasible front point with the highest hold rate (ties: higher Q, then lower PLA mass, "
               "then the earlier trial)")


def dominates(a: Sequence[float], b: Sequence[float]) -> bool:
    """a Pareto-dominates b, both given as values to maximise."""
    return all(x >= y for x, y in zip(a, b, strict=True)) and any(x > y for x, y in zip(a, b, strict=True))


def front_of(history: Sequence[Evaluation], objectives: Sequence[tuple[str, str]]) -> tuple[int, ...]:
    """Indices of the feasible, non-dominated evaluations (an infeasible one is never on the front)."""
    sign = {"maximize": 1.0, "minimize": -1.0}
    pts = {i: [sign[d] * float(getattr(ev, n)) for n, d in objectives] for i, ev in enumerate(history)
           if ev.feasible and all(math.isfinite(float(getattr(ev, n))) for n, _ in objectives)}
    return tuple(i for i, p in pts.items() if not any(dominates(q, p) for j, q in pts.items() if j != i))


def choose(history: Sequence[Evaluation], front: Sequence[int]) -> int | None:
    """The chosen design's index by CHOICE_RULE (None: no feasible evaluation)."""
    if not front:
        return None
    return min(front, key=lambda i: (-history[i].hold_rate, -history[i].quality, history[i].mass_g, i))


@dataclass(frozen=True, eq=False)
class SearchResult:
    """A finished (or resumed-and-finished) physics search."""

    settings: Any  # studio.optimise.search.SearchSettings
    base: GripperDesign
    names: tuple[str, ...]
    history: tuple[Evaluation, ...]
    front: tuple[int, ...]
    chosen: int | None
    runner: str
    seconds: float
    cross: dict[str, Evaluation] = field(default_factory=dict)  # "chosen/pybullet", "paper/mujoco", …

    @classmethod
    def build(cls, settings: Any, base: GripperDesign, names: Sequence[str], history: Sequence[Evaluation],
              runner: str, seconds: float) -> SearchResult:
        front = front_of(history, settings.objectives)
        return cls(settings, base, tuple(names), tuple(history), front, choose(history, front), runner, seconds)

    @property
    def distinct_designs(self) -> int:
        """How many different designs were evaluated (NSGA-II may propose one again; it is not re-simulated)."""
        return len({tuple(sorted(ev.values.items())) for ev in self.history})

    def design(self, index: int) -> GripperDesign:
        """The design of evaluation `index` (its values on top of the base)."""
        return self.base.replace(**dict(self.history[index].values))

    @property
    def best_design(self) -> GripperDesign | None:
        return None if self.chosen is None else self.design(self.chosen)

    def paper_design(self) -> GripperDesign:
        """The base with the paper's 34.2 / 58.4 / 44.4 mm links (the built-in default's link lengths)."""
        return self.base.replace(**PAPER_LENGTHS_MM)

    # ------------------------------------------------------------ tables and files

    def _columns(self) -> list[str]:
        return ["trial", "generation", *self.names, "feasible", "hold_rate", "hold_low", "hold_high", "held",
                "trials", "Q", "mass_g", "closing_time_s", "aperture_mm", *(f"c_{c}" for c in CONSTRAINTS),
                "on_front", "reason", "outcomes"]

    def _row(self, i: int) -> list[Any]:
        ev = self.history[i]
        lo, hi = ev.hold_interval
        return [i, i // self.settings.population, *(_num(ev.values[n]) for n in self.names), int(ev.feasible),
                *(_num(v) for v in (ev.hold_rate, lo, hi)), ev.held, ev.trials,
                *(_num(v) for v in (ev.quality, ev.mass_g, ev.closing_time_s, ev.aperture_mm)),
                *(_num(ev.constraints[c]) for c in CONSTRAINTS), int(i in self.front), ev.reason,
                json.dumps({k: dict(sorted(v.items())) for k, v in ev.outcomes.items()}, sort_keys=True)]

    def history_csv(self, rows: Sequence[int] | None = None) -> str:
        """Every evaluation (or the given rows): variables, objectives, constraints, feasibility, outcomes."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self._columns())
        for i in range(len(self.history)) if rows is None else rows:
            w.writerow(self._row(i))
        return buf.getvalue()

    def outcome_rows(self) -> list[dict[str, Any]]:
        """Per object: the chosen and the paper's design in both engines, one count per outcome."""
        if self.chosen is None:
            return []
        engine = self.settings.budget.engine
        evs = {f"chosen/{engine}": self.history[self.chosen], **self.cross}
        return outcome_table(evs, self.settings.budget.objects)

    def outcomes_csv(self) -> str:
        buf = io.StringIO()
        w = csv.DictWriter(buf, ["object", "design", *OUTCOME_COLUMNS, "trials"], lineterminator="\n")
        w.writeheader()
        w.writerows(self.outcome_rows())
        return buf.getvalue()

    def to_dict(self) -> dict[str, Any]:
        chosen = None if self.chosen is None else {
            "trial": self.chosen, "rule": CHOICE_RULE if self.settings.objective == "pareto"
            else "the feasible trial with the highest hold rate (ties: higher Q, lower mass, earlier trial)",
            "values": dict(self.history[self.chosen].values), **_summary(self.history[self.chosen])}
        return {"settings": self.settings.to_dict(), "num_evaluations": len(self.history),
                "distinct_designs": self.distinct_designs,
                "num_feasible": sum(ev.feasible for ev in self.history), "front": list(self.front),
                "chosen": chosen, "paper_links_mm": dict(PAPER_LENGTHS_MM),
                "cross_check": {k: _summary(v) for k, v in self.cross.items()},
                "runner": self.runner, "seconds": self.seconds,
                "simulated_seconds": {"plan": sum(ev.plan_s for ev in self.history),
                                      "trials": sum(ev.sim_s for ev in self.history)}}

    def save(self, out_dir: str | Path, *, plot: bool = True) -> dict[str, Path]:
        """Write history.csv, pareto.csv, outcomes.csv, best_design.toml, result.json and pareto.png."""
        out = Path(out_dir)
        paths = {"history": write_atomic(out / "history.csv", self.history_csv()),
                 "pareto": write_atomic(out / "pareto.csv", self.history_csv(self.front)),
                 "outcomes": write_atomic(out / "outcomes.csv", self.outcomes_csv()),
                 "result": write_atomic(out / "result.json",
                                       json.dumps(finite_or_none(self.to_dict()), indent=2) + "\n")}
        if self.best_design is not None:
            paths["best_design"] = write_atomic(out / "best_design.toml", design_to_text(self.best_design, "toml"))
        if plot:
            paths["plot"] = write_atomic(out / "pareto.png", front_png(self.history, self.front,
                                                                       self.settings.objective))
        return paths


def _num(v: float) -> str:
    return "" if not math.isfinite(float(v)) else repr(round(float(v), 6))


def _summary(ev: Evaluation) -> dict[str, Any]:
    lo, hi = ev.hold_interval
    return {"feasible": ev.feasible, "hold_rate": ev.hold_rate, "hold_wilson95": [lo, hi], "held": ev.held,
            "trials": ev.trials, "quality": ev.quality, "mass_g": ev.mass_g, "closing_time_s": ev.closing_time_s,
            "aperture_mm": ev.aperture_mm, "reason": ev.reason}


def check_holdout_seeds(holdout_seeds: int) -> int:
    """`holdout_seeds` (see `cross_check`), or an OptimiseError naming it and what is allowed."""
    if holdout_seeds < 0:
        raise OptimiseError(f"holdout_seeds={holdout_seeds} is not allowed; allowed: >= 0 (0: no held-out scores)")
    return holdout_seeds


def cross_check(result: SearchResult, runner: Runner, holdout_seeds: int = 0) -> dict[str, Evaluation]:
    """The chosen design in the other engine, the paper's design in both (the same objects and grasps).

    With `holdout_seeds`, the chosen and the paper's design are also scored on that many planner
    seeds after the search's own (new grasps, new trial seeds) in the search's engine. The best of
    many noisy evaluations is biased upward (it was chosen for being high); the held-out score is not.
    """
    check_holdout_seeds(holdout_seeds)
    if result.chosen is None:
        return {}
    budget: PhysicsBudget = result.settings.budget
    other = replace(budget, engine=budget.other_engine())
    chosen = result.history[result.chosen]
    point = [[chosen.values[n] for n in result.names]]
    paper = result.paper_design()
    out = {f"chosen/{other.engine}": evaluate_designs(result.base, result.names, point, other, runner)[0],
           f"paper/{budget.engine}": evaluate_designs(paper, [], [[]], budget, runner)[0],
           f"paper/{other.engine}": evaluate_designs(paper, [], [[]], other, runner)[0]}
    if holdout_seeds:
        held = replace(budget, seeds=holdout_seeds, first_seed=budget.first_seed + budget.seeds)
        label = f"{budget.engine} {HELD_OUT}"
        out[f"chosen/{label}"] = evaluate_designs(result.base, result.names, point, held, runner)[0]
        out[f"paper/{label}"] = evaluate_designs(paper, [], [[]], held, runner)[0]
    return out


def point_label(i: int, ev: Evaluation) -> str:
    """One line per front point, as the browser's dropdown lists them."""
    return (f"#{i}: hold {ev.hold_rate:.0%}, Q {ev.quality:.3g}, {ev.mass_g:.0f} g, "
            f"{ev.closing_time_s:.2f} s, {ev.aperture_mm:.0f} mm")


def format_search(result: SearchResult) -> str:
    """The run in a few lines: evaluations, feasibility, the chosen design and its cross-check."""
    s = result.settings
    lines = [f"NSGA-II ({s.objective}): {len(result.history)} evaluations ({s.generations} generations of "
             f"{s.population}), {sum(e.feasible for e in result.history)} feasible, {len(result.front)} on the "
             f"front; {s.budget.num_trials} lift trials each on {s.budget.engine}; {result.seconds:.1f} s on "
             f"{result.runner}"]
    repeats = len(result.history) - result.distinct_designs
    if repeats:
        lines.append(f"  {result.distinct_designs} distinct designs: {repeats} proposals repeated an earlier design "
                     "and reused its evaluation")
    if result.chosen is None:
        return "\n".join([*lines, "no feasible design: see history.csv for each candidate's reason"])
    ev = result.history[result.chosen]
    lines.append(f"chosen: trial {result.chosen}, " + ", ".join(f"{n} {v:g}" for n, v in ev.values.items()))
    for label, e in {f"chosen/{s.budget.engine}": ev, **result.cross}.items():
        lo, hi = e.hold_interval
        lines.append(f"  {label:18s} hold {e.held}/{e.trials} = {e.hold_rate:.1%} (Wilson 95 % {lo:.1%} to "
                     f"{hi:.1%}), Q {e.quality:.3g}, {e.mass_g:.0f} g, closes in {e.closing_time_s:.2f} s, "
                     f"fits {e.aperture_mm:.0f} mm")
    held = [e for k, e in result.cross.items() if k.endswith(HELD_OUT)]
    if held:
        b = s.budget
        first = b.first_seed + b.seeds
        last = first + held[0].trials // (len(b.objects) * b.per_object) - 1
        lines.append(f"  ({HELD_OUT}: planner seeds {first}-{last}, which the search never used: new grasps and "
                     "trial seeds; the search's best is biased upward, this score is not)")
    lines.append("  (trials the planner could not plan or the simulator refused to start count as not held)")
    return "\n".join(lines)


def front_png(history: Sequence[Evaluation], front: Sequence[int], objective: str) -> bytes:
    """Hold rate against Q (pareto; colour: PLA mass) or against the trial (hold); the front ringed."""
    buf = io.BytesIO()
    _front_figure(history, front, objective).savefig(buf, format="png")
    return buf.getvalue()


def front_rgb(history: Sequence[Evaluation], front: Sequence[int], objective: str) -> Any:
    """The same plot as an (H, W, 3) uint8 array (what the browser panel shows)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = _front_figure(history, front, objective, size=(5.0, 3.2))
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()


def _front_figure(history: Sequence[Evaluation], front: Sequence[int], objective: str,
                  size: tuple[float, float] = (7.0, 4.5)) -> Any:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=100)
    ax = fig.add_subplot(1, 1, 1)
    ok = [i for i, e in enumerate(history) if e.feasible]
    bad = [i for i, e in enumerate(history) if not e.feasible]
    x = (lambda i: history[i].quality) if objective == "pareto" else (lambda i: float(i))
    if objective == "pareto" and ok:
        sc = ax.scatter([x(i) for i in ok], [history[i].hold_rate for i in ok], s=18,
                        c=[history[i].mass_g for i in ok], cmap="viridis")
        fig.colorbar(sc, ax=ax, label="PLA mass [g]")
    else:
        ax.scatter([x(i) for i in ok], [history[i].hold_rate for i in ok], s=18, color="tab:blue")
    ax.scatter([x(i) for i in front], [history[i].hold_rate for i in front], s=70, facecolors="none",
               edgecolors="tab:red", label="front")
    if bad:
        ax.scatter([x(i) if objective != "pareto" else 0.0 for i in bad], [0.0] * len(bad), marker="x",
                   color="tab:gray", label="infeasible (not simulated)")
    ax.set_xlabel("Q (Σ wrench-space volume)" if objective == "pareto" else "trial")
    ax.set_ylabel("hold rate")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{objective}: {len(history)} evaluations, {len(ok)} feasible", fontsize=10)
    fig.tight_layout()
    return fig
