"""Batch sweeps: a sweep file names design fields and values; every design's outputs land in one table.

A sweep file (TOML) has four tables::

    [sweep]
    combine = "grid"            # "grid": every combination of the fields' values;
                                # "zip": the i-th value of every field together (equal lengths)
    base = "base.toml"          # optional design file (relative to the sweep file); default built-in
    max_designs = 10000         # optional guard against an accidental huge grid

    [set]                       # optional: fields fixed for every design
    mechanism = "movable_pulley"

    [fields]                    # the swept fields, one value spec each
    proximal_length_mm = [50.0, 58.4, 70.0]                   # a list of values
    distal_length_mm = { start = 30.0, stop = 45.0, num = 4 }  # a range, both ends included
    knuckle_length_mm = { random = 5, seed = 7 }              # 5 uniform samples in the field's bounds
    # random takes optional lo/hi (default: the field's bounds); floats are rounded to the
    # field's step, ints are whole, choice fields draw from their choices.

    [outputs]                   # what to compute for each design (at least one)
    derived = true                                           # studio.derived.derive
    export = { formats = ["stl", "3mf", "urdf"], resolution = "draft" }   # cad.export
    quality = { objects = ["all"], per_object = 10, seed = 0 }            # grasp pool Q
    trials = { objects = ["..."], trial = "close", seed = 0 }             # studio.sim trials

`run_sweep(sweep, out_dir, runner)` evaluates every design on the runner (see `studio.engine`)
and writes, under `out_dir`:

* `designs/<design_id>.json`, one per design, written atomically as each design finishes: the
  design, its swept values, its outputs or the error that refused it;
* `designs/<design_id>/…`, the exported files of that design (moved into place whole);
* `results.csv` and `results.json`, the table with one row per sweep point, rebuilt from the
  per-design files at the end of every run.

Resumable: a rerun skips every design whose result file exists for the same outputs, so a killed
run loses at most the designs that were in flight, and never leaves a half-written file. Units are
the design's (mm, deg, N, N·mm).
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import os
import shutil
import tempfile
import time
import tomllib
import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from studio.design import FIELD_SPECS, GripperDesign, design_from_mapping, field_spec, load_design
from studio.engine import InProcessRunner, Runner
from studio.errors import DesignError, StudioError, quote
from studio.files import FileError, make_temp_dir, quote_path, read_regular_file, remove_stale_temporaries, write_atomic
from studio.jsonable import json_default

#: Result-file layout version; a file of another version is recomputed, never misread.
RESULT_VERSION = 1

OUTPUT_KINDS: tuple[str, ...] = ("derived", "export", "quality", "trials")
EXPORT_FORMATS: tuple[str, ...] = ("stl", "3mf", "urdf", "mjcf", "zip")
COMBINE_MODES: tuple[str, ...] = ("grid", "zip")

#: The largest sweep file read, and the most designs a sweep may ask for even with max_designs raised.
MAX_SWEEP_FILE_BYTES = 4 * 1024 * 1024
MAX_DESIGNS_LIMIT = 1_000_000


class SweepError(StudioError, ValueError):
    """A sweep file is invalid: names the key, the bad value and what is allowed."""

    def __init__(self, message: str, key: str | None = None) -> None:
        super().__init__(message)
        self.key = key


# ---------------------------------------------------------------- the sweep


@dataclass(frozen=True)
class SweepAxis:
    """One swept field and its values, in order."""

    name: str
    values: tuple[Any, ...]
    source: str  # "list", "range" or "random"


@dataclass(frozen=True)
class SweepOutputs:
    """What to compute per design; None means 'not asked for'."""

    derived: bool = False
    export: Mapping[str, Any] | None = None  # {"formats": [...], "resolution": str}
    quality: Mapping[str, Any] | None = None  # {"objects": [...], "per_object": int, "seed": int}
    trials: Mapping[str, Any] | None = None  # {"objects": [...], "trial": str, "seed": int}

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if self.derived:
            out["derived"] = True
        for name in ("export", "quality", "trials"):
            value = getattr(self, name)
            if value is not None:
                out[name] = dict(value)
        return out

    @property
    def key(self) -> str:
        """A hash of the output settings: a result computed with other settings is not reused."""
        return _digest(self.to_dict())[:12]


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep: the base design, fixed fields, the axes and how they combine."""

    base: GripperDesign
    fixed: Mapping[str, Any]
    axes: tuple[SweepAxis, ...]
    combine: str
    outputs: SweepOutputs
    source: str = "sweep"
    max_designs: int = 10000

    def points(self) -> list[dict[str, Any]]:
        """Every sweep point as {field: value} over the swept fields, in table order."""
        if not self.axes:
            return [{}]  # no swept field: the base design (with [set]) alone
        names = [a.name for a in self.axes]
        rows: Iterable[tuple[Any, ...]]
        if self.combine == "zip":
            rows = zip(*(a.values for a in self.axes), strict=True)
        else:
            rows = itertools.product(*(a.values for a in self.axes))
        return [dict(zip(names, row, strict=True)) for row in rows]

    def num_points(self) -> int:
        if not self.axes:
            return 1
        if self.combine == "zip":
            return len(self.axes[0].values)
        return math.prod(len(a.values) for a in self.axes)

    def requested(self, point: Mapping[str, Any]) -> dict[str, Any]:
        """The full field mapping of one point: base design, then [set], then the point."""
        return {**self.base.to_dict(), **self.fixed, **point}


def load_sweep(path: str | os.PathLike[str]) -> Sweep:
    """Read and check a sweep file.

    Raises:
        SweepError: unreadable file, bad TOML, unknown table/key/field, bad value spec.
    """
    p = Path(path)
    try:
        text = read_regular_file(p, MAX_SWEEP_FILE_BYTES, "sweep file").decode("utf-8")
    except FileError as exc:
        raise SweepError(str(exc)) from None
    except UnicodeDecodeError as exc:
        raise SweepError(f"sweep file {quote_path(p)} is not UTF-8 text: {exc}") from None
    try:
        data = tomllib.loads(text)
    except RecursionError:
        raise SweepError(f"sweep file {quote_path(p)} is nested too deeply; see the sweep format") from None
    except ValueError as exc:  # TOML syntax, a 5,000-digit integer
        raise SweepError(f"sweep file {quote_path(p)} is not valid TOML: {quote(str(exc), 200)}") from None
    return parse_sweep(data, source=str(p), base_dir=p.parent)


def parse_sweep(data: Mapping[str, Any], *, source: str = "sweep", base_dir: str | os.PathLike[str] = ".") -> Sweep:
    """Build a `Sweep` from the mapping of a sweep file (see the module docstring for the format)."""
    _only_keys(data, ("sweep", "set", "fields", "outputs"), source, "")
    head = _table(data, "sweep", source)
    _only_keys(head, ("combine", "base", "max_designs"), source, "sweep.")
    combine = head.get("combine", "grid")
    if combine not in COMBINE_MODES:
        raise SweepError(f"{source}: sweep.combine={quote(combine)} is not allowed; allowed: "
                         f"{', '.join(COMBINE_MODES)}", "sweep.combine")
    max_designs = head.get("max_designs", 10000)
    if (isinstance(max_designs, bool) or not isinstance(max_designs, int)
            or not 1 <= max_designs <= MAX_DESIGNS_LIMIT):
        raise SweepError(f"{source}: sweep.max_designs={quote(max_designs)} must be a whole number from 1 to "
                         f"{MAX_DESIGNS_LIMIT}", "sweep.max_designs")
    base = GripperDesign()
    if "base" in head:
        if not isinstance(head["base"], str):
            raise SweepError(f"{source}: sweep.base={quote(head['base'])} must be a design file path", "sweep.base")
        base_path = Path(base_dir) / head["base"]
        try:
            base = load_design(base_path)
        except DesignError as exc:
            raise SweepError(f"{source}: sweep.base: {exc}", "sweep.base") from None

    fixed = dict(_table(data, "set", source))
    for name in fixed:
        _known_field(name, source, "set.")

    fields = _table(data, "fields", source)
    axes = []
    for name, spec in fields.items():
        _known_field(name, source, "fields.")
        if name in fixed:
            raise SweepError(f"{source}: fields.{name} is also fixed in [set]; keep it in one place",
                             f"fields.{name}")
        axes.append(_parse_axis(name, spec, source, max_designs))
    if combine == "zip" and axes:
        lengths = {a.name: len(a.values) for a in axes}
        if len(set(lengths.values())) > 1:
            detail = ", ".join(f"{k} has {v}" for k, v in lengths.items())
            raise SweepError(f"{source}: sweep.combine='zip' needs as many values in every field; {detail}",
                             "sweep.combine")
    outputs = _parse_outputs(_table(data, "outputs", source), source)
    sweep = Sweep(base=base, fixed=fixed, axes=tuple(axes), combine=combine, outputs=outputs,
                  source=source, max_designs=max_designs)
    if sweep.num_points() > max_designs:
        raise SweepError(f"{source}: the sweep has {sweep.num_points()} designs, more than "
                         f"sweep.max_designs={max_designs}; raise it or sweep fewer values", "sweep.max_designs")
    return sweep


def _table(data: Mapping[str, Any], name: str, source: str) -> Mapping[str, Any]:
    value = data.get(name, {})
    if not isinstance(value, Mapping):
        raise SweepError(f"{source}: [{name}] must be a table, not {type(value).__name__}", name)
    return value


def _only_keys(data: Mapping[str, Any], allowed: Sequence[str], source: str, prefix: str) -> None:
    for key in data:
        if key not in allowed:
            raise SweepError(f"{source}: unknown key {prefix}{key}; allowed: {', '.join(allowed)}",
                             f"{prefix}{key}")


def _known_field(name: str, source: str, prefix: str) -> None:
    try:
        field_spec(name)
    except DesignError as exc:
        raise SweepError(f"{source}: {prefix}{name}: {exc}", f"{prefix}{name}") from None


def _count(n: Any, key: str, source: str, max_designs: int) -> int:
    """A count of values (num, random): a whole number from 1 to max_designs, checked before allocating."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise SweepError(f"{source}: {key}={quote(n)} must be a whole number >= 1", key)
    if n > max_designs:
        raise SweepError(f"{source}: {key}={quote(n)} asks for more values than sweep.max_designs={max_designs}; "
                         "raise it or ask for fewer", key)
    return n


def _finite(value: Any, key: str, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SweepError(f"{source}: {key}={quote(value)} is not a number", key)
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        raise SweepError(f"{source}: {key}={quote(value)} is not a finite number", key)
    return number


def _parse_axis(name: str, spec: Any, source: str, max_designs: int) -> SweepAxis:
    key = f"fields.{name}"
    fs = FIELD_SPECS[name]
    if isinstance(spec, list):
        if not spec:
            raise SweepError(f"{source}: {key} is an empty list; give at least one value", key)
        _count(len(spec), f"{key} (a list of {len(spec)} values)", source, max_designs)
        return SweepAxis(name, tuple(spec), "list")
    if not isinstance(spec, Mapping):
        raise SweepError(f"{source}: {key}={quote(spec)} must be a list, a range {{start, stop, num}} or "
                         f"random samples {{random, seed}}", key)
    if "random" in spec:
        _only_keys(spec, ("random", "seed", "lo", "hi"), source, f"{key}.")
        n = _count(spec["random"], f"{key}.random", source, max_designs)
        seed = spec.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
            raise SweepError(f"{source}: {key}.seed={quote(seed)} must be a whole number from 0 to 2**63 - 1",
                             f"{key}.seed")
        return SweepAxis(name, _random_values(name, n, seed, spec, source), "random")
    if {"start", "stop", "num"} <= set(spec):
        _only_keys(spec, ("start", "stop", "num"), source, f"{key}.")
        if fs.kind == "choice":
            raise SweepError(f"{source}: {key} is a choice field; give a list of: {', '.join(fs.choices)}", key)
        start = _finite(spec["start"], f"{key}.start", source)
        stop = _finite(spec["stop"], f"{key}.stop", source)
        num = _count(spec["num"], f"{key}.num", source, max_designs)  # before linspace allocates
        values = np.linspace(start, stop, num)
        if fs.kind == "int":
            return SweepAxis(name, tuple(int(round(v)) for v in values), "range")
        return SweepAxis(name, tuple(round(float(v), 10) for v in values), "range")
    missing = sorted({"start", "stop", "num"} - set(spec))
    raise SweepError(f"{source}: {key}={quote(dict(spec))} is neither a range (missing {', '.join(missing)}) nor "
                     f"random samples (needs 'random')", key)


def _random_values(name: str, n: int, seed: int, spec: Mapping[str, Any], source: str) -> tuple[Any, ...]:
    """n samples of one field; each field has its own stream, so two fields with one seed differ."""
    key = f"fields.{name}"
    fs = FIELD_SPECS[name]
    rng = np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(name.encode("utf-8"))]))
    if fs.kind == "choice":
        if "lo" in spec or "hi" in spec:
            raise SweepError(f"{source}: {key} is a choice field; lo/hi do not apply", key)
        return tuple(str(fs.choices[int(i)]) for i in rng.integers(0, len(fs.choices), n))
    assert fs.lo is not None and fs.hi is not None
    lo = _finite(spec.get("lo", fs.lo), f"{key}.lo", source)
    hi = _finite(spec.get("hi", fs.hi), f"{key}.hi", source)
    if lo > hi:
        raise SweepError(f"{source}: {key}.lo={quote(lo)} is above {key}.hi={quote(hi)}", f"{key}.lo")
    if fs.kind == "int":
        low, high = math.ceil(lo), math.floor(hi)
        if low > high or high - low >= 2**62:
            raise SweepError(f"{source}: {key}.lo={quote(lo)} to hi={quote(hi)} holds no usable whole "
                             f"numbers; allowed: {fs.lo:g} to {fs.hi:g}", f"{key}.lo")
        return tuple(int(v) for v in rng.integers(low, high + 1, n))
    raw = rng.uniform(lo, hi, n)
    step = fs.step or 0.0
    if step > 0:
        raw = np.clip(np.round(raw / step) * step, lo, hi)
    return tuple(round(float(v), 10) for v in raw)


def _parse_outputs(data: Mapping[str, Any], source: str) -> SweepOutputs:
    _only_keys(data, OUTPUT_KINDS, source, "outputs.")
    if not data:
        raise SweepError(f"{source}: [outputs] asks for nothing; choose at least one of: "
                         f"{', '.join(OUTPUT_KINDS)}", "outputs")
    derived = data.get("derived", False)
    if not isinstance(derived, bool):
        raise SweepError(f"{source}: outputs.derived={quote(derived)} must be true or false", "outputs.derived")

    export = None
    if "export" in data:
        spec = _output_table(data["export"], "export", ("formats", "resolution"), source)
        formats = spec.get("formats", ["stl", "urdf"])
        if not isinstance(formats, list) or not formats or any(f not in EXPORT_FORMATS for f in formats):
            raise SweepError(f"{source}: outputs.export.formats={quote(formats)}; allowed: a list of "
                             f"{', '.join(EXPORT_FORMATS)}", "outputs.export.formats")
        resolution = spec.get("resolution", "draft")
        if not isinstance(resolution, str):
            raise SweepError(f"{source}: outputs.export.resolution={quote(resolution)} must be a name such as "
                             f"'draft' or 'print'", "outputs.export.resolution")
        export = {"formats": list(formats), "resolution": resolution}

    quality = None
    if "quality" in data:
        spec = _output_table(data["quality"], "quality", ("objects", "per_object", "seed"), source)
        quality = {
            "objects": _object_list(spec.get("objects", ["all"]), "outputs.quality.objects", source),
            "per_object": _whole(spec.get("per_object", 10), "outputs.quality.per_object", source, 1),
            "seed": _whole(spec.get("seed", 0), "outputs.quality.seed", source, 0),
        }

    trials = None
    if "trials" in data:
        spec = _output_table(data["trials"], "trials", ("objects", "trial", "seed"), source)
        if "objects" not in spec:
            raise SweepError(f"{source}: outputs.trials.objects is missing; give objects = [...] (the objects "
                             "to simulate)", "outputs.trials.objects")
        trial = spec.get("trial", "close")
        if not isinstance(trial, str):
            raise SweepError(f"{source}: outputs.trials.trial={quote(trial)} must be a trial name",
                             "outputs.trials.trial")
        trials = {
            "objects": _object_list(spec["objects"], "outputs.trials.objects", source),
            "trial": trial,
            "seed": _whole(spec.get("seed", 0), "outputs.trials.seed", source, 0),
        }
    return SweepOutputs(derived=derived, export=export, quality=quality, trials=trials)


def _output_table(value: Any, name: str, keys: Sequence[str], source: str) -> Mapping[str, Any]:
    if value is True:
        return {}
    if not isinstance(value, Mapping):
        raise SweepError(f"{source}: outputs.{name}={quote(value)} must be true or a table of "
                         f"{', '.join(keys)}", f"outputs.{name}")
    _only_keys(value, keys, source, f"outputs.{name}.")
    return value


def _object_list(value: Any, key: str, source: str) -> list[str]:
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise SweepError(f"{source}: {key}={quote(value)} must be a list of object names (or ['all'])", key)
    return list(value)


def _whole(value: Any, key: str, source: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise SweepError(f"{source}: {key}={quote(value)} must be a whole number >= {minimum}", key)
    return value


# ---------------------------------------------------------------- evaluating one design


@dataclass(frozen=True)
class DesignTask:
    """What a worker needs to evaluate one design: plain data, so any backend can ship it."""

    design_id: str
    fields: Mapping[str, Any]  # the full, already validated design
    outputs: Mapping[str, Any]  # SweepOutputs.to_dict()


@dataclass(frozen=True)
class DesignOutcome:
    """A worker's answer: the outputs (flat name -> value), exported files as bytes, or an error."""

    design_id: str
    outputs: Mapping[str, Any]
    files: Mapping[str, bytes] = field(default_factory=dict)
    error: str | None = None
    seconds: float = 0.0


def evaluate_design(task: DesignTask) -> DesignOutcome:
    """Compute the asked outputs of one design (a pure function of the task; runs on any worker).

    A StudioError (a refused design, an unknown object, a failed export) becomes the outcome's
    error; anything else is a bug and propagates.
    """
    t0 = time.perf_counter()
    outputs: dict[str, Any] = {}
    files: dict[str, bytes] = {}
    try:
        design = GripperDesign(**task.fields)
        spec = task.outputs
        if spec.get("derived"):
            from studio.derived import derive

            outputs.update(_flatten(derive(design), "derived"))
        if "export" in spec:
            files.update(_export_files(design, spec["export"]))
            outputs["export.files"] = len(files)
            outputs["export.bytes"] = sum(len(b) for b in files.values())
        if "quality" in spec:
            outputs.update(_pool_quality(design, spec["quality"]))
        if "trials" in spec:
            outputs.update(_trial_outcomes(design, spec["trials"]))
    except StudioError as exc:
        return DesignOutcome(task.design_id, outputs, {}, f"{type(exc).__name__}: {exc}",
                             time.perf_counter() - t0)
    return DesignOutcome(task.design_id, outputs, files, None, time.perf_counter() - t0)


def _export_files(design: GripperDesign, spec: Mapping[str, Any]) -> dict[str, bytes]:
    from cad.export import export_all

    with tempfile.TemporaryDirectory(prefix="studio-export-") as tmp:
        export_all(design, tmp, formats=tuple(spec["formats"]), resolution=spec["resolution"])
        root = Path(tmp)
        return {p.relative_to(root).as_posix(): p.read_bytes()
                for p in sorted(root.rglob("*")) if p.is_file()}


def resolve_objects(names: Sequence[str]) -> list[str]:
    """Expand ['all'] to the object library's names; other names are checked by the library."""
    from objects.library import object_names

    if list(names) == ["all"]:
        return object_names()
    return list(names)


def _pool_quality(design: GripperDesign, spec: Mapping[str, Any]) -> dict[str, Any]:
    from studio.grasp.pool import build_pool

    pool = build_pool(design, resolve_objects(spec["objects"]), per_object=spec["per_object"], seed=spec["seed"])
    return {
        "quality.Q": float(pool.total_quality()),
        "quality.num_grasps": len(pool),
        "quality.num_force_closure": int(pool.force_closure.sum()),
        "quality.epsilon_mean": float(pool.epsilon.mean()) if len(pool) else 0.0,
    }


def _trial_outcomes(design: GripperDesign, spec: Mapping[str, Any]) -> dict[str, Any]:
    from objects.library import get_object
    from studio.sim.trial import run_trial

    out: dict[str, Any] = {}
    held = 0
    names = resolve_objects(spec["objects"])
    for name in names:
        traj = run_trial(design, get_object(name), spec["trial"], seed=spec["seed"])
        out[f"trials.{name}"] = traj.outcome
        out[f"trials.{name}.reason"] = traj.reason
        held += traj.outcome in ("held", "placed")
    out["trials.num_held"] = held
    out["trials.num_objects"] = len(names)
    return out


def _flatten(data: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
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


# ---------------------------------------------------------------- running a sweep


@dataclass(frozen=True)
class SweepResult:
    """What a run did and where the table is."""

    rows: tuple[dict[str, Any], ...]
    num_designs: int
    num_computed: int
    num_skipped: int
    num_errors: int
    csv_path: Path
    json_path: Path
    seconds: float

    def to_dict(self) -> dict[str, Any]:
        return {"num_designs": self.num_designs, "num_computed": self.num_computed,
                "num_skipped": self.num_skipped, "num_errors": self.num_errors,
                "csv": str(self.csv_path), "json": str(self.json_path), "seconds": self.seconds}


def design_id(fields: Mapping[str, Any]) -> str:
    """A short, stable hash of a full field mapping (also of a refused one)."""
    return _digest(dict(fields))[:16]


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
    outputs = sweep.outputs.to_dict()
    key = sweep.outputs.key
    points = sweep.points()
    write_atomic(out / "sweep.json", json.dumps(_sweep_manifest(sweep), indent=2, default=str) + "\n")

    ids: list[str] = []
    first_point: dict[str, Mapping[str, Any]] = {}
    tasks: dict[str, DesignTask] = {}
    num_skipped = num_refused = 0
    for point in points:
        requested = sweep.requested(point)
        try:
            design: GripperDesign | None = design_from_mapping(requested, source=sweep.source)
        except DesignError as exc:
            design, refusal = None, f"DesignError: {exc}"
        did = design_id(design.to_dict() if design is not None else requested)
        ids.append(did)
        if did in first_point:
            continue
        first_point[did] = point
        if _finished(designs_dir, did, key):
            num_skipped += 1
        elif design is None:
            _write_record(designs_dir, did, key, point, requested, {}, refusal, 0.0)
            num_refused += 1
        else:
            tasks[did] = DesignTask(did, design.to_dict(), outputs)
    total = len(first_point)
    done = num_skipped + num_refused
    if progress is not None and done:
        progress(done, total)

    todo = list(tasks.values())
    runner = runner or InProcessRunner()
    for index, outcome in runner.imap(evaluate_design, todo):
        task = todo[index]
        _write_files(designs_dir, task.design_id, outcome.files)
        _write_record(designs_dir, task.design_id, key, first_point[task.design_id], dict(task.fields),
                      dict(outcome.outputs), outcome.error, outcome.seconds, sorted(outcome.files))
        done += 1
        if progress is not None:
            progress(done, total)

    rows = _table_rows(sweep, points, ids, designs_dir)
    csv_path, json_path = _write_table(out, rows, sweep)
    num_errors = sum(1 for r in rows if r["error"])
    return SweepResult(tuple(rows), len(points), len(todo) + num_refused, num_skipped, num_errors,
                       csv_path, json_path, time.perf_counter() - t0)


def _sweep_manifest(sweep: Sweep) -> dict[str, Any]:
    return {
        "source": sweep.source, "combine": sweep.combine, "fixed": dict(sweep.fixed),
        "fields": {a.name: {"source": a.source, "values": list(a.values)} for a in sweep.axes},
        "outputs": sweep.outputs.to_dict(), "outputs_key": sweep.outputs.key,
        "num_designs": sweep.num_points(),
    }


def _record_path(designs_dir: Path, did: str) -> Path:
    return designs_dir / f"{did}.json"


def _finished(designs_dir: Path, did: str, key: str) -> bool:
    path = _record_path(designs_dir, did)
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    if record.get("version") != RESULT_VERSION or record.get("outputs_key") != key:
        return False
    return all((designs_dir / did / name).is_file() for name in record.get("files", []))


def _write_record(designs_dir: Path, did: str, key: str, point: Mapping[str, Any], fields: Mapping[str, Any],
                  outputs: Mapping[str, Any], error: str | None, seconds: float,
                  files: Sequence[str] = ()) -> None:
    record = {
        "version": RESULT_VERSION, "design_id": did, "outputs_key": key, "swept": dict(point),
        "design": dict(fields), "outputs": dict(outputs), "error": error, "seconds": seconds,
        "files": list(files),
    }
    write_atomic(_record_path(designs_dir, did), json.dumps(record, indent=2, default=json_default) + "\n")


def _write_files(designs_dir: Path, did: str, files: Mapping[str, bytes]) -> None:
    """Put a design's exported files in place whole: write a side directory, then rename it."""
    if not files:
        return
    final = designs_dir / did
    staging = make_temp_dir(final)
    try:
        for name, data in files.items():
            target = staging / name
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        if final.exists():
            shutil.rmtree(final)
        os.replace(staging, final)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def _table_rows(sweep: Sweep, points: Sequence[Mapping[str, Any]], ids: Sequence[str],
                designs_dir: Path) -> list[dict[str, Any]]:
    rows = []
    for index, (point, did) in enumerate(zip(points, ids, strict=True)):
        record = json.loads(_record_path(designs_dir, did).read_text(encoding="utf-8"))
        row: dict[str, Any] = {"index": index, "design_id": did, "status": "error" if record["error"] else "ok"}
        row.update(point)
        row.update(record["outputs"])
        row["error"] = record["error"] or ""
        row["seconds"] = round(float(record["seconds"]), 4)
        rows.append(row)
    return rows


def _write_table(out: Path, rows: Sequence[Mapping[str, Any]], sweep: Sweep) -> tuple[Path, Path]:
    columns: list[str] = ["index", "design_id", "status", *(a.name for a in sweep.axes)]
    for row in rows:
        for name in row:
            if name not in columns and name not in ("error", "seconds"):
                columns.append(name)
    columns += ["error", "seconds"]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, restval="", lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _csv_value(v) for k, v in row.items()})
    csv_path = write_atomic(out / "results.csv", buf.getvalue())
    json_path = write_atomic(out / "results.json", json.dumps(
        {"sweep": _sweep_manifest(sweep), "columns": columns, "rows": list(rows)}, indent=2,
        default=json_default) + "\n")
    return csv_path, json_path


def _csv_value(value: Any) -> Any:
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    return value


def _digest(data: Any) -> str:
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=json_default)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
