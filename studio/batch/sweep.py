"""A sweep: the base design, fixed fields, the swept axes and how they combine; read from a sweep file."""

from __future__ import annotations

import itertools
import math
import os
import tomllib
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from studio.batch.schema import (
    MAX_SWEEP_FILE_BYTES,
    RandomSpec,
    RangeSpec,
    SweepError,
    SweepFile,
    SweepOutputs,
    convert,
)
from studio.design import FIELD_SPECS, GripperDesign, field_spec, load_design
from studio.design_fields import FieldSpec
from studio.errors import DesignError, quote
from studio.files import FileError, quote_path, read_regular_file


@dataclass(frozen=True)
class SweepAxis:
    """One swept field and its values, in order."""

    name: str
    values: tuple[object, ...]
    source: str  # "list", "range" or "random"


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep: the base design, fixed fields, the axes and how they combine."""

    base: GripperDesign
    fixed: Mapping[str, object]
    axes: tuple[SweepAxis, ...]
    combine: str
    outputs: SweepOutputs
    source: str = "sweep"
    max_designs: int = 10000

    def points(self) -> list[dict[str, object]]:
        """Every sweep point as {field: value} over the swept fields, in table order."""
        if not self.axes:
            return [{}]  # no swept field: the base design (with [set]) alone
        names = [a.name for a in self.axes]
        rows: Iterable[tuple[object, ...]]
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

    def requested(self, point: Mapping[str, object]) -> dict[str, object]:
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


def _true_is_defaults(data: Mapping[str, object]) -> dict[str, object]:
    """`export = true` (and quality, trials) in [outputs] means that output with its defaults."""
    out = dict(data)
    outputs = out.get("outputs")
    if isinstance(outputs, Mapping):
        out["outputs"] = {k: ({} if v is True and k != "derived" else v) for k, v in outputs.items()}
    return out


def parse_sweep(data: Mapping[str, object], *, source: str = "sweep",
                base_dir: str | os.PathLike[str] = ".") -> Sweep:
    """Build a `Sweep` from the mapping of a sweep file (see studio.batch for the format)."""
    spec = convert(_true_is_defaults(data), SweepFile, source)
    head = spec.sweep
    base = GripperDesign()
    if head.base is not None:
        try:
            base = load_design(Path(base_dir) / head.base)
        except DesignError as exc:
            raise SweepError(f"{source}: sweep.base: {exc}", "sweep.base") from None
    for name in spec.fixed:
        _known_field(name, source, "set.")
    axes = []
    for name, values in spec.fields.items():
        _known_field(name, source, "fields.")
        if name in spec.fixed:
            raise SweepError(f"{source}: fields.{name} is also fixed in [set]; keep it in one place",
                             f"fields.{name}")
        axes.append(_parse_axis(name, values, source, head.max_designs))
    if head.combine == "zip" and axes:
        lengths = {a.name: len(a.values) for a in axes}
        if len(set(lengths.values())) > 1:
            detail = ", ".join(f"{k} has {v}" for k, v in lengths.items())
            raise SweepError(f"{source}: sweep.combine='zip' needs as many values in every field; {detail}",
                             "sweep.combine")
    if spec.outputs.asks_nothing:
        raise SweepError(f"{source}: [outputs] asks for nothing; choose at least one of: "
                         "derived, export, quality, trials", "outputs")
    sweep = Sweep(base=base, fixed=dict(spec.fixed), axes=tuple(axes), combine=head.combine, outputs=spec.outputs,
                  source=source, max_designs=head.max_designs)
    if sweep.num_points() > head.max_designs:
        raise SweepError(f"{source}: the sweep has {sweep.num_points()} designs, more than "
                         f"sweep.max_designs={head.max_designs}; raise it or sweep fewer values", "sweep.max_designs")
    return sweep


def _known_field(name: str, source: str, prefix: str) -> None:
    try:
        field_spec(name)
    except DesignError as exc:
        raise SweepError(f"{source}: {prefix}{name}: {exc}", f"{prefix}{name}") from None


def _count(n: int, key: str, source: str, max_designs: int) -> int:
    """A count of values (num, random, a list's length) no larger than max_designs, checked before allocating."""
    if n > max_designs:
        raise SweepError(f"{source}: {key}={quote(n)} asks for more values than sweep.max_designs={max_designs}; "
                         "raise it or ask for fewer", key)
    return n


def _finite(value: float, key: str, source: str) -> float:
    if not math.isfinite(value):
        raise SweepError(f"{source}: {key}={quote(value)} is not a finite number", key)
    return value


def _parse_axis(name: str, spec: object, source: str, max_designs: int) -> SweepAxis:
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
        rnd = convert(spec, RandomSpec, source, key)
        n = _count(rnd.random, f"{key}.random", source, max_designs)
        return SweepAxis(name, _random_values(fs, n, rnd, source), "random")
    if {"start", "stop", "num"} <= set(spec):
        rng = convert(spec, RangeSpec, source, key)
        if fs.kind == "choice":
            raise SweepError(f"{source}: {key} is a choice field; give a list of: {', '.join(fs.choices)}", key)
        start = _finite(rng.start, f"{key}.start", source)
        stop = _finite(rng.stop, f"{key}.stop", source)
        num = _count(rng.num, f"{key}.num", source, max_designs)  # before linspace allocates
        values = np.linspace(start, stop, num)
        if fs.kind == "int":
            return SweepAxis(name, tuple(int(round(v)) for v in values), "range")
        return SweepAxis(name, tuple(round(float(v), 10) for v in values), "range")
    missing = sorted({"start", "stop", "num"} - set(spec))
    raise SweepError(f"{source}: {key}={quote(dict(spec))} is neither a range (missing {', '.join(missing)}) nor "
                     f"random samples (needs 'random')", key)


def _random_values(fs: FieldSpec, n: int, spec: RandomSpec, source: str) -> tuple[object, ...]:
    """n samples of one field; each field has its own stream, so two fields with one seed differ."""
    key = f"fields.{fs.name}"
    rng = np.random.default_rng(np.random.SeedSequence([spec.seed, zlib.crc32(fs.name.encode("utf-8"))]))
    if fs.kind == "choice":
        if spec.lo is not None or spec.hi is not None:
            raise SweepError(f"{source}: {key} is a choice field; lo/hi do not apply", key)
        return tuple(str(fs.choices[int(i)]) for i in rng.integers(0, len(fs.choices), n))
    assert fs.lo is not None and fs.hi is not None
    lo = _finite(fs.lo if spec.lo is None else spec.lo, f"{key}.lo", source)
    hi = _finite(fs.hi if spec.hi is None else spec.hi, f"{key}.hi", source)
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
