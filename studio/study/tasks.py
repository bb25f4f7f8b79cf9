"""One trial of the study as plain data (it pickles to a worker) and the pure function that runs it."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from studio.design import GripperDesign, design_from_mapping
from studio.errors import SimulationError
from studio.study.config import StudyConfig, network_design, object_diameter_mm, study_object

#: The outcome of a start in which the object overlaps the open gripper: not simulated, not in the rates.
NO_START = "no_start"
#: The outcome of a trial whose scene could not be built or run (the reason says why); not in the rates.
ERROR = "error"
NUMBERS = ("squeeze_n_finger_0", "squeeze_n_finger_1", "approach_displacement_mm", "displacement_mm",
           "contact_lost_s")


@dataclass(frozen=True)
class Task:
    """One trial: a network on an object of a mass, with the palm `gap_mm` short of it, one seed."""

    network: str
    object: str
    mass_g: float
    gap_mm: float
    seed: int
    trial: str = "close"
    engine: str = "mujoco"
    design: dict[str, Any] = field(default_factory=dict)  # overrides of the default design

    @property
    def key(self) -> str:
        return f"{self.network}|{self.object}|{self.mass_g:g}|{self.gap_mm:.3f}|{self.seed}"

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def tasks_of(config: StudyConfig) -> list[Task]:
    """Every trial of the study, in table order: network, object, mass, gap, seed."""
    return [Task(n, o, float(m), g, s, config.trial, config.engine, dict(config.design))
            for n in config.networks for o in config.object_names() for m in config.masses_g
            for g in config.gaps_mm() for s in range(config.seeds)]


def first_contact(t_s: np.ndarray) -> tuple[str, str]:
    """('proximal' | 'distal' | 'none', the order of first touches like 'f0_prox < f1_prox')."""
    touches = sorted((float(t_s[i, j]), f"f{i}_{('prox', 'dist')[j]}")
                     for i in range(2) for j in range(2) if math.isfinite(float(t_s[i, j])))
    if not touches:
        return "none", "none"
    return ("proximal" if touches[0][1].endswith("prox") else "distal"), " < ".join(n for _, n in touches)


def _row(task: Task, **values: Any) -> dict[str, Any]:
    row: dict[str, Any] = {"key": task.key, "network": task.network, "object": task.object,
                           "diameter_mm": object_diameter_mm(task.object), "mass_g": task.mass_g,
                           "gap_mm": task.gap_mm, "seed": task.seed, "outcome": "", "first_contact": "none",
                           "contact_order": "none", **dict.fromkeys(NUMBERS), "reason": ""}
    row.update(values)
    return row


def overlap_at_start(design: GripperDesign, obj: Any, task: Task) -> str | None:
    """The gripper part the object overlaps at this task's start (the same jittered layout the engines
    draw from the seed), or None."""
    from studio.sim.layout import start_layout, start_overlaps

    layout = start_layout(design, obj, rng=np.random.default_rng(int(task.seed)), approach="side",
                          palm_gap_m=task.gap_mm * 1e-3)
    return start_overlaps(design, layout)


def task_inputs(task: Task) -> tuple[GripperDesign, str, Any]:
    """(design, mechanism, object) of a task's trial: the network's design, the object at the task's mass."""
    base = design_from_mapping(task.design) if task.design else GripperDesign()
    design, mechanism = network_design(base, task.network)
    return design, mechanism, study_object(task.object, task.mass_g)


def run_task(task: Task) -> dict[str, Any]:
    """Run one trial of the study (side approach, palm gap) and return its row; a start in which the
    object overlaps the gripper is not simulated (outcome no_start)."""
    from studio.sim.trial import run_trial

    design, mechanism, obj = task_inputs(task)
    part = overlap_at_start(design, obj, task)
    if part is not None:
        return _row(task, outcome=NO_START, reason=f"the object overlaps the open {part} at the start")
    try:
        traj = run_trial(design, obj, task.trial, mechanism=mechanism, seed=task.seed, approach="side",
                         engine=task.engine, palm_gap_m=task.gap_mm * 1e-3)
    except SimulationError as exc:
        return _row(task, outcome=ERROR, reason=str(exc))
    numbers = (traj.metadata.get("verdict") or {}).get("numbers", {})
    link, order = first_contact(traj.first_contact_t_s)
    return _row(task, outcome=traj.outcome, reason=traj.reason, first_contact=link, contact_order=order,
                **{k: (None if numbers.get(k) is None else round(float(numbers[k]), 3)) for k in NUMBERS})
