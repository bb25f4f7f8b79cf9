"""Running a sweep: every design on a runner (studio.engine), each result saved as it lands, resumable."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

from studio.batch.evaluate import DesignTask, evaluate_design
from studio.batch.schema import digest
from studio.batch.store import (
    Row,
    finished,
    sweep_manifest,
    table_rows,
    write_files,
    write_record,
    write_table,
)
from studio.batch.sweep import Sweep
from studio.design import GripperDesign, design_from_mapping
from studio.engine import InProcessRunner, Runner
from studio.errors import DesignError
from studio.files import remove_stale_temporaries, write_atomic


@dataclass(frozen=True)
class SweepResult:
    """What a run did and where the table is."""

    rows: tuple[Row, ...]
    num_designs: int
    num_computed: int
    num_skipped: int
    num_errors: int
    csv_path: Path
    json_path: Path
    seconds: float

    def to_dict(self) -> dict[str, object]:
        return {"num_designs": self.num_designs, "num_computed": self.num_computed,
                "num_skipped": self.num_skipped, "num_errors": self.num_errors,
                "csv": str(self.csv_path), "json": str(self.json_path), "seconds": self.seconds}


def design_id(fields: Mapping[str, object]) -> str:
    """A short, stable hash of a full field mapping (also of a refused one)."""
    return digest(dict(fields))[:16]


@dataclass
class _Plan:
    """The distinct designs of a sweep: what to compute, what a previous run finished, what was refused."""

    ids: list[str]
    first_point: dict[str, Mapping[str, object]]
    tasks: dict[str, DesignTask]
    num_skipped: int = 0
    num_refused: int = 0


def _plan(sweep: Sweep, points: list[dict[str, object]], designs_dir: Path, key: str) -> _Plan:
    plan = _Plan([], {}, {})
    outputs = sweep.outputs.to_dict()
    for point in points:
        requested = sweep.requested(point)
        refusal = ""
        try:
            design: GripperDesign | None = design_from_mapping(requested, source=sweep.source)
        except DesignError as exc:
            design, refusal = None, f"DesignError: {exc}"
        did = design_id(design.to_dict() if design is not None else requested)
        plan.ids.append(did)
        if did in plan.first_point:
            continue
        plan.first_point[did] = point
        if finished(designs_dir, did, key):
            plan.num_skipped += 1
        elif design is None:
            write_record(designs_dir, did, key, point, requested, {}, refusal, 0.0)
            plan.num_refused += 1
        else:
            plan.tasks[did] = DesignTask(did, design.to_dict(), outputs)
    return plan


def run_sweep(
    sweep: Sweep,
    out_dir: str | os.PathLike[str],
    runner: Runner | None = None,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> SweepResult:
    """Evaluate every design of `sweep` and write the per-design files and the results table.

    Args:
        sweep: from `load_sweep` or `parse_sweep`.
        out_dir: created if needed; a previous run's results there are reused (resume).
        runner: where designs are evaluated (`studio.engine.make_runner`); default in-process.
        progress: `progress(done, total)` as each design finishes (skipped ones count at once).

    Returns:
        The rows of the table and how many designs were computed, skipped and refused.
    """
    t0 = time.perf_counter()
    out = Path(out_dir)
    designs_dir = out / "designs"
    designs_dir.mkdir(parents=True, exist_ok=True)
    for folder in (out, designs_dir):  # what killed runs left: staging folders, temporaries
        remove_stale_temporaries(folder)
    key = sweep.outputs.key
    points = sweep.points()
    write_atomic(out / "sweep.json", json.dumps(sweep_manifest(sweep), indent=2, default=str) + "\n")

    plan = _plan(sweep, points, designs_dir, key)
    total = len(plan.first_point)
    done = plan.num_skipped + plan.num_refused
    if progress is not None and done:
        progress(done, total)

    todo = list(plan.tasks.values())
    runner = runner or InProcessRunner()
    for index, outcome in runner.imap(evaluate_design, todo):
        task = todo[index]
        write_files(designs_dir, task.design_id, outcome.files)
        write_record(designs_dir, task.design_id, key, plan.first_point[task.design_id], dict(task.fields),
                     dict(outcome.outputs), outcome.error, outcome.seconds, sorted(outcome.files))
        done += 1
        if progress is not None:
            progress(done, total)

    rows = table_rows(points, plan.ids, designs_dir)
    csv_path, json_path = write_table(out, rows, sweep)
    num_errors = sum(1 for r in rows if r["error"])
    return SweepResult(tuple(rows), len(points), len(todo) + plan.num_refused, plan.num_skipped, num_errors,
                       csv_path, json_path, time.perf_counter() - t0)
