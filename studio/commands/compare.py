"""`studio compare`: every mechanism on every library object; a CSV and Markdown table and a summary."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from studio.cli import UsageError, add_design_options, add_json_option, design_from_args, emit, output_path, seed_value
from studio.design import MECHANISMS
from studio.errors import quote
from studio.files import prepare_output_dir
from studio.sim.trajectory import ENGINES


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare", help="run every mechanism on every object (the paper's Fig. 13 claim)",
        description="Simulate the same trial for each mechanism on each object and tabulate every outcome class "
        "(held, caged, ejected, pulled_in, dropped, missed, diverged; marginal with --verify) with the "
        "reason. --out DIR writes comparison.csv and comparison.md.")
    add_design_options(p)
    p.add_argument("--objects", default="all", metavar="all|NAME,…", help="library objects (default: all)")
    p.add_argument("--grasp", metavar="POOL.npz:K|all", default=None,
                   help="start from planned grasp K (or every grasp) of a saved pool (`studio plan --out`) on the "
                   "--objects instead of the approach preset; a table row per grasp, 'object#K'")
    p.add_argument("--mechanisms", default="all", metavar="all|M,…", help=f"from {', '.join(MECHANISMS)}")
    p.add_argument("--trial", choices=("close", "lift", "pick_place"), default="lift")
    p.add_argument("--approach", choices=("top", "side"), default="top",
                   help="top: pointing down, elongated objects lying; side: upright objects, horizontal gripper")
    p.add_argument("--engine", choices=(*ENGINES, "both"), default="pybullet",
                   help="physics engine; both: every trial in pybullet and MuJoCo, where the verdicts agree, "
                   "each disagreement re-run at half step (close and lift)")
    p.add_argument("--seed", type=seed_value, default=0, help="first seed")
    p.add_argument("--seeds", type=int, default=1, metavar="N",
                   help="run every cell with N seeds (seed .. seed+N-1); marginal grasps differ between seeds")
    p.add_argument("--verify", action="store_true",
                   help="rerun every cell at half the time step and twice the solver iterations; cells whose outcome "
                   "changes are 'marginal' (the summary counts them)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes (0 or 1: in this process; default: one per CPU)")
    p.add_argument("--out", type=output_path, metavar="DIR", default=None,
                   help="write comparison.csv and comparison.md here")
    add_json_option(p)
    p.set_defaults(handler=_compare)


def _names(text: str, allowed: list[str], what: str) -> list[str]:
    if text.strip() == "all":
        return list(allowed)
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise UsageError(f"--{what}s {quote(text)} names no {what}; give 'all' or comma-separated names from: "
                         f"{', '.join(allowed)}")
    for n in names:
        if n not in allowed:
            raise UsageError(f"unknown {what} {quote(n)}; choose from: all, {', '.join(allowed)}")
    return names


def _compare(args: argparse.Namespace) -> int:
    from objects.library import object_names
    from studio.commands.batch import progress_bar
    from studio.sim.compare import compare

    design = design_from_args(args)
    if args.out:
        prepare_output_dir(args.out, "--out folder")
    if args.seeds < 1:
        raise UsageError(f"--seeds {args.seeds}: need at least 1")
    objects = _names(args.objects, object_names(), "object")
    mechanisms = _names(args.mechanisms, list(MECHANISMS), "mechanism")
    if args.engine == "both":
        return _cross_check(args, design, objects, mechanisms)
    with progress_bar(f"compare {args.trial}", enabled=not args.json) as update:
        result = compare(design, objects, mechanisms, trial=args.trial, seeds=range(args.seed, args.seed + args.seeds),
                         workers=args.workers, approach=args.approach, verify=args.verify,
                         progress=update, engine=args.engine, grasps=args.grasp)
    files = {k: str(v) for k, v in result.save(args.out).items()} if args.out else {}
    data = {"trial": result.trial, "approach": result.approach, "engine": args.engine, "objects": result.objects,
            "mechanisms": result.mechanisms, "counts": result.counts(), "verify": result.verify,
            "marginal": result.marginal_count() if result.verify else None, "rows": result.rows, "files": files}
    human = result.markdown() + "\n" + result.taxonomy_table() + "\n" + result.summary()
    if files:
        human += "\n" + "\n".join(f"wrote {v}" for v in files.values())
    emit(args, data, human)
    return 0


def _cross_check(args: argparse.Namespace, design: Any, objects: list[str], mechanisms: list[str]) -> int:
    from studio.commands.batch import progress_bar
    from studio.design import write_atomic
    from studio.sim.crosscheck import cross_check

    if args.trial not in ("close", "lift"):
        raise UsageError(f"--engine both --trial {args.trial}: MuJoCo runs close and lift only")
    with progress_bar(f"cross-check {args.trial}", enabled=not args.json) as update:
        result = cross_check(design, objects, mechanisms, trial=args.trial,
                             seeds=range(args.seed, args.seed + args.seeds), workers=args.workers,
                             approach=args.approach, progress=update, grasps=args.grasp, verify=args.verify)
    agree, total = result.agreement()
    summary = result.summary()
    files = {"summary": str(write_atomic(Path(args.out) / "crosscheck.txt", summary + "\n"))} if args.out else {}
    data = {"trial": result.trial, "engine": "both", "agree": agree, "total": total,
            "squeeze_ratio_mujoco_over_pybullet": result.squeeze_ratio(), "rows": result.rows,
            "verify": args.verify, "marginal": result.marginal(), "grasps": args.grasp,
            "carried_agree": result.carry_agreement()[0],
            "disagreements": [{"object": d.object_name, "mechanism": d.mechanism, "seed": d.seed,
                               "outcome": d.outcome, "half_step": d.halved, "squeeze_n": d.squeeze_n,
                               "contact_lost_s": d.contact_lost_s, "cause": d.cause, "reason": d.reason}
                              for d in result.disagreements],
            "files": files}
    emit(args, data, summary + "".join(f"\nwrote {v}" for v in files.values()))
    return 0
