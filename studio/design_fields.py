"""FieldSpec: the metadata of one design field (bounds, step, label, group, help, provenance) and
the dataclass-field helpers GripperDesign declares its fields with."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from studio.errors import DesignError, quote


@dataclass(frozen=True)
class FieldSpec:
    """Metadata of one design field: bounds, slider step, label, panel group, help text."""

    name: str
    kind: str  # "float", "int" or "choice"
    default: Any
    lo: float | None
    hi: float | None
    step: float | None
    label: str
    group: str
    help: str
    choices: tuple[str, ...] = ()
    optimisable: bool = False
    #: where the default comes from: "paper" (note: the section), "derived" (note: from what) or
    #: "assumed" (note: the reason); see PROVENANCE
    source: str = "assumed"
    source_note: str = ""

    def check(self, value: Any) -> Any:
        """Return the value coerced to the field's type, or raise DesignError naming the field.

        Any value is answered with a DesignError, never another exception: inf, NaN, 1e400, a
        400-digit integer, a string, a list nested 1,000 deep. The message quotes at most a few
        dozen characters of the value.
        """
        if self.kind == "choice":
            if not isinstance(value, str) or value not in self.choices:
                raise DesignError(
                    f"{self.name}={quote(value)} is not allowed; choose one of: {', '.join(self.choices)}",
                    self.name,
                )
            return value
        assert self.lo is not None and self.hi is not None
        allowed = f"allowed: {self.lo:g} to {self.hi:g}"
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise DesignError(f"{self.name}={quote(value)} is not a number; {allowed}", self.name)
        # Compare exact values before any conversion: float(10**400) and int(inf) both raise.
        if (isinstance(value, float) and not math.isfinite(value)) or not self.lo <= value <= self.hi:
            raise DesignError(f"{self.name}={quote(value)} is out of range; {allowed}", self.name)
        if self.kind == "int":
            if value != int(value):
                raise DesignError(f"{self.name}={quote(value)} must be a whole number; {allowed}", self.name)
            return int(value)
        return float(value)

    def parse(self, text: str) -> Any:
        """Parse a CLI/TOML string for this field (used by `--set field=value`)."""
        if self.kind == "choice":
            return self.check(text)
        try:
            number = float(text)
        except ValueError:
            raise DesignError(
                f"{self.name}={quote(text)} is not a number; allowed: {self.lo:g} to {self.hi:g}", self.name
            ) from None
        return self.check(number)


def num_field(
    default: float,
    lo: float,
    hi: float,
    step: float,
    label: str,
    group: str,
    help: str,
    *,
    optimisable: bool = False,
    kind: str = "float",
) -> Any:
    return field(
        default=default,
        metadata={
            "spec": dict(
                kind=kind, lo=lo, hi=hi, step=step, label=label, group=group, help=help,
                optimisable=optimisable,
            )
        },
    )


def choice_field(default: str, choices: tuple[str, ...], label: str, group: str, help: str) -> Any:
    return field(
        default=default,
        metadata={
            "spec": dict(
                kind="choice", lo=None, hi=None, step=None, label=label, group=group, help=help,
                choices=choices,
            )
        },
    )
