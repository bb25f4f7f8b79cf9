"""Run the Fig. 13 study through `studio.engine` with resume, write its tables and figures, load them back."""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from studio.engine import make_runner
from studio.files import write_atomic
from studio.study.config import StudyConfig, StudyError
from studio.study.figures import write_maps
from studio.study.store import TRIALS_FILE, TrialLog, open_study_dir, read_config, read_trials
from studio.study.tables import (
    TRIAL_COLUMNS,
    conclusion_text,
    csv_text,
    map_rows,
    summary_rows,
)
from studio.study.tasks import NO_START, Task, run_task, tasks_of

Row = dict[str, Any]
Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class StudyResult:
    """A finished study: its config, every trial row (task order), the tables, the conclusion, figures."""

    config: StudyConfig
    trials: list[Row]
    summary: list[Row]
    map_rows: list[Row]
    conclusion: str
    figures: dict[str, Path] = field(default_factory=dict)
    out_dir: Path | None = None
    #: trials run by this call (the rest were read back from trials.jsonl)
    ran: int = 0


def _clean(v: Any) -> Any:
    """NaN as None, for JSON."""
    return None if isinstance(v, float) and math.isnan(v) else v


def run_study(config: StudyConfig, out_dir: str | Path, *, workers: int | None = None, scheduler: str | None = None,
              progress: Progress | None = None) -> StudyResult:
    """Run every trial of `config` not yet in `out_dir/trials.jsonl`, then write the tables and figures.

    Args:
        config: the study.
        out_dir: its folder; a folder of a different study is refused (StudyError naming the fields).
        workers: local worker processes (None: one per CPU; 0 or 1: in this process).
        scheduler: a Dask scheduler address instead of local processes.
        progress: `progress(done, total)` after each finished trial (done counts resumed ones too).
    """
    out = Path(out_dir)
    open_study_dir(out, config)
    tasks = tasks_of(config)
    done = read_trials(out)
    todo = [t for t in tasks if t.key not in done]
    total, finished = len(tasks), len(tasks) - len(todo)
    ran = 0
    if todo:
        with TrialLog(out) as log, make_runner(workers=workers, scheduler=scheduler) as runner:
            for _, row in runner.imap(run_task, todo):
                log.append(row)
                done[row["key"]] = row
                finished += 1
                ran += 1
                if progress is not None:
                    progress(finished, total)
    rows = [done[t.key] for t in tasks]
    result = _tables(config, rows, out, ran)
    return _write(result, out)


def _tables(config: StudyConfig, rows: list[Row], out: Path | None, ran: int = 0,
            figures: dict[str, Path] | None = None) -> StudyResult:
    return StudyResult(config, rows, summary_rows(rows), map_rows(rows),
                       conclusion_text(rows, config.networks, config.masses_g), dict(figures or {}), out, ran)


def _write(result: StudyResult, out: Path) -> StudyResult:
    write_atomic(out / "trials.csv", csv_text(result.trials, TRIAL_COLUMNS))
    write_atomic(out / "summary.csv", csv_text(result.summary))
    write_atomic(out / "summary.json", json.dumps([{k: _clean(v) for k, v in r.items()} for r in result.summary],
                                                  indent=1) + "\n")
    write_atomic(out / "map.csv", csv_text(result.map_rows))
    write_atomic(out / "conclusion.md", result.conclusion)
    figures = write_maps(result.map_rows, result.config.networks, out)
    return StudyResult(result.config, result.trials, result.summary, result.map_rows, result.conclusion, figures,
                       out, result.ran)


def load_study(out_dir: str | Path) -> StudyResult:
    """The result of a finished study folder (its tables recomputed from trials.jsonl)."""
    out = Path(out_dir)
    config = read_config(out)
    done = read_trials(out)
    tasks = tasks_of(config)
    missing = [t.key for t in tasks if t.key not in done]
    if missing:
        raise StudyError(f"{out / TRIALS_FILE}: {len(missing)} of {len(tasks)} trials are missing (first: "
                         f"{missing[0]}); rerun `studio study fig13` with the same settings to finish it")
    figures = {p.stem: p for p in sorted(out.glob("map_*.png"))}
    return _tables(config, [done[t.key] for t in tasks], out, 0, figures)


def representative_trial(result: StudyResult, network: str, object: str, diameter_mm: float,
                         mass_g: float | None, gap_mm: float) -> Task:
    """The task (plain data; `studio.study.tasks.run_task` reruns it) of the cell's trial whose outcome is
    the cell's modal class (a tie goes to the class met first in seed order; no_start only if every
    trial of the cell is one); mass_g None pools the cell over every mass."""
    cell = [r for r in result.trials if r["network"] == network and r["object"] == object
            and math.isclose(float(r["diameter_mm"]), float(diameter_mm), abs_tol=0.05)
            and (mass_g is None or math.isclose(float(r["mass_g"]), float(mass_g)))
            and abs(float(r["gap_mm"]) - float(gap_mm)) < 1e-3]
    if not cell:
        raise StudyError(f"no trial of network={network!r}, object={object!r}, diameter_mm={diameter_mm!r}, "
                         f"mass_g={mass_g!r}, gap_mm={gap_mm!r} in this study; see its trials.csv for the cells")
    ran = [r for r in cell if r["outcome"] != NO_START] or cell
    modal = Counter(r["outcome"] for r in ran).most_common(1)[0][0]
    row = next(r for r in ran if r["outcome"] == modal)
    c = result.config
    return Task(row["network"], row["object"], float(row["mass_g"]), float(row["gap_mm"]), int(row["seed"]),
                c.trial, c.engine, dict(c.design))


def study_tasks(config: StudyConfig) -> Sequence[Task]:
    """Every task of a study, in table order (for a report or a sensitivity analysis)."""
    return tasks_of(config)
