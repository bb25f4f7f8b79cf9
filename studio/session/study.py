"""The Session's Fig. 13 study: a finished study folder, its ejection map, and a cell's trial as a replay.

The study itself (`studio.study`: poses, networks, trials through `studio.engine`, resume) runs
from the CLI (`studio study fig13`) or from here; the Study tab shows its map over object
diameter x palm gap and replays, for a clicked cell, the trial whose outcome is the cell's most
common one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from studio.errors import StudioError
from studio.session.jobs import CancelFn, FractionFn, check_cancel
from studio.session.replay import Run, build_replay
from studio.session.simulation import SimulationPart
from studio.sim.outcome import OUTCOME_CLASSES
from studio.sim.trajectory import Trajectory
from studio.sim.trial import run_trial
from studio.study.config import StudyConfig, cylinder_name
from studio.study.run import StudyResult, load_study, representative_trial, run_study
from studio.study.stats import wilson_interval
from studio.study.tasks import task_inputs

#: The map's "network" that shows sequential's rate minus the movable pulley's.
DIFFERENCE = "sequential − movable_pulley"
#: The classes a map can show: the taxonomy.
MAP_CLASSES: tuple[str, ...] = OUTCOME_CLASSES
#: The map's mass that pools every mass of the study.
ALL_MASSES = "all"


@dataclass(frozen=True)
class StudyCell:
    """One cell of the map: its trials' count and the rate (with Wilson 95 % interval) of every class."""

    diameter_mm: float
    gap_mm: float
    n: int
    no_start: int
    proximal_first: float
    rates: dict[str, float]

    def interval(self, cls: str) -> tuple[float, float]:
        return wilson_interval(round(self.rates.get(cls, 0.0) * self.n), self.n)

    def describe(self) -> str:
        """One line: the cell, its count, and the classes that occurred with their intervals."""
        head = f"Ø{self.diameter_mm:g} mm, palm gap {self.gap_mm:.1f} mm: {self.n} trials"
        if self.no_start:
            head += f" ({self.no_start} could not start)"
        if not self.n:
            return head
        parts = [f"{c} {self.rates[c]:.0%} [{lo:.0%}, {hi:.0%}]" for c in OUTCOME_CLASSES
                 if self.rates.get(c, 0.0) > 0 for lo, hi in [self.interval(c)]]
        return f"{head}; proximal first {self.proximal_first:.0%}; " + ", ".join(parts)


@dataclass(frozen=True)
class StudyMap:
    """The ejection map of one network (or the difference) for one class and mass: value[gap, diameter]."""

    network: str
    metric: str
    mass: str
    diameters_mm: list[float]
    gaps_mm: list[float]
    value: np.ndarray  # (len(gaps), len(diameters)); NaN where no trial started
    cells: dict[tuple[float, float], StudyCell]  # (diameter, gap) -> the network's cell (None for DIFFERENCE)


def _close(a: float, b: float) -> bool:
    return math.isclose(float(a), float(b), abs_tol=1e-3)


class StudyPart(SimulationPart):
    """A Fig. 13 study loaded (or run) in this tab; its map and a cell's representative trial."""

    @property
    def study(self) -> StudyResult | None:
        """The loaded study (None before one is loaded)."""
        return self._study

    def load_study(self, folder: str | Path) -> StudyResult:
        """Load a finished study folder (`studio study fig13 --out FOLDER`).

        Raises:
            StudyError: the folder holds no study, or an unfinished one (names what is missing).
        """
        if not Path(folder).is_dir():
            raise StudioError(f"study folder {str(folder)!r} does not exist; run `studio study fig13 --out "
                              f"{folder}` first, or give the folder of a finished study")
        self._study = load_study(folder)
        return self._study

    def run_study(self, folder: str | Path, config: StudyConfig | None = None, *, workers: int | None = 0,
                  progress: FractionFn | None = None, cancel: CancelFn | None = None) -> StudyResult:
        """Run (or resume) a study into `folder` (default: the quick study, in this process) and load it."""

        def step(done: int, total: int) -> None:
            if progress is not None:
                progress(done / max(total, 1))
            check_cancel(cancel, "the study")

        self._study = run_study(config or StudyConfig.quick(), folder, workers=workers, progress=step)
        return self._study

    def _require_study(self) -> StudyResult:
        if self._study is None:
            raise StudioError("no study loaded: load a study folder or run the quick study first")
        return self._study

    def study_networks(self) -> list[str]:
        """The networks of the loaded study, and DIFFERENCE where both of its networks are in it."""
        nets = list(self._require_study().config.networks)
        return nets + ([DIFFERENCE] if {"sequential", "movable_pulley"} <= set(nets) else [])

    def study_masses(self) -> list[str]:
        return [ALL_MASSES] + [f"{m:g}" for m in self._require_study().config.masses_g]

    def study_map(self, network: str, metric: str = "ejected", mass: str = ALL_MASSES) -> StudyMap:
        """The map of `metric` (a class of the taxonomy) over cylinder diameter x palm gap."""
        study = self._require_study()
        if metric not in OUTCOME_CLASSES:
            raise StudioError(f"map metric {metric!r} is not allowed; choose from: {', '.join(OUTCOME_CLASSES)}")
        if network not in self.study_networks():
            raise StudioError(f"network {network!r} is not in this study; choose from: "
                              f"{', '.join(self.study_networks())}")
        if mass not in self.study_masses():
            raise StudioError(f"mass {mass!r} is not in this study; choose from: {', '.join(self.study_masses())}")
        rows = [r for r in study.map_rows if (r["mass_g"] == ALL_MASSES) == (mass == ALL_MASSES)
                and (mass == ALL_MASSES or _close(float(r["mass_g"]), float(mass)))]
        ds = sorted({float(r["diameter_mm"]) for r in rows})
        gs = sorted({float(r["gap_mm"]) for r in rows})
        cells = {net: _cells(rows, net) for net in ("sequential", "movable_pulley", network) if net != DIFFERENCE}
        value = np.full((len(gs), len(ds)), np.nan)
        for j, g in enumerate(gs):
            for i, d in enumerate(ds):
                if network == DIFFERENCE:
                    a, b = cells["sequential"].get((d, g)), cells["movable_pulley"].get((d, g))
                    if a is not None and b is not None and a.n and b.n:
                        value[j, i] = a.rates[metric] - b.rates[metric]
                else:
                    c = cells[network].get((d, g))
                    if c is not None and c.n:
                        value[j, i] = c.rates[metric]
        return StudyMap(network, metric, mass, ds, gs, value, cells.get(network, {}))

    def study_cell_text(self, network: str, diameter_mm: float, gap_mm: float, mass: str = ALL_MASSES) -> str:
        """Every class's rate in one cell, for each network of the difference or the one network."""
        nets = ["sequential", "movable_pulley"] if network == DIFFERENCE else [network]
        lines = []
        for net in nets:
            cell = self.study_map(net, "ejected", mass).cells.get((float(diameter_mm), float(gap_mm)))
            lines.append(f"{net}: " + (cell.describe() if cell is not None else "no trials"))
        return "\n".join(lines)

    def simulate_study_cell(self, network: str, diameter_mm: float, gap_mm: float, mass: str = ALL_MASSES, *,
                            progress: FractionFn | None = None, cancel: CancelFn | None = None) -> Trajectory:
        """Rerun the cell's representative trial (its most common outcome) and make it the replay."""
        study = self._require_study()
        net = "sequential" if network == DIFFERENCE else network
        task = representative_trial(study, net, cylinder_name(diameter_mm), diameter_mm,
                                    None if mass == ALL_MASSES else float(mass), gap_mm)
        design, mechanism, obj = task_inputs(task)
        traj = run_trial(design, obj, task.trial, mechanism=mechanism, seed=task.seed, approach="side",
                         engine=task.engine, palm_gap_m=task.gap_mm * 1e-3, progress=progress, cancel=cancel)
        self._runs = [Run(traj.metadata.get("mechanism", ""), design, obj.mesh, traj, np.zeros(3))]
        self._replay = build_replay(self._runs)
        self._comparison = None
        return traj


def _cells(rows: Sequence[dict], network: str) -> dict[tuple[float, float], StudyCell]:
    out = {}
    for r in rows:
        if r["network"] != network:
            continue
        key = (float(r["diameter_mm"]), float(r["gap_mm"]))
        out[key] = StudyCell(key[0], key[1], int(r["n"]), int(r["no_start"]), float(r["proximal_first"]),
                             {c: float(r[f"{c}_rate"]) for c in OUTCOME_CLASSES})
    return out
