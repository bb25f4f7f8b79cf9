"""The sweep file's schema (msgspec structs) and its errors: each names the key, the value and what is allowed.

The structs hold the parts of a sweep file whose shape is fixed ([sweep], [outputs], a range or
random spec of one field). [set] and [fields] are keyed by design field; their values are checked
against the design's field specs in `studio.batch.sweep`.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Mapping
from typing import Annotated, Literal, TypeVar, get_args

import msgspec
import msgspec.inspect as mi
from msgspec import Meta, Struct

from studio.errors import StudioError, quote
from studio.jsonable import json_default

#: The largest sweep file read, and the most designs a sweep may ask for even with max_designs raised.
MAX_SWEEP_FILE_BYTES = 4 * 1024 * 1024
MAX_DESIGNS_LIMIT = 1_000_000
_SEED_MAX = 2**63 - 1

ExportFormat = Literal["stl", "3mf", "urdf", "mjcf", "zip"]
CombineMode = Literal["grid", "zip"]
EXPORT_FORMATS: tuple[str, ...] = get_args(ExportFormat)
COMBINE_MODES: tuple[str, ...] = get_args(CombineMode)
OUTPUT_KINDS: tuple[str, ...] = ("derived", "export", "quality", "trials")

Count = Annotated[int, Meta(ge=1)]
Seed = Annotated[int, Meta(ge=0, le=_SEED_MAX)]
ObjectList = Annotated[list[str], Meta(min_length=1, description="a list of object names (or ['all'])")]


def digest(data: object) -> str:
    """The sha256 of the canonical JSON of `data`."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=json_default)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


class SweepError(StudioError, ValueError):
    """A sweep file is invalid: names the key, the bad value and what is allowed."""

    def __init__(self, message: str, key: str | None = None) -> None:
        super().__init__(message)
        self.key = key


class SweepHead(Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """[sweep]: how the axes combine, the base design file, the guard against a huge grid."""

    combine: Annotated[CombineMode, Meta(description=", ".join(COMBINE_MODES))] = "grid"
    base: Annotated[str, Meta(description="a design file path")] | None = None
    max_designs: Annotated[int, Meta(ge=1, le=MAX_DESIGNS_LIMIT)] = 10000


def _default_formats() -> list[ExportFormat]:
    return ["stl", "urdf"]


class ExportSpec(Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    formats: Annotated[list[Annotated[ExportFormat, Meta(description=", ".join(EXPORT_FORMATS))]],
                       Meta(min_length=1)] = msgspec.field(default_factory=_default_formats)
    resolution: Annotated[str, Meta(description="a name such as 'draft' or 'print'")] = "draft"


class QualitySpec(Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    objects: ObjectList = msgspec.field(default_factory=lambda: ["all"])
    per_object: Count = 10
    seed: Seed = 0


class TrialsSpec(Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    objects: ObjectList
    trial: Annotated[str, Meta(description="a trial name")] = "close"
    seed: Seed = 0


class SweepOutputs(Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """[outputs]: what to compute per design; None means 'not asked for'."""

    derived: bool = False
    export: Annotated[ExportSpec, Meta(description="true or a table of formats, resolution")] | None = None
    quality: Annotated[QualitySpec, Meta(description="true or a table of objects, per_object, seed")] | None = None
    trials: Annotated[TrialsSpec, Meta(description="true or a table of objects, trial, seed")] | None = None

    def to_dict(self) -> dict[str, object]:
        out: dict[str, object] = {"derived": True} if self.derived else {}
        for name, spec in (("export", self.export), ("quality", self.quality), ("trials", self.trials)):
            if spec is not None:
                out[name] = msgspec.structs.asdict(spec)
        return out

    @property
    def key(self) -> str:
        """A hash of the output settings: a result computed with other settings is not reused."""
        return digest(self.to_dict())[:12]

    @property
    def asks_nothing(self) -> bool:
        return not self.derived and self.export is None and self.quality is None and self.trials is None


class SweepFile(Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """The four tables of a sweep file."""

    sweep: SweepHead = msgspec.field(default_factory=SweepHead)
    fixed: dict[str, object] = msgspec.field(default_factory=dict, name="set")
    fields: dict[str, object] = msgspec.field(default_factory=dict)
    outputs: SweepOutputs = msgspec.field(default_factory=SweepOutputs)


class RangeSpec(Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """A range of one field, both ends included."""

    start: float
    stop: float
    num: Count


class RandomSpec(Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """Uniform samples of one field, in its bounds or in [lo, hi]."""

    random: Count
    seed: Seed = 0
    lo: float | None = None
    hi: float | None = None


S = TypeVar("S", bound=Struct)


def convert(data: object, spec: type[S], source: str, prefix: str = "") -> S:
    """`data` as the struct `spec`, or a SweepError naming the key (under `prefix`), the value and what is allowed."""
    try:
        return msgspec.convert(data, spec)
    except msgspec.ValidationError as exc:
        raise _sweep_error(str(exc), data, spec, source, prefix) from None


_AT = re.compile(r"(?P<what>.*?)(?: - at `\$(?P<path>[^`]*)`)?")
_PART = re.compile(r"\.([^.\[]+)|\[(\d+)\]")
_FIELD = re.compile(r"Object (?:contains unknown|missing required) field `(?P<name>[^`]*)`")
_MISSING = object()


def _sweep_error(text: str, data: object, spec: type[Struct], source: str, prefix: str) -> SweepError:
    found = _AT.fullmatch(text)
    what, path = (found["what"], found["path"] or "") if found else (text, "")
    parts: list[str | int] = [name or int(index) for name, index in _PART.findall(path)]
    named = _FIELD.match(what)
    if named:
        parts.append(named["name"])
    key = ".".join([prefix] * bool(prefix) + [p for p in parts if isinstance(p, str)])
    shown = key + "".join(f"[{p}]" for p in parts[len(parts) - 1:] if isinstance(p, int))
    if what.startswith("Object contains unknown"):
        allowed = ", ".join(f.encode_name for f in _struct_fields(_type_at(spec, parts[:-1])))
        return SweepError(f"{source}: unknown key {key}; allowed: {allowed}", key)
    allowed = describe(_type_at(spec, parts))
    if what.startswith("Object missing required"):
        return SweepError(f"{source}: {key} is missing; allowed: {allowed}", key)
    return SweepError(f"{source}: {shown}={quote(_value_at(data, parts))} is not allowed; allowed: {allowed}", key)


def _value_at(data: object, parts: list[str | int]) -> object:
    for p in parts:
        if isinstance(p, int) and isinstance(data, list) and p < len(data):
            data = data[p]
            continue
        if isinstance(p, str) and isinstance(data, Mapping) and p in data:
            data = data[p]
            continue
        return _MISSING
    return data


def _unwrap(info: mi.Type) -> mi.Type:
    """The struct, list or dict inside an optional or annotated type (what a path can step into)."""
    if isinstance(info, mi.Metadata):
        return _unwrap(info.type)
    if isinstance(info, mi.UnionType):
        inner = [t for t in info.types if not isinstance(t, mi.NoneType)]
        return _unwrap(inner[0]) if len(inner) == 1 else info
    return info


def _struct_fields(info: mi.Type) -> tuple[mi.Field, ...]:
    inner = _unwrap(info)
    return inner.fields if isinstance(inner, mi.StructType) else ()


def _type_at(spec: type[Struct], parts: list[str | int]) -> mi.Type:
    info: mi.Type = mi.type_info(spec)
    for p in parts:
        inner = _unwrap(info)
        if isinstance(p, int) and isinstance(inner, mi.ListType):
            info = inner.item_type
        elif isinstance(p, str) and isinstance(inner, mi.StructType):
            info = next((f.type for f in inner.fields if f.encode_name == p), mi.AnyType())
        elif isinstance(inner, mi.DictType):
            info = inner.value_type
        else:
            return mi.AnyType()
    return info


def describe(info: mi.Type) -> str:
    """What a schema type allows, in the words of the sweep format."""
    if isinstance(info, mi.Metadata):
        note = (info.extra_json_schema or {}).get("description")
        return str(note) if note else describe(info.type)
    if isinstance(info, mi.LiteralType):
        return ", ".join(str(v) for v in info.values)
    if isinstance(info, mi.IntType):
        if info.ge is not None and info.le is not None:
            return f"a whole number from {info.ge} to {info.le}"
        return f"a whole number >= {info.ge}" if info.ge is not None else "a whole number"
    if isinstance(info, mi.ListType):
        return f"a non-empty list of: {describe(info.item_type)}" if info.min_length else \
            f"a list of: {describe(info.item_type)}"
    if isinstance(info, mi.StructType):
        return "a table of " + ", ".join(f.encode_name for f in info.fields)
    if isinstance(info, mi.UnionType):
        return " or ".join(describe(t) for t in info.types if not isinstance(t, mi.NoneType))
    words = {mi.FloatType: "a number", mi.StrType: "text", mi.BoolType: "true or false", mi.DictType: "a table"}
    return next((w for t, w in words.items() if isinstance(info, t)), "a value of the sweep format")
