"""`studio design show|check|fields`: the validated design, its derived quantities, the field list."""

from __future__ import annotations

import argparse

from studio.cli import add_design_options, add_json_option, design_from_args, emit, field_help_lines
from studio.derived import derive, format_derived
from studio.design import FIELD_SPECS, SOURCES, GripperDesign, load_design


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("design", help="show, check or list the design fields")
    dsub = p.add_subparsers(dest="design_command", metavar="ACTION", parser_class=type(p))
    dsub.required = True

    show = dsub.add_parser("show", help="the validated design and its derived quantities",
                           description="Print the design (defaults, a file, and --set overrides) and "
                           "its derived quantities.", epilog="fields:\n  " + "\n  ".join(field_help_lines()),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    add_design_options(show)
    add_json_option(show)
    show.set_defaults(handler=_show)

    check = dsub.add_parser("check", help="validate a design file (exit 2 with the reason if invalid)")
    check.add_argument("file", metavar="FILE", help="design file (.toml or .json)")
    add_json_option(check)
    check.set_defaults(handler=_check)

    fields = dsub.add_parser("fields", help="list every design field with its unit, bounds, default and where the "
                             "default comes from (paper with its section, derived, or assumed with the reason)")
    add_json_option(fields)
    fields.set_defaults(handler=_fields)


def _show(args: argparse.Namespace) -> int:
    design = design_from_args(args)
    derived = derive(design)
    data = {"design": design.to_dict(), "derived": derived}
    default = GripperDesign()
    rows = []
    for name, value in design.to_dict().items():
        mark = "" if value == getattr(default, name) else "   *"
        rows.append(f"  {name:36s} {value}{mark}")
    human = "design (* = not the default):\n" + "\n".join(rows) + "\n\nderived:\n" + format_derived(derived)
    emit(args, data, human)
    return 0


def _check(args: argparse.Namespace) -> int:
    design = load_design(args.file)
    emit(args, {"file": args.file, "valid": True, "design": design.to_dict()}, f"{args.file}: valid design")
    return 0


def _fields(args: argparse.Namespace) -> int:
    data = [
        {"name": s.name, "label": s.label, "group": s.group, "kind": s.kind, "min": s.lo, "max": s.hi,
         "step": s.step, "default": s.default, "choices": list(s.choices), "help": s.help,
         "source": s.source, "source_note": s.source_note}
        for s in FIELD_SPECS.values()
    ]
    lines = [f"{line}\n{'':36s} [{s.source}] {s.source_note}"
             for line, s in zip(field_help_lines(), FIELD_SPECS.values(), strict=True)]
    counts = {k: sum(s.source == k for s in FIELD_SPECS.values()) for k in SOURCES}
    lines.append(", ".join(f"{v} {k}" for k, v in counts.items()) + f" of {len(FIELD_SPECS)} fields")
    emit(args, data, "\n".join(lines))
    return 0
