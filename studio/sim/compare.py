"""Every mechanism on every object (the paper's Fig. 13 claim): outcomes, reasons, a CSV/Markdown table.

Each cell is one `run_trial` in its own pybullet client (workers are separate processes through
`studio.engine`). Nothing here knows a mechanism or an object by name: the table says what the
physics gave.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from studio.design import MECHANISMS, GripperDesign, write_atomic
from studio.errors import SimulationError, StudioError
from studio.sim.outcome import OUTCOME_CLASSES

COLUMNS = ("object", "mass_g", "mechanism", "engine", "trial", "approach", "seed", "grasp", "outcome", "reason",
           "first_contact", "squeeze_n_finger_0", "squeeze_n_finger_1", "approach_displacement_mm",
           "displacement_mm", "contact_lost_s", "slip_mm", "lifted_mm", "verify_outcomes", "limit_violation_rad",
           "sim_s", "error")
#: Table columns in this order: the taxonomy, then marginal (--verify), pick-and-place end states, errors.
COUNT_ORDER = (*OUTCOME_CLASSES, "marginal", "placed", "not_placed", "error")


@dataclass(frozen=True)
class Cell:
    """One (object, mechanism) trial to run; plain data so that it pickles to a worker."""

    design: dict[str, Any]
    object_name: str
    mechanism: str
    trial: str
    seed: int
    approach: str = "top"
    engine: str = "pybullet"
    time_step_s: float | None = None  # None: the engine's recipe
    verify: bool = False
    grasp: str | None = None  # "POOL.npz:K": start from planned grasp K (object_name is then its label)


def run_cell(cell: Cell) -> dict[str, Any]:
    """Run one trial and return its table row (a SimulationError becomes the row's error)."""
    from objects.library import get_object
    from studio.design import design_from_mapping
    from studio.sim.trial import run_trial

    design = design_from_mapping(cell.design)
    start = planned_start(cell.grasp) if cell.grasp else None
    obj = start.obj() if start is not None else get_object(cell.object_name)
    row: dict[str, Any] = {"object": cell.object_name, "mass_g": obj.mass_g, "mechanism": cell.mechanism,
                           "engine": cell.engine, "trial": cell.trial,
                           "approach": "planned" if start is not None else cell.approach, "seed": cell.seed,
                           "grasp": start.index if start is not None else ""}
    try:
        traj = run_trial(design, obj, cell.trial, mechanism=cell.mechanism, seed=cell.seed, approach=cell.approach,
                         engine=cell.engine, time_step_s=cell.time_step_s, verify=cell.verify, start=start)
    except SimulationError as exc:
        row.update(outcome="error", reason="", error=str(exc))
        return row
    m = traj.metrics
    first = [(float(traj.first_contact_t_s[i, j]), f"f{i}_{('prox', 'dist')[j]}")
             for i in range(2) for j in range(2) if math.isfinite(traj.first_contact_t_s[i, j])]
    numbers = (traj.metadata.get("verdict") or {}).get("numbers", {})
    verify = traj.metadata.get("verify") or {}
    row.update(
        outcome=traj.outcome, reason=traj.reason,
        first_contact=" < ".join(name for _, name in sorted(first)) or "none",
        **{k: ("" if numbers.get(k) is None else round(float(numbers[k]), 2))
           for k in ("squeeze_n_finger_0", "squeeze_n_finger_1", "approach_displacement_mm", "displacement_mm",
                     "contact_lost_s", "slip_mm", "lifted_mm")},
        verify_outcomes=" / ".join(verify.get("outcomes", [])),
        limit_violation_rad=round(float(traj.metadata["max_joint_limit_violation_rad"]), 3),
        squeeze_n=round(m.get("squeeze_n_finger_0", 0.0) + m.get("squeeze_n_finger_1", 0.0), 2),
        sim_s=round(float(traj.t_s[-1]), 2), error="", time_step_s=float(traj.metadata["time_step_s"]),
        squeeze_n_fingers=(m.get("squeeze_n_finger_0", 0.0), m.get("squeeze_n_finger_1", 0.0)))
    return row


def planned_start(spec: str) -> Any:
    """The GraspStart of 'POOL.npz:K' (one grasp)."""
    from studio.sim.grasp_start import GraspStart, parse_grasp_spec

    pool, indices, path = parse_grasp_spec(spec)
    return GraspStart.from_pool(pool, indices[0], source=path)


def planned_cells(spec: str, objects: Sequence[str] | None = None) -> list[tuple[str, str]]:
    """(label 'object#K', 'POOL.npz:K') for every grasp 'POOL.npz:all' or 'POOL.npz:K' names, optionally only
    those on `objects`."""
    from studio.sim.grasp_start import parse_grasp_spec

    pool, indices, path = parse_grasp_spec(spec)
    out = []
    for k in indices:
        name = pool.object_names[int(pool.object_index[k])]
        if objects is None or name in objects:
            out.append((f"{name}#{k}", f"{path}:{k}"))
    return out


@dataclass(frozen=True)
class Comparison:
    rows: list[dict[str, Any]]
    objects: list[str]
    mechanisms: list[str]
    trial: str
    approach: str = "top"
    verify: bool = False

    def counts(self) -> dict[str, dict[str, int]]:
        """mechanism -> outcome -> number of trials (objects x seeds), every class of the taxonomy
        (zeros included), then the others that occurred (marginal, placed, not_placed, error)."""
        out: dict[str, dict[str, int]] = {m: dict.fromkeys(OUTCOME_CLASSES, 0) for m in self.mechanisms}
        for r in self.rows:
            out[r["mechanism"]][r["outcome"]] = out[r["mechanism"]].get(r["outcome"], 0) + 1
        order = {k: i for i, k in enumerate(COUNT_ORDER)}
        return {m: dict(sorted(c.items(), key=lambda kv: order.get(kv[0], len(order)))) for m, c in out.items()}

    def marginal_count(self) -> int:
        """Trials whose verdict changed at half the time step (0 unless run with verify)."""
        return sum(r["outcome"] == "marginal" for r in self.rows)

    def taxonomy_table(self) -> str:
        """Markdown: mechanisms down, every outcome class across, counts over objects x seeds."""
        counts = self.counts()
        cols = [k for k in COUNT_ORDER if k in OUTCOME_CLASSES or any(c.get(k) for c in counts.values())]
        lines = ["| mechanism | " + " | ".join(cols) + " |", "|---|" + "---:|" * len(cols)]
        lines += [f"| {m} | " + " | ".join(str(c.get(k, 0)) for k in cols) + " |" for m, c in counts.items()]
        return "\n".join(lines) + "\n"

    def cell_outcomes(self, obj: str, mechanism: str) -> dict[str, int]:
        """outcome -> number of seeds, for one object and mechanism."""
        out: dict[str, int] = {}
        for r in self.rows:
            if r["object"] == obj and r["mechanism"] == mechanism:
                out[r["outcome"]] = out.get(r["outcome"], 0) + 1
        return out

    def summary(self) -> str:
        seeds = sorted({r["seed"] for r in self.rows})
        lines = [f"{self.trial} trial ({self.approach} approach), {len(self.objects)} objects x "
                 f"{len(self.mechanisms)} mechanisms x {len(seeds)} seed(s):"]
        for mech, c in self.counts().items():
            lines.append(f"  {mech:15s} " + ", ".join(f"{k} {v}" for k, v in c.items()))
        if self.verify:
            lines.append(f"  marginal verdicts (outcome changed at half the time step, twice the solver iterations): "
                         f"{self.marginal_count()} of {len(self.rows)}")
        split = [o for o in self.objects
                 if len({tuple(sorted(self.cell_outcomes(o, m).items())) for m in self.mechanisms}) > 1]
        lines.append("  objects where the mechanisms disagree: " + (", ".join(split) if split else "none"))
        return "\n".join(lines)

    def csv_text(self) -> str:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in self.rows:
            w.writerow({k: r.get(k, "") for k in COLUMNS})
        return buf.getvalue()

    def markdown(self) -> str:
        """Objects down, mechanisms across; a cell is the outcome (with slip), or counts over seeds."""
        seeds = sorted({r["seed"] for r in self.rows})
        head = "| object | mass [g] | " + " | ".join(self.mechanisms) + " |"
        sep = "|---|---:|" + "---|" * len(self.mechanisms)
        lines = [head, sep]
        for o in self.objects:
            mass = next((r["mass_g"] for r in self.rows if r["object"] == o), "")
            row = []
            for m in self.mechanisms:
                counts = self.cell_outcomes(o, m)
                if len(seeds) == 1 and counts:
                    r = next(r for r in self.rows if r["object"] == o and r["mechanism"] == m)
                    slip = r.get("slip_mm")
                    extra = f" ({r['verify_outcomes']})" if r.get("verify_outcomes") and r["outcome"] == "marginal" \
                        else (f" ({slip} mm)" if slip not in ("", None) else "")
                    row.append(r["outcome"] + extra)
                else:
                    row.append(", ".join(f"{k} {v}/{len(seeds)}" for k, v in sorted(counts.items())))
            lines.append(f"| {o} | {mass:g} | " + " | ".join(row) + " |")
        return "\n".join(lines) + "\n"

    def save(self, out_dir: str | os.PathLike[str]) -> dict[str, Path]:
        d = Path(out_dir)
        return {"csv": write_atomic(d / "comparison.csv", self.csv_text()),
                "markdown": write_atomic(d / "comparison.md", self.markdown() + "\n" + self.taxonomy_table() + "\n"
                                         + self.summary() + "\n")}


def compare(design: GripperDesign, objects: Sequence[str], mechanisms: Sequence[str] = MECHANISMS, *,
            trial: str = "lift", seeds: Sequence[int] = (0,), workers: int | None = None,
            progress: Callable[[int, int], None] | None = None, approach: str = "top",
            verify: bool = False, engine: str = "pybullet", grasps: str | None = None) -> Comparison:
    """Run every mechanism on every object and collect the table.

    Args:
        design: the design (its mechanism field is overridden per column).
        objects: library object names.
        mechanisms: tendon networks to compare.
        trial: "close", "lift" or "pick_place".
        seeds: every (object, mechanism) runs once per seed (placement jitter, sensor noise).
        workers: worker processes (None: one per CPU; 0/1: in this process).
        approach: "top" or "side" (see `run_trial`).
        verify: rerun every cell at half the time step and twice the solver iterations; cells whose
            outcome changes are `marginal` (`studio.sim.verify`).
        engine: "pybullet" or "mujoco" (`studio.sim.crosscheck` runs both).
        grasps: "POOL.npz:all" or "POOL.npz:K": start from these planned grasps (of `objects` only) instead
            of the approach preset; the table's rows are then 'object#K'.
        progress: `progress(done, total)` after each cell.
    """
    from studio.engine import make_runner

    bad = [m for m in mechanisms if m not in MECHANISMS]
    if bad:
        raise StudioError(f"mechanism {bad[0]!r} is unknown; choose from: {', '.join(MECHANISMS)}")
    starts = planned_cells(grasps, objects) if grasps else [(o, None) for o in objects]
    cells = [Cell(design.to_dict(), o, m, trial, sd, approach, engine, verify=verify, grasp=g)
             for o, g in starts for m in mechanisms for sd in seeds]
    with make_runner(workers=workers) as runner:
        rows = runner.map(run_cell, cells, progress=progress)
    return Comparison(list(rows), [o for o, _ in starts], list(mechanisms), trial, approach, verify)
