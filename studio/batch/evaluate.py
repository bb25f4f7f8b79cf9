"""Evaluating one design of a sweep: a pure function of plain data, so any runner backend can ship it."""

from __future__ import annotations

import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import msgspec
import numpy as np

from cad.export import export_all
from objects.library import get_object, object_names
from studio.batch.schema import ExportSpec, QualitySpec, SweepOutputs, TrialsSpec
from studio.derived import derive
from studio.design import GripperDesign, design_from_mapping
from studio.errors import StudioError
from studio.grasp.pool import build_pool


@dataclass(frozen=True)
class DesignTask:
    """What a worker needs to evaluate one design: plain data, so any backend can ship it."""

    design_id: str
    fields: Mapping[str, object]  # the full, already validated design
    outputs: Mapping[str, object]  # SweepOutputs.to_dict()


@dataclass(frozen=True)
class DesignOutcome:
    """A worker's answer: the outputs (flat name -> value), exported files as bytes, or an error."""

    design_id: str
    outputs: Mapping[str, object]
    files: Mapping[str, bytes] = field(default_factory=dict)
    error: str | None = None
    seconds: float = 0.0


def evaluate_design(task: DesignTask) -> DesignOutcome:
    """Compute the asked outputs of one design (a pure function of the task; runs on any worker).

    A StudioError (a refused design, an unknown object, a failed export) becomes the outcome's
    error; anything else is a bug and propagates.
    """
    t0 = time.perf_counter()
    outputs: dict[str, object] = {}
    files: dict[str, bytes] = {}
    try:
        design = design_from_mapping(task.fields, source=f"design {task.design_id}")
        spec = msgspec.convert(task.outputs, SweepOutputs)
        if spec.derived:
            outputs.update(_flatten(derive(design), "derived"))
        if spec.export is not None:
            files.update(_export_files(design, spec.export))
            outputs["export.files"] = len(files)
            outputs["export.bytes"] = sum(len(b) for b in files.values())
        if spec.quality is not None:
            outputs.update(_pool_quality(design, spec.quality))
        if spec.trials is not None:
            outputs.update(_trial_outcomes(design, spec.trials))
    except StudioError as exc:
        return DesignOutcome(task.design_id, outputs, {}, f"{type(exc).__name__}: {exc}",
                             time.perf_counter() - t0)
    return DesignOutcome(task.design_id, outputs, files, None, time.perf_counter() - t0)


def _export_files(design: GripperDesign, spec: ExportSpec) -> dict[str, bytes]:
    with tempfile.TemporaryDirectory(prefix="studio-export-") as tmp:
        export_all(design, tmp, formats=tuple(spec.formats), resolution=spec.resolution)
        root = Path(tmp)
        return {p.relative_to(root).as_posix(): p.read_bytes()
                for p in sorted(root.rglob("*")) if p.is_file()}


def resolve_objects(names: Sequence[str]) -> list[str]:
    """Expand ['all'] to the object library's names; other names are checked by the library."""
    if list(names) == ["all"]:
        return object_names()
    return list(names)


def _pool_quality(design: GripperDesign, spec: QualitySpec) -> dict[str, object]:
    pool = build_pool(design, resolve_objects(spec.objects), per_object=spec.per_object, seed=spec.seed)
    return {
        "quality.Q": float(pool.total_quality()),
        "quality.num_grasps": len(pool),
        "quality.num_force_closure": int(pool.force_closure.sum()),
        "quality.epsilon_mean": float(pool.epsilon.mean()) if len(pool) else 0.0,
    }


def _trial_outcomes(design: GripperDesign, spec: TrialsSpec) -> dict[str, object]:
    # deferred: the simulator (pybullet) loads only when a sweep asks for trials, not with `studio`
    from studio.sim.trial import run_trial

    out: dict[str, object] = {}
    held = 0
    names = resolve_objects(spec.objects)
    for name in names:
        traj = run_trial(design, get_object(name), spec.trial, seed=spec.seed)
        out[f"trials.{name}"] = traj.outcome
        out[f"trials.{name}.reason"] = traj.reason
        held += traj.outcome in ("held", "placed")
    out["trials.num_held"] = held
    out["trials.num_objects"] = len(names)
    return out


def _flatten(data: Mapping[str, object], prefix: str) -> dict[str, object]:
    out: dict[str, object] = {}
    for key, value in data.items():
        name = f"{prefix}.{key}"
        if isinstance(value, Mapping):
            out.update(_flatten(value, name))
        elif isinstance(value, list | tuple):
            out[name] = "; ".join(str(v) for v in value)
        elif isinstance(value, np.generic):
            out[name] = value.item()
        else:
            out[name] = value
    return out
