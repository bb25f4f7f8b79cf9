"""`studio optimise`: the paper's link-length annealing, pulley-ratio regression and (optionally) §III-B tuning."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from studio.cli import add_design_options, add_json_option, design_from_args, emit, output_path, seed_value
from studio.commands.batch import add_runner_options, progress_bar, runner_from_args
from studio.design import save_design
from studio.files import prepare_output_dir, write_atomic
from studio.optimise import (
    PAPER_ITERATIONS,
    PAPER_LENGTHS_MM,
    PAPER_POOL_SIZE,
    PAPER_PULLEY_RATIO,
    AnnealResult,
    AnnealStep,
    MechanismTuning,
    OptimiseError,
    PoolAnalysis,
    analyse_pool,
    anneal,
    tune_mechanism,
)

_LABELS = {"knuckle_length_mm": "knuckle", "proximal_length_mm": "proximal", "distal_length_mm": "distal"}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "optimise", help="simulated annealing of the link lengths over a grasp pool (paper §III-B, §IV)",
        description="Anneal knuckle, proximal and distal length within Table 1, maximising Q (Σ wrench-space "
        "volume) over a grasp pool re-planned for every candidate; then regress the pulley ratio over the best "
        "design's pool. Writes history.csv, convergence.png, best_design.toml and result.json to --out. "
        "--objective hold|pareto instead searches with Optuna's NSGA-II for the simulated hold rate (and, for "
        "pareto, Q, PLA mass, closing time and aperture), resumable in --out; writes history.csv, pareto.csv, "
        "pareto.png, outcomes.csv, best_design.toml and result.json.",
    )
    add_design_options(p)
    p.add_argument("--objects", default="all", metavar="all|NAME,…",
                   help="objects of the pool: 'all' (the 18 of the library) or comma-separated names")
    p.add_argument("--iterations", type=int, default=PAPER_ITERATIONS, metavar="N",
                   help=f"proposals after the seed (default {PAPER_ITERATIONS}, as in the paper)")
    p.add_argument("--seed", type=seed_value, default=0, metavar="S", help="seed of the proposals and the planner")
    p.add_argument("--per-object", type=int, default=None, metavar="N",
                   help="grasps planned per object (q: default 42, 18 x 42 ≈ the paper's 760; hold/pareto: "
                   "grasps lifted per object and seed, default 4)")
    p.add_argument("--objective", choices=("q", "hold", "pareto"), default="q",
                   help="q: the paper's Q by simulated annealing (default); hold: the simulated hold rate of "
                   "lift trials from planned grasps; pareto: hold rate, Q, PLA mass, closing time and aperture "
                   "together (both by Optuna NSGA-II, with printability and bed fit as constraints)")
    p.add_argument("--vary", default=None, metavar="FIELD,…",
                   help="hold/pareto: also vary these fields within their bounds (groups: pulleys, springs, "
                   "preloads, palm, open_stops, force_limit, or the field names)")
    p.add_argument("--engine", choices=("mujoco", "pybullet"), default="mujoco",
                   help="hold/pareto: physics engine of the trials (default mujoco; the chosen design is "
                   "cross-checked in the other)")
    p.add_argument("--seeds", type=int, default=1, metavar="N",
                   help="hold/pareto: planner seeds per object (each plans its own --per-object grasps; default 1)")
    p.add_argument("--population", type=int, default=10, metavar="N",
                   help="hold/pareto: NSGA-II population (trials per generation; default 10); "
                   "generations = ceil(--iterations / N)")
    p.add_argument("--q-per-object", type=int, default=42, metavar="N",
                   help="pareto: grasps planned per object for Q (default 42)")
    p.add_argument("--holdout-seeds", type=int, default=None, metavar="N",
                   help="hold/pareto: after the search, score the chosen and the paper's design again on N "
                   "planner seeds the search never used (new grasps; default 3, --quick 1; 0: skip)")
    p.add_argument("--quick", action="store_true",
                   help="hold/pareto: a run of a few minutes (chips can, mug, PET bottle x 1 grasp, 2 generations "
                   "of 4, Q over 8 grasps per object)")
    p.add_argument("--tune-mechanism", action="store_true",
                   help="also run the §III-B step: search pulley radii and springs so both links touch together")
    p.add_argument("--out", type=output_path, default="optimise-out", metavar="DIR",
                   help="output directory (default optimise-out)")
    p.add_argument("--no-plot", action="store_true", help="do not draw convergence.png")
    add_runner_options(p)
    add_json_option(p)
    p.set_defaults(handler=_optimise)


def _optimise(args: argparse.Namespace) -> int:
    if args.objective != "q":
        return _physics(args)
    given = [o for o, v in (("vary", args.vary), ("quick", args.quick), ("holdout-seeds", args.holdout_seeds))
             if v not in (None, False, ())]
    if given:
        raise OptimiseError(f"--{given[0]} is for --objective hold or pareto; allowed with q: the link lengths "
                            "only")
    if args.per_object is None:
        args.per_object = 42
    design = design_from_args(args)
    out = prepare_output_dir(args.out, "--out folder")
    show = not args.json
    with runner_from_args(args) as runner:
        with progress_bar(f"annealing ({runner.description})", enabled=show) as update:

            def on_step(step: AnnealStep) -> None:
                update(step.iteration, step.iterations, best=f"Q {step.best_quality:.4g}",
                       at="/".join(f"{v:.1f}" for v in step.best_mm))

            result = anneal(design, args.objects, args.iterations, args.seed, runner,
                            per_object=args.per_object, progress=on_step)
        paths = result.save(out, plot=not args.no_plot)
        analysis = analyse_pool(result.best_design, args.objects, args.per_object, args.seed, runner)
        write_atomic(out / "pool_analysis.json", json.dumps(analysis.to_dict(), indent=2, default=str) + "\n")
        tuning = None
        if args.tune_mechanism:
            with progress_bar("pulley/spring search", enabled=show) as update:
                tuning = tune_mechanism(result.best_design, args.objects, args.per_object, args.seed, runner,
                                        progress=lambda d, t: update(d, t))
            write_atomic(out / "tuning.csv", tuning.table_csv())
            write_atomic(out / "tuning.json", json.dumps(tuning.to_dict(), indent=2, default=str) + "\n")

            paths["tuned_design"] = save_design(tuning.best_design, out / "tuned_design.toml")
    data: dict[str, Any] = {"anneal": result.to_dict(), "pool": analysis.to_dict(),
                            "files": {k: str(v) for k, v in paths.items()}}
    if tuning is not None:
        data["tuning"] = tuning.to_dict()
    emit(args, data, _human(result, analysis, tuning, paths))
    return 0


def _human(result: AnnealResult, analysis: PoolAnalysis, tuning: MechanismTuning | None,
           paths: dict[str, Path]) -> str:
    obj = result.objective
    lines = [
        f"simulated annealing: {result.iterations} iterations, seed {result.seed}, {len(obj.get('objects', []))} "
        f"objects x {obj.get('per_object')} grasps asked, {result.num_evaluations} pools planned, "
        f"{result.seconds:.1f} s on {result.runner}",
        f"  {'':10s} {'seed':>7s} {'ours':>7s} {'paper':>7s}   (mm)",
    ]
    for row in result.comparison():
        lines.append(f"  {_LABELS.get(row['field'], row['field']):10s} {row['seed_mm']:7.1f} {row['ours_mm']:7.1f} "
                     f"{PAPER_LENGTHS_MM.get(row['field'], math.nan):7.1f}")
    best_step = max(result.history, key=lambda s: s.quality)
    lines.append(f"  Q: seed {result.seed_quality:.4g} -> best {result.best_quality:.4g} "
                 f"({best_step.num_force_closure} force-closed of {best_step.num_grasps} grasps; the paper gives no Q)")
    if result.reason_totals:
        lines.append("  grasps that scored 0, over all candidates:")
        for reason, n in sorted(result.reason_totals.items(), key=lambda kv: -kv[1]):
            lines.append(f"    {n:7d}  {reason}")
    fit, wide, contact = analysis.fit, analysis.fit_with_stops, analysis.contact_fit
    lines += [
        f"pulley ratio over the best design's pool ({analysis.num_grasps} grasps; paper: {PAPER_PULLEY_RATIO} "
        f"over {PAPER_POOL_SIZE} grasps):",
        f"  free motion (no contact, no joint at a stop): {fit.ratio:.4f}, R² {fit.r_squared:.4f}, "
        f"{fit.num_samples} samples from {fit.num_used} of {fit.num_histories} finger closings",
        f"  the springs and pulleys impose r2·k1/(r1·k2) = {analysis.free_closing_ratio:.4f} on free closing "
        f"(r1/r2 = {analysis.pulley_ratio:.4f}): the free-motion regression recovers the design, not the objects",
        f"  with the preload onset and stop phases kept: {wide.ratio:.4f}, R² {wide.r_squared:.4f}, "
        f"{wide.num_samples} samples",
        f"  final angles of fingers touching with both links (the ratio those objects asked for): "
        f"{contact.ratio:.4f}, R² {contact.r_squared:.4f}, {contact.num_samples} fingers",
        "  contact classes: " + ", ".join(f"{k} {v}" for k, v in analysis.contact_classes.items())
        + f"; mean tendon travel between a finger's two link contacts {analysis.mean_contact_lag_mm:.2f} mm",
    ]
    if tuning is not None:
        b, base = tuning.best, tuning.baseline
        lines += [
            f"§III-B pulley/spring search ({len(tuning.candidates)} combinations, {tuning.seconds:.1f} s):",
            "  picked: " + ", ".join(f"{k} {v:g}" for k, v in b.values.items())
            + f"  (free-closing ratio {b.free_closing_ratio:.3f})",
            f"  unbalanced grasps (only proximal or only distal links touch): {b.num_unbalanced} of {b.num_grasps} "
            f"({100 * b.unbalanced_ratio:.1f} %), against {base.num_unbalanced} of {base.num_grasps} "
            f"({100 * base.unbalanced_ratio:.1f} %) for the design's own pulleys and springs",
            f"  mean tendon travel between a finger's two link contacts: {b.mean_contact_lag_mm:.2f} mm "
            f"(design's own: {base.mean_contact_lag_mm:.2f} mm)",
        ]
    lines.append("files: " + ", ".join(str(p) for p in paths.values()))
    return "\n".join(lines)


def _physics(args: argparse.Namespace) -> int:
    """--objective hold|pareto: NSGA-II over the physics (studio.optimise.search), resumable in --out."""
    from studio.optimise.search import QuickRun, SearchSettings, budget_for, format_search, search

    quick = QuickRun()
    objects = quick.objects if args.quick else args.objects
    per_object = quick.per_object if args.quick else (4 if args.per_object is None else args.per_object)
    budget = budget_for(args.objective, objects, per_object, args.seeds, args.engine,
                        quick.q_per_object if args.quick else args.q_per_object)
    population = quick.population if args.quick else args.population
    generations = quick.generations if args.quick else max(1, math.ceil(args.iterations / max(population, 1)))
    settings = SearchSettings(args.objective, budget, vary=args.vary or (), population=population,
                              generations=generations, seed=args.seed)
    holdout = (1 if args.quick else 3) if args.holdout_seeds is None else args.holdout_seeds
    design = design_from_args(args)
    out = prepare_output_dir(args.out, "--out folder")
    with runner_from_args(args) as runner, progress_bar(f"NSGA-II {args.objective} ({runner.description})",
                                                        enabled=not args.json) as update:
        result = search(settings, out, runner, design, progress=lambda d, t: update(d, t), holdout_seeds=holdout)
    paths = result.save(out, plot=not args.no_plot)
    data: dict[str, Any] = {**result.to_dict(), "outcomes": result.outcome_rows(),
                            "files": {k: str(v) for k, v in paths.items()}}
    emit(args, data, format_search(result) + "\nfiles: " + ", ".join(str(p) for p in paths.values()))
    return 0
