"""Design panels generated from the field metadata (FIELD_SPECS, GROUPS): one input per field."""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from typing import Any

import viser

from studio.design import FIELD_SPECS, GROUPS, FieldSpec, GripperDesign

#: Called with (field name, handle) on viser's event loop: it must return at once (note the value,
#: queue the work). It reads `handle.value` itself, under its own lock, as the latest value.
FieldCallback = Callable[[str, Any], None]


#: The small mark beside each input's label: where the field's default comes from.
SOURCE_MARKS = {"paper": "· paper", "derived": "· derived", "assumed": "· assumed"}


def panel_label(spec: FieldSpec) -> str:
    """The input's label: the field's label and its provenance mark (e.g. "Knuckle length [mm] · paper")."""
    return f"{spec.label} {SOURCE_MARKS[spec.source]}"


def _hint(spec: FieldSpec) -> str:
    return f"{spec.help}. Default {spec.default}: {spec.source} — {spec.source_note}"


def add_field_input(gui: viser.GuiApi, spec: FieldSpec, value: Any) -> Any:
    """A slider for a number field, a dropdown for a choice field; the hover hint is the help text and
    the provenance of the default (the label carries the short mark)."""
    label, hint = panel_label(spec), _hint(spec)
    if spec.kind == "choice":
        return gui.add_dropdown(label, spec.choices, initial_value=value, hint=hint)
    assert spec.lo is not None and spec.hi is not None and spec.step is not None
    if spec.kind == "int":
        return gui.add_slider(label, min=int(spec.lo), max=int(spec.hi), step=int(spec.step),
                              initial_value=int(value), hint=hint)
    return gui.add_slider(label, min=spec.lo, max=spec.hi, step=spec.step, initial_value=float(value), hint=hint)


def build_design_panels(gui: viser.GuiApi, design: GripperDesign, on_change: FieldCallback,
                        *, expand: tuple[str, ...] = ("Links",)) -> dict[str, Any]:
    """One folder per panel group (in GROUPS order), one input per field, wired to `on_change`.

    Args:
        gui: the tab's GUI API (client-scoped, so tabs stay independent).
        design: the values to start from.
        on_change: called with (field name, handle) on every change, on viser's event loop.
        expand: groups whose folders start open.

    Returns:
        field name -> handle.
    """
    handles: dict[str, Any] = {}
    for group in GROUPS:
        specs = [s for s in FIELD_SPECS.values() if s.group == group]
        if not specs:
            continue
        with gui.add_folder(group, expand_by_default=group in expand):
            for spec in specs:
                h = add_field_input(gui, spec, getattr(design, spec.name))
                h.on_update(_forward(spec.name, h, on_change))
                handles[spec.name] = h
    return handles


def _forward(name: str, handle: Any, on_change: FieldCallback) -> Callable[[Any], Awaitable[None]]:
    """The input's callback, a coroutine: viser awaits it on its event loop instead of handing every
    slider event to a pool thread, so `on_change` must only note the value and queue work."""

    async def cb(_event: Any) -> None:
        on_change(name, handle)

    return cb


def sync_panels(handles: dict[str, Any], design: GripperDesign,
                names: tuple[str, ...] | None = None) -> None:
    """Show the design's values in the inputs (after an undo, a load or a refused change)."""
    for name in names if names is not None else tuple(handles):
        h = handles[name]
        value = getattr(design, name)
        if h.value != value:
            h.value = value
