"""`studio study sensitivity` and `studio study anneal`: the sensitivity to the assumed values and the
annealing over seeds. `register_subcommands(study_subparsers)` adds both to the `study` command's parser."""

from __future__ import annotations

import argparse
from typing import Any

from studio.cli import UsageError, add_json_option, emit, output_path
from studio.commands.batch import add_runner_options, progress_bar
from studio.files import prepare_output_dir
from studio.optimise import PAPER_ITERATIONS
from studio.study.anneal_seeds import MIN_SEEDS, QUICK_ITERATIONS, QUICK_PER_OBJECT, READINGS, run_anneal_seeds
from studio.study.sensitivity import run_sensitivity
from studio.study.sensitivity_table import METRICS, build_table, save_table


def register_subcommands(sub: argparse._SubParsersAction) -> None:
    """Add `sensitivity` and `anneal` to the `study` command's subparsers."""
    p = sub.add_parser(
        "sensitivity", help="move every assumed design value ±20 %%, one at a time, and measure what changes",
        description="For every design field marked 'assumed' (studio design fields), move it -20 % and +20 % "
        "(clamped to its bounds; a field whose default is 0 moves by 20 % of its range) and measure the Fig. 13 "
        "rates, the library hold rate (MuJoCo lift trials), Q at the design and a short annealing. Writes "
        "sensitivity.csv, sensitivity.json and tornado_<metric>.png; finished variants are kept and skipped on rerun.")
    p.add_argument("--quick", action="store_true", help="four fields, five objects, a 3-step annealing (minutes)")
    p.add_argument("--out", type=output_path, default="sensitivity-out", metavar="DIR",
                   help="output folder (default sensitivity-out; reused on resume)")
    p.add_argument("--fields", default=None, metavar="A,B,…", help="only these fields (default: every assumed one)")
    add_runner_options(p)
    add_json_option(p)
    p.set_defaults(handler=_sensitivity)

    a = sub.add_parser(
        "anneal", help="the link-length annealing over several seeds: the optimum's spread and Q of the paper's design",
        description="Run `studio optimise`'s annealing for seeds 0..N-1 into OUT/seed_<S>/ (a finished seed folder "
        "is read, not rerun), then report the spread of the optimum link lengths and Q, Q of the paper's "
        "34.2/58.4/44.4 mm design, and the three pulley-ratio readings.")
    a.add_argument("--seeds", type=int, default=MIN_SEEDS, metavar="N", help=f"seeds (at least {MIN_SEEDS})")
    a.add_argument("--iterations", type=int, default=None, metavar="N",
                   help=f"proposals after the seed (default {PAPER_ITERATIONS}; --quick {QUICK_ITERATIONS})")
    a.add_argument("--per-object", type=int, default=None, metavar="N",
                   help=f"grasps per object (default 42; --quick {QUICK_PER_OBJECT})")
    a.add_argument("--quick", action="store_true", help="a tiny budget, for a smoke run")
    a.add_argument("--out", type=output_path, default="anneal-out", metavar="DIR", help="folder of the seed folders")
    a.add_argument("--summary", type=output_path, default=None, metavar="DIR",
                   help="where anneal_summary.json, anneal_spread.png and the paper design's Q go (default: --out)")
    add_runner_options(a)
    add_json_option(a)
    a.set_defaults(handler=_anneal)


def _sensitivity(args: argparse.Namespace) -> int:
    fields = [f.strip() for f in args.fields.split(",") if f.strip()] if args.fields else None
    if fields is not None and not fields:
        raise UsageError(f"--fields {args.fields!r} names no field; give comma-separated design fields")
    out = prepare_output_dir(args.out, "--out folder")
    with progress_bar("sensitivity variants", enabled=not args.json) as update:
        run = run_sensitivity(out, quick=args.quick, fields=fields, workers=args.workers, scheduler=args.scheduler,
                              progress=update)
    table = build_table(run.rows, run.skipped_fields, run.budget.to_dict())
    files = save_table(table, out)
    data = {**table.to_dict(), "ran": run.ran, "seconds": run.seconds, "files": {k: str(v) for k, v in files.items()}}
    emit(args, data, _sensitivity_text(table, run.ran, run.seconds, out))
    return 0


def _sensitivity_text(table: Any, ran: int, seconds: float, out: Any) -> str:
    lines = [f"{len(table.lines) - 1} variants ({ran} measured now, {seconds:.0f} s); budget {table.budget['name']}",
             "baseline: " + ", ".join(f"{m} {v:.3g}" for m, v in table.baseline.items()),
             "Fig. 13 conclusions at the baseline: " + ", ".join(f"{k} {v}" for k, v in table.baseline_labels.items())]
    for m in ("hold_rate_library", "ejected_sequential_equal_torque", "q_design", "anneal_best_q"):
        top = ", ".join(f"{f} ({lo:+.3g}/{hi:+.3g})" for f, lo, hi in table.ranked(m)[:4])
        lines.append(f"largest change of {METRICS[m][0]}: {top}")
    notes = [f"  {ln['field']} {ln['direction']}: {ln['note']}" for ln in table.lines if ln["note"] and ln["field"]]
    if notes:
        lines += ["how values were chosen:", *notes]
    lines.append("fields that decide the conclusions: " + (", ".join(table.deciding) or "none"))
    lines.append(f"skipped (not numeric): {', '.join(table.skipped_fields) or 'none'}")
    lines.append(f"wrote {out}/sensitivity.csv, sensitivity.json, tornado_<metric>.png")
    return "\n".join(lines)


def _anneal(args: argparse.Namespace) -> int:
    default_iterations = QUICK_ITERATIONS if args.quick else PAPER_ITERATIONS
    iterations = args.iterations if args.iterations is not None else default_iterations
    per_object = args.per_object if args.per_object is not None else (QUICK_PER_OBJECT if args.quick else 42)
    out = prepare_output_dir(args.out, "--out folder")
    with progress_bar("annealing seeds", enabled=not args.json) as update:
        seeds = run_anneal_seeds(out, seeds=args.seeds, iterations=iterations, per_object=per_object,
                                 workers=args.workers, scheduler=args.scheduler, summary_dir=args.summary,
                                 progress=update)
    s = seeds.summary()
    emit(args, s, _anneal_text(s))
    return 0


def _spread(d: dict[str, Any], digits: int = 4) -> str:
    if not d.get("n"):
        return "n/a"
    return f"median {d['median']:.{digits}g} (min {d['min']:.{digits}g}, max {d['max']:.{digits}g})"


def _anneal_text(s: dict[str, Any]) -> str:
    lines = [f"seeds {s['seeds']} (run now: {s['ran'] or 'none'}); budgets (iterations, per object): {s['budgets']}"]
    for f, v in s["best_mm"].items():
        lines.append(f"  {f:20s} {_spread(v)} mm; paper {s['paper_mm'][f]:g}")
    lines.append(f"  Q of our optima {_spread(s['best_quality'])}; the paper's design {_spread(s['paper_quality'])}")
    lines.append(f"pulley ratio (paper {s['paper_pulley_ratio']}); the springs impose "
                 f"{_spread(s['free_closing_ratio'])}:")
    for k, what in READINGS.items():
        r = s["readings"][k]
        lines.append(f"  {what}: {_spread(r['ratio'])}, R² {_spread(r['r_squared'], 3)}")
    return "\n".join(lines)
