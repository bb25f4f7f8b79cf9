"""The `studio` command: subcommands registered from `studio.commands.*`; JSON with --json.

A bad input prints one line to stderr and exits 2. Every subcommand module exposes
`register(subparsers)`, which adds its parser and sets `handler(args) -> int` as the default.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from studio.design import FIELD_SPECS, GripperDesign, apply_overrides, load_design
from studio.errors import StudioError, quote
from studio.files import describe_os_error
from studio.jsonable import json_default

#: Subcommand modules under studio/commands, in the order `studio --help` lists them.
COMMAND_MODULES: tuple[str, ...] = (
    "design", "serve", "batch", "objects", "simulate", "compare", "export", "plan", "optimise", "sensing", "study",
    "report",
)


class UsageError(StudioError):
    """Bad command-line usage (exit 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one clear line, exit 2
        raise UsageError(f"{self.prog}: {message}")


def add_design_options(parser: argparse.ArgumentParser) -> None:
    """--design FILE and repeatable --set field=value, shared by every command that takes a design."""
    parser.add_argument("--design", metavar="FILE", help="design file (.toml or .json); default: built-in")
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="FIELD=VALUE",
        help="override one design field (repeatable); `studio design fields` lists them",
    )


def add_json_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def design_from_args(args: argparse.Namespace) -> GripperDesign:
    base = load_design(args.design) if getattr(args, "design", None) else GripperDesign()
    return apply_overrides(base, getattr(args, "overrides", []) or [])


def emit(args: argparse.Namespace, data: Any, human: str) -> None:
    """Print JSON (with --json) or the human-readable text."""
    if getattr(args, "json", False):
        print(json.dumps(data, indent=2, default=json_default))
    else:
        print(human)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="studio",
        description="Gripper Studio: design, simulate and export a tendon-driven adaptive gripper.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(f"studio.commands.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(list(argv) if argv is not None else None)
        return int(args.handler(args) or 0)
    except StudioError as exc:
        print(f"error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except OSError as exc:  # an unwritable path, a full disk, a port in use: the system's reason
        print(f"error: {_one_line(describe_os_error(exc))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


#: The longest error line printed; messages quote values shortly, this bounds the rest.
MAX_ERROR_CHARS = 4000


def _one_line(text: str) -> str:
    line = " ".join(text.split())
    return line if len(line) <= MAX_ERROR_CHARS else line[:MAX_ERROR_CHARS] + " …"


def output_path(text: str) -> str:
    """argparse type of every --out option: a path that is not empty (which would mean the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path is not allowed; give a file or folder name")
    return text


def seed_value(text: str) -> int:
    """argparse type of every --seed option: a whole number from 0 to 2**32 - 1 (what numpy takes)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{quote(text)} is not a whole number; allowed: 0 to {2**32 - 1}") from None
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(f"{quote(value)} is out of range; allowed: 0 to {2**32 - 1}")
    return value


def field_help_lines() -> list[str]:
    return [
        f"{s.name:36s} {s.label} ({s.lo:g}..{s.hi:g}, default {s.default})" if s.kind != "choice"
        else f"{s.name:36s} {s.label} ({'|'.join(s.choices)}, default {s.default})"
        for s in FIELD_SPECS.values()
    ]


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
