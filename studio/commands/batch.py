"""`studio batch SWEEP.toml --out DIR`: evaluate a sweep of designs into one results table.

Also home of the options every batch-style command shares: `--workers N | --scheduler ADDRESS`
(`add_runner_options`, `runner_from_args`); `progress_bar` (from `studio.commands.progress`) is re-exported.
"""

from __future__ import annotations

import argparse

from studio.batch import load_sweep, run_sweep
from studio.cli import add_json_option, emit, output_path
from studio.commands.progress import progress_bar
from studio.engine import Runner, make_runner
from studio.files import prepare_output_dir

__all__ = ["add_runner_options", "progress_bar", "register", "runner_from_args"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "batch", help="evaluate a sweep of designs (export, derived, grasp quality, trials) into a table",
        description="Evaluate every design of a sweep file into DIR/results.csv and DIR/results.json. "
        "A rerun into the same DIR skips designs already finished. See studio.batch for the file format.",
    )
    p.add_argument("sweep", metavar="SWEEP.toml", help="sweep file")
    p.add_argument("--out", type=output_path, required=True, metavar="DIR",
                   help="output directory (created; reused on resume)")
    add_runner_options(p)
    add_json_option(p)
    p.set_defaults(handler=_batch)


def add_runner_options(parser: argparse.ArgumentParser) -> None:
    """--workers N | --scheduler ADDRESS (mutually exclusive)."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--workers", type=int, metavar="N", default=None,
                       help="local worker processes (0 or 1: in this process; default: one per CPU)")
    group.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="run on an existing Dask cluster, e.g. tcp://127.0.0.1:8786 (needs the 'dask' extra)")


def runner_from_args(args: argparse.Namespace) -> Runner:
    return make_runner(workers=args.workers, scheduler=args.scheduler)


def _batch(args: argparse.Namespace) -> int:
    sweep = load_sweep(args.sweep)
    prepare_output_dir(args.out, "--out folder")
    with runner_from_args(args) as runner, progress_bar(f"sweep ({runner.description})",
                                                        enabled=not args.json) as update:
        result = run_sweep(sweep, args.out, runner, progress=update)
    data = {**result.to_dict(), "rows": list(result.rows)}
    human = (
        f"{result.num_designs} designs: {result.num_computed} computed, {result.num_skipped} already done, "
        f"{result.num_errors} refused or failed, in {result.seconds:.1f} s\n"
        f"table: {result.csv_path}\n       {result.json_path}"
    )
    errors = [r for r in result.rows if r["error"]]
    if errors:
        human += "\nerrors:\n" + "\n".join(f"  {r['design_id']}: {r['error']}" for r in errors[:10])
        if len(errors) > 10:
            human += f"\n  … and {len(errors) - 10} more (see the table)"
    emit(args, data, human)
    return 0
