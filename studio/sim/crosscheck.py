"""The cross-check: every trial in pybullet and in MuJoCo from the same pose; where the verdicts agree.

Both engines start from the same `start_layout` (same seed, same jitter draws), or from the same
planned grasps of a pool, and are judged by the same classifier (`studio.sim.outcome`). Each
disagreement is re-run in both engines at half their step (with `verify`, every trial already is:
`studio.sim.verify`): an engine whose verdict changes with the step is marginal there, which names
the likelier artefact. Agreement is counted on the verdicts at each engine's recipe step. The
table also gives each engine's squeeze and its reason (where contact was lost), and over the grips
both engines hold, the median MuJoCo / pybullet squeeze ratio.
"""

from __future__ import annotations

import statistics
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from studio.design import MECHANISMS, GripperDesign
from studio.errors import StudioError
from studio.sim.compare import Cell, planned_cells, run_cell

ENGINE_PAIR = ("pybullet", "mujoco")
#: Lift outcomes in which the object came up with the gripper.
CARRIED = ("held", "pulled_in")


@dataclass(frozen=True)
class Disagreement:
    """One (object, mechanism, seed) whose verdicts differ, with what each engine says at half step."""

    object_name: str
    mechanism: str
    seed: int
    outcome: dict[str, str]  # engine -> outcome at its recipe step
    halved: dict[str, str]  # engine -> outcome at half that step
    squeeze_n: dict[str, float]
    reason: dict[str, str]
    contact_lost_s: dict[str, float | None] | None = None

    @property
    def cause(self) -> str:
        """Which engine is marginal here (its verdict changes when its step is halved), if either."""
        flips = [e for e in ENGINE_PAIR if self.halved.get(e) not in (None, self.outcome[e])]
        if not flips:
            return "both engines keep their verdict at half step: a modelling difference, not step size"
        return "; ".join(f"{e} changes {self.outcome[e]} -> {self.halved[e]} at half step" for e in flips)


@dataclass(frozen=True)
class CrossCheck:
    rows: list[dict[str, Any]]  # one per engine per cell (compare rows with an "engine" column)
    disagreements: list[Disagreement]
    trial: str

    def pairs(self) -> list[tuple[dict[str, Any], dict[str, Any]]]:
        by_key: dict[tuple[str, str, int], dict[str, dict[str, Any]]] = {}
        for r in self.rows:
            by_key.setdefault((r["object"], r["mechanism"], r["seed"]), {})[r["engine"]] = r
        return [(v["pybullet"], v["mujoco"]) for v in by_key.values() if len(v) == 2]

    def agreement(self, mechanism: str | None = None) -> tuple[int, int]:
        """(agreeing, total) over the cells, optionally of one mechanism (verdicts at the recipe step)."""
        pairs = [p for p in self.pairs() if mechanism is None or p[0]["mechanism"] == mechanism]
        return sum(verdict(a) == verdict(b) for a, b in pairs), len(pairs)

    def carry_agreement(self) -> tuple[int, int]:
        """(agreeing, total) on the coarser question of a lift: is the object carried through it
        (held or pulled_in) in both engines or in neither."""
        pairs = self.pairs()
        return sum((verdict(a) in CARRIED) == (verdict(b) in CARRIED) for a, b in pairs), len(pairs)

    def marginal(self) -> dict[str, int]:
        """engine -> trials whose verdict changed at half step (with verify; zeros without)."""
        return {e: sum(r["engine"] == e and r["outcome"] == "marginal" for r in self.rows) for e in ENGINE_PAIR}

    def squeeze_ratio(self) -> float | None:
        """Median MuJoCo / pybullet total squeeze over the agreed grips (both held, or both pulled_in; None: none)."""
        ratios = [b["squeeze_n"] / a["squeeze_n"] for a, b in self.pairs()
                  if verdict(a) == verdict(b) in CARRIED and a.get("squeeze_n") and b.get("squeeze_n")]
        return statistics.median(ratios) if ratios else None

    def summary(self) -> str:
        agree, total = self.agreement()
        pct = 100.0 * agree / total if total else 0.0
        lines = [f"cross-check of the {self.trial} trial, pybullet vs MuJoCo: verdicts agree in {agree} of "
                 f"{total} trials ({pct:.0f} %)"]
        for mech in sorted({r["mechanism"] for r in self.rows}, key=MECHANISMS.index):
            a, n = self.agreement(mech)
            lines.append(f"  {mech:15s} {a}/{n}")
        if self.trial == "lift":
            c, n = self.carry_agreement()
            lines.append(f"  carried through the lift (held or pulled_in) in both or in neither: {c} of {n}")
        ratio = self.squeeze_ratio()
        lines.append("  squeeze of the agreed grips (held or pulled_in in both), median MuJoCo / pybullet: "
                     + (f"{ratio:.2f}" if ratio is not None else "no grip held by both"))
        if any(r["outcome"] == "marginal" for r in self.rows):
            lines.append("  verdicts that change at half step (--verify): "
                         + ", ".join(f"{e} {n}" for e, n in self.marginal().items()))
        if self.disagreements:
            lines.append("disagreements (object, mechanism, seed: pybullet / MuJoCo; at half step; squeeze; "
                         "contact lost; cause):")
        for d in self.disagreements:
            lost = d.contact_lost_s or {}
            lines.append(f"  {d.object_name}, {d.mechanism}, seed {d.seed}: {d.outcome['pybullet']} / "
                         f"{d.outcome['mujoco']}; half step {d.halved.get('pybullet', '?')} / "
                         f"{d.halved.get('mujoco', '?')}; squeeze {d.squeeze_n['pybullet']:.1f} / "
                         f"{d.squeeze_n['mujoco']:.1f} N; contact lost {_at(lost.get('pybullet'))} / "
                         f"{_at(lost.get('mujoco'))}; {d.cause}")
            for e in ENGINE_PAIR:
                lines.append(f"      {e}: {d.reason[e]}")
        return "\n".join(lines)


def cross_check(design: GripperDesign, objects: Sequence[str], mechanisms: Sequence[str] = MECHANISMS, *,
                trial: str = "lift", seeds: Sequence[int] = (0,), workers: int | None = None,
                progress: Callable[[int, int], None] | None = None, approach: str = "top",
                halve_on_disagreement: bool = True, grasps: str | None = None, verify: bool = False) -> CrossCheck:
    """Run every (object, mechanism, seed) in both engines; re-run each disagreement at half step.

    `grasps` ("POOL.npz:all" or ":K") starts from planned grasps of `objects` instead of the preset;
    `verify` runs every trial at half step too (`studio.sim.verify`), which then gives the half-step
    verdicts of the disagreements without a re-run.

    Raises:
        StudioError: an unknown mechanism, or a trial MuJoCo does not run (pick_place).
    """
    from studio.engine import make_runner

    bad = [m for m in mechanisms if m not in MECHANISMS]
    if bad:
        raise StudioError(f"mechanism {bad[0]!r} is unknown; choose from: {', '.join(MECHANISMS)}")
    if trial not in ("close", "lift"):
        raise StudioError(f"trial {trial!r} cannot be cross-checked; MuJoCo runs close and lift")
    d = design.to_dict()
    starts = planned_cells(grasps, objects) if grasps else [(o, None) for o in objects]
    cells = [Cell(d, o, m, trial, sd, approach, e, verify=verify, grasp=g) for o, g in starts for m in mechanisms
             for sd in seeds for e in ENGINE_PAIR]
    grasp_of = dict(starts)
    with make_runner(workers=workers) as runner:
        rows = list(runner.map(run_cell, cells, progress=progress))
        result = CrossCheck(rows, [], trial)
        split = [(a, b) for a, b in result.pairs() if verdict(a) != verdict(b)]
        halved: list[dict[str, Any]] = []
        if verify:
            halved = [{**r, "outcome": half_step_verdict(r)} for pair in split for r in pair]
        elif halve_on_disagreement and split:
            again = [Cell(d, r["object"], r["mechanism"], trial, r["seed"], approach, r["engine"],
                          0.5 * float(r["time_step_s"]), grasp=grasp_of.get(r["object"]))
                     for pair in split for r in pair if r.get("time_step_s")]
            halved = list(runner.map(run_cell, again))
    return CrossCheck(rows, [_disagreement(a, b, halved) for a, b in split], trial)


def verdict(row: dict[str, Any]) -> str:
    """A row's verdict at its engine's recipe step (the first of a --verify pair, else its outcome)."""
    runs = str(row.get("verify_outcomes") or "").split(" / ")
    return runs[0] if len(runs) == 2 else str(row["outcome"])


def half_step_verdict(row: dict[str, Any]) -> str:
    """A --verify row's verdict at half its step (its outcome if it was not verified)."""
    runs = str(row.get("verify_outcomes") or "").split(" / ")
    return runs[1] if len(runs) == 2 else str(row["outcome"])


def _at(t: float | None) -> str:
    return "never" if t is None else f"{t:.2f} s"


def _disagreement(a: dict[str, Any], b: dict[str, Any], halved: list[dict[str, Any]]) -> Disagreement:
    key = (a["object"], a["mechanism"], a["seed"])
    half = {r["engine"]: r["outcome"] for r in halved if (r["object"], r["mechanism"], r["seed"]) == key}

    def lost(r: dict[str, Any]) -> float | None:
        v = r.get("contact_lost_s")
        return None if v in ("", None) else float(v)

    return Disagreement(a["object"], a["mechanism"], int(a["seed"]),
                        {"pybullet": verdict(a), "mujoco": verdict(b)}, half,
                        {"pybullet": float(a.get("squeeze_n") or 0.0), "mujoco": float(b.get("squeeze_n") or 0.0)},
                        {"pybullet": a.get("reason") or a.get("error", ""),
                         "mujoco": b.get("reason") or b.get("error", "")},
                        {"pybullet": lost(a), "mujoco": lost(b)})
