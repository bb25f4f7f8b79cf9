"""`studio plan`: build a grasp pool over the object library and print its per-object summary."""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any

import numpy as np

from objects.library import get_object, object_names
from studio.cli import UsageError, add_design_options, add_json_option, design_from_args, emit, output_path, seed_value
from studio.commands.progress import progress_bar
from studio.files import prepare_output_file
from studio.grasp.pool import PAPER_POOL_SIZE, build_pool
from studio.sim.trajectory import ENGINES

#: Grasps touching with all four links that the summary lists by their pool index
FOUR_LINK_LISTED = 20


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plan", help="plan a grasp pool over the object library (object-slicing planner)",
        description="Plan grasps with the object-slicing planner on library objects, score them with the "
        "wrench-space volume and epsilon, print a summary per object and optionally save the pool (.npz).")
    add_design_options(p)
    p.add_argument("--objects", default="all", metavar="all|NAME,...",
                   help="objects to plan on: 'all' (default) or comma-separated library names")
    p.add_argument("--per-object", type=int, default=None, metavar="N",
                   help="grasps wanted per object (default: the paper's pool of 760 shared over the library's "
                   "objects, rounded up: 43 each for 18)")
    p.add_argument("--seed", type=seed_value, default=0, metavar="S", help="planner seed (default 0)")
    p.add_argument("--mechanism", default=None, metavar="NAME", help="override the design's mechanism")
    p.add_argument("--lying", action="store_true",
                   help="plan on the objects as the top-approach trial places them (tall objects laid on their "
                   "side, e.g. the lying PET bottle); the pool records each object's pose")
    p.add_argument("--out", type=output_path, default=None, metavar="FILE", help="save the pool as .npz")
    p.add_argument("--check-sim", type=int, default=0, metavar="N",
                   help="compare N sampled grasps per object with close trials (planned on the object as the "
                   "simulation places it) and print the agreement")
    p.add_argument("--engine", choices=ENGINES, default="pybullet",
                   help="physics engine of --check-sim (default pybullet)")
    add_json_option(p)
    p.set_defaults(handler=_plan)


def _object_names(spec: str) -> list[str]:
    if spec.strip() == "all":
        return object_names()
    names = [n.strip() for n in spec.split(",") if n.strip()]
    if not names:
        raise UsageError("--objects: give 'all' or comma-separated object names")
    for n in names:
        get_object(n)  # raises ObjectError naming the known objects
    return names


def _plan(args: argparse.Namespace) -> int:
    if args.per_object is not None and args.per_object < 1:
        raise UsageError(f"--per-object {args.per_object}: must be at least 1")
    if args.check_sim < 0:
        raise UsageError(f"--check-sim {args.check_sim}: must be at least 0")
    design = design_from_args(args)
    if args.out:
        prepare_output_file(args.out, "--out file")
    if args.mechanism is not None:
        design = design.replace(mechanism=args.mechanism)
    names = _object_names(args.objects)
    if args.per_object is None:  # the paper's pool shared over the library, whichever objects are planned
        args.per_object = math.ceil(PAPER_POOL_SIZE / len(object_names()))
    start = time.perf_counter()
    with progress_bar("planning", sys.stderr.isatty() and not args.json, transient=True) as progress:
        targets: list[Any] = list(names)
        if args.lying:
            from studio.sim.layout import placed_object  # numpy only: the trial's placement rule

            targets = [placed_object(get_object(n)) for n in names]
        pool = build_pool(design, targets, args.per_object, seed=args.seed, progress=progress)
    elapsed = time.perf_counter() - start
    saved = str(pool.save(args.out)) if args.out else None
    rows = [r.to_dict() for r in pool.summary()]
    data = {"num_grasps": len(pool), "num_objects": len(names), "total_quality": pool.total_quality(),
            "force_closed_ratio": float(pool.force_closure.mean()) if len(pool) else 0.0,
            "contacts": pool.contact_link_counts(), "seconds": elapsed, "seed": args.seed,
            "four_link_grasps": [int(k) for k in np.flatnonzero(pool.num_contacts == 4)],
            "mechanism": design.mechanism, "out": saved, "objects": rows}
    human = _format(data)
    if args.check_sim:
        from studio.sim.planner_check import check_planner  # the physics only with the flag

        with progress_bar("simulating", sys.stderr.isatty() and not args.json, transient=True) as sim_progress:
            check = check_planner(design, names, grasps_per_object=args.check_sim, seed=args.seed,
                                  planned_per_object=args.per_object, progress=sim_progress, engine=args.engine)
        data["sim_check"] = check.to_dict()
        human += "\n\n" + check.markdown()
    emit(args, data, human)
    return 0


def _format(data: dict) -> str:
    head = f"{'object':24s} {'grasps':>6s} {'fc':>5s} {'vol mean':>10s} {'vol max':>10s} {'eps mean':>9s} " \
           f"{'eps max':>9s} {'Q':>10s}"
    lines = [head, "-" * len(head)]
    for r in data["objects"]:
        lines.append(f"{r['name']:24s} {r['num_grasps']:6d} {r['force_closed_ratio']:5.2f} {r['volume_mean']:10.3e} "
                     f"{r['volume_max']:10.3e} {r['epsilon_mean']:9.4f} {r['epsilon_max']:9.4f} {r['quality']:10.3e}")
    c = data["contacts"]
    lines.append("-" * len(head))
    lines.append(f"{data['num_grasps']} grasps on {data['num_objects']} objects in {data['seconds']:.1f} s "
                 f"({data['mechanism']}); force-closed {data['force_closed_ratio']:.0%}; "
                 f"Q = {data['total_quality']:.4g} (force-closed volumes summed)")
    lines.append(f"contacts per grasp: 2: {c['2_contacts']}, 3: {c['3_contacts']}, 4: {c['4_contacts']}")
    four = data["four_link_grasps"]
    if four:
        shown = ", ".join(map(str, four[:FOUR_LINK_LISTED])) + (f" and {len(four) - FOUR_LINK_LISTED} more"
                                                              if len(four) > FOUR_LINK_LISTED else "")
        lines.append(f"touching with all four links: {shown} "
                     f"(run one: studio simulate --grasp {data['out'] or 'POOL.npz'}:K --trial lift)")
    if data["out"]:
        lines.append(f"pool saved to {data['out']}")
    return "\n".join(lines)
