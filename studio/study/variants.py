"""The one-at-a-time variants of the sensitivity analysis: every assumed design field moved by ±20 %.

Pure data (no physics): which fields are moved, to what value, and why a field is skipped.

Rules (docs/sensitivity.md):
    * a field is moved when its provenance is "assumed" (studio/design_provenance.py) and it is numeric;
      a choice field (e.g. motor_rating_side) is listed as skipped;
    * "-20%" multiplies the default by 0.8, "+20%" by 1.2; a field whose default is 0 moves by
      ±20 % of its allowed range instead (the row says so);
    * the value is clamped to the field's bounds (and rounded to a whole number for an int field; a
      float is not rounded to its slider step, so the move stays 20 %); a variant whose value equals
      the default after that is kept as a row but not run (its metrics are the baseline's: it says
      "no change");
    * a variant the design rules refuse (DesignError) is kept as a row with the refusal as its note.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from studio.design import FIELD_SPECS, FieldSpec, GripperDesign
from studio.errors import DesignError, StudioError

#: The two one-at-a-time moves: label -> relative change of the default.
DIRECTIONS: dict[str, float] = {"-20%": -0.2, "+20%": 0.2}
BASELINE = "baseline"


class SensitivityError(StudioError, ValueError):
    """Bad sensitivity settings (names the setting, the value and what is allowed)."""


@dataclass(frozen=True)
class Variant:
    """One design of the sensitivity analysis: the default with one field moved (or the baseline)."""

    field: str  # "" for the baseline
    direction: str  # "-20%", "+20%" or "baseline"
    value: float | int | None
    default: float | int | None
    note: str = ""  # how the value was chosen (range-based, clamped, no change, refused)
    runnable: bool = True  # False: no change after clamping, or refused by the design rules

    @property
    def key(self) -> str:
        if not self.field:
            return BASELINE
        return f"{self.field}__{'minus' if self.direction.startswith('-') else 'plus'}20"

    def overrides(self) -> dict[str, float | int]:
        return {} if not self.field or self.value is None else {self.field: self.value}


def assumed_fields() -> tuple[list[str], list[str]]:
    """(numeric fields marked assumed, in design order; assumed fields skipped because they are not numeric)."""
    numeric: list[str] = []
    skipped: list[str] = []
    for name, spec in FIELD_SPECS.items():
        if spec.source != "assumed":
            continue
        (skipped if spec.kind == "choice" else numeric).append(name)
    return numeric, skipped


def _snap(spec: FieldSpec, value: float) -> float | int:
    assert spec.lo is not None and spec.hi is not None
    value = min(max(value, spec.lo), spec.hi)
    return int(round(value)) if spec.kind == "int" else round(float(value), 9)


def move(spec: FieldSpec, default: float, direction: str) -> tuple[float | int, str]:
    """The moved value of one field and the note that says how it was chosen."""
    assert spec.lo is not None and spec.hi is not None
    rel = DIRECTIONS[direction]
    notes = []
    if default == 0:
        raw = default + rel * (spec.hi - spec.lo)
        notes.append(f"default 0: moved by {direction} of the allowed range {spec.lo:g}..{spec.hi:g}")
    else:
        raw = default * (1.0 + rel)
    value = _snap(spec, raw)
    if not spec.lo <= raw <= spec.hi:
        notes.append(f"clamped to the bound ({raw:g} is outside {spec.lo:g}..{spec.hi:g})")
    if value == default:
        notes.append("no change after clamping and rounding: the baseline's metrics")
    return value, "; ".join(notes)


def variants(fields: Sequence[str] | None = None) -> tuple[list[Variant], list[str]]:
    """The baseline and the ±20 % variants of `fields` (default: every assumed numeric field).

    Returns:
        (variants, skipped): the baseline first, then two per field; the fields skipped as not numeric.

    Raises:
        SensitivityError: a named field is unknown or not numeric.
    """
    numeric, skipped = assumed_fields()
    if fields is None:
        chosen = numeric
    else:
        chosen = []
        for name in fields:
            spec = FIELD_SPECS.get(name)
            if spec is None or spec.kind == "choice":
                raise SensitivityError(f"--fields {name!r} is not allowed; allowed: numeric design fields, "
                                       f"e.g. the assumed ones: {', '.join(numeric)}")
            chosen.append(name)
        skipped = []
    base = GripperDesign()
    out = [Variant("", BASELINE, None, None, "the default design")]
    for name in chosen:
        spec, default = FIELD_SPECS[name], getattr(base, name)
        for direction in DIRECTIONS:
            value, note = move(spec, default, direction)
            runnable = value != default
            if runnable:
                try:
                    base.replace(**{name: value})
                except DesignError as exc:
                    note, runnable = "; ".join(filter(None, [note, f"refused: {exc}"])), False
            out.append(Variant(name, direction, value, default, note, runnable))
    return out, skipped
