"""What the physics optimiser may vary: the link lengths always, other design fields on request (`--vary`)."""

from __future__ import annotations

from collections.abc import Sequence

from studio.design import FIELD_SPECS, FieldSpec, optimisable_fields
from studio.optimise.objective import OptimiseError

#: `--vary` names: a group name stands for its fields; a field may also be named on its own.
VARY_GROUPS: dict[str, tuple[str, ...]] = {
    "pulleys": ("proximal_pulley_radius_mm", "distal_pulley_radius_mm"),
    "springs": ("proximal_spring_nmm_per_rad", "distal_spring_nmm_per_rad"),
    "preloads": ("proximal_spring_preload_deg", "distal_spring_preload_deg"),
    "palm": ("palm_width_mm",),
    "open_stops": ("proximal_open_stop_deg", "distal_open_stop_deg"),
    "force_limit": ("tendon_force_limit_n",),
}

#: Every field `--vary` accepts, in a stable order.
VARIABLE_FIELDS: tuple[str, ...] = tuple(f for fields in VARY_GROUPS.values() for f in fields)


def link_fields() -> tuple[str, ...]:
    """The link lengths (paper Table 1), always varied."""
    return tuple(s.name for s in optimisable_fields())


def allowed_vary_names() -> tuple[str, ...]:
    return (*VARY_GROUPS, *VARIABLE_FIELDS)


def parse_vary(text: str | Sequence[str] | None) -> tuple[str, ...]:
    """'pulleys,palm_width_mm' -> the extra fields to vary (groups expanded, no repeats, stable order).

    Raises:
        OptimiseError: a name that is neither a group nor a variable field (one line, with the allowed names).
    """
    if text is None:
        return ()
    names = [n.strip() for n in (text.split(",") if isinstance(text, str) else text) if n.strip()]
    chosen: list[str] = []
    for name in names:
        if name in VARY_GROUPS:
            chosen.extend(VARY_GROUPS[name])
        elif name in VARIABLE_FIELDS:
            chosen.append(name)
        else:
            what = "a design field that is not variable" if name in FIELD_SPECS else "unknown"
            if name in link_fields():
                what = "a link length, always varied"
            raise OptimiseError(f"--vary {name!r} is {what}; allowed: {', '.join(allowed_vary_names())}")
    return tuple(f for f in VARIABLE_FIELDS if f in set(chosen))


def variable_specs(vary: Sequence[str] = ()) -> tuple[FieldSpec, ...]:
    """The link lengths, then the chosen extra fields, each with its design field's bounds and step."""
    return tuple(FIELD_SPECS[n] for n in (*link_fields(), *parse_vary(vary)))
