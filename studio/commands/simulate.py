"""`studio simulate`: one physics trial of a design on a library object or a user mesh; npz out, outcome."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from objects.importer import UNITS_TO_MM
from studio.cli import add_design_options, add_json_option, design_from_args, emit, output_path, seed_value
from studio.commands.progress import progress_bar
from studio.design import MECHANISMS
from studio.files import prepare_output_file
from studio.sim.trajectory import ENGINES


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate", help="run a pybullet trial (close, lift, pick_place) and save the trajectory",
        description="Simulate the gripper on an object: the motor closes the fingers to stall (close), "
        "then lifts and shakes (lift), or an arm picks and places it (pick_place). Prints the outcome "
        "(held / caged / ejected / pulled_in / dropped / missed / diverged, placed / not_placed; marginal with "
        "--verify) with its reason and deciding numbers; --out saves the replay as .npz.")
    add_design_options(p)
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--object", metavar="NAME", help="library or imported object (`studio objects list`)")
    what.add_argument("--mesh", metavar="FILE", help="user mesh (STL, OBJ, PLY, …) imported as the object")
    what.add_argument("--grasp", metavar="POOL.npz:K|all",
                      help="start from planned grasp K (or every grasp) of a saved pool (`studio plan --out`), on "
                      "the object as planned, with the pool's design unless --design is given")
    p.add_argument("--mass-g", type=float, default=None, help="mass of a --mesh object in grams")
    p.add_argument("--units", default="auto", choices=("auto", *UNITS_TO_MM),
                   help="units of a --mesh file; auto: largest extent < 1 -> m, 1 to 5 -> cm, else mm")
    p.add_argument("--mechanism", choices=MECHANISMS, default=None, help="tendon network (default: the design's)")
    p.add_argument("--trial", choices=("close", "lift", "pick_place"), default="close")
    p.add_argument("--approach", choices=("top", "side"), default="top",
                   help="top: pointing down, elongated objects lying (default); side: upright object, "
                   "gripper horizontal next to it (close and lift)")
    p.add_argument("--engine", choices=ENGINES, default="pybullet",
                   help="physics engine: pybullet (default) or mujoco (close and lift; see docs/mujoco.md)")
    p.add_argument("--seed", type=seed_value, default=0, help="placement jitter and sensor noise seed")
    p.add_argument("--verify", action="store_true",
                   help="rerun at half the time step and twice the solver iterations; a changed outcome is 'marginal'")
    p.add_argument("--out", type=output_path, metavar="FILE.npz", default=None,
                   help="save the trajectory here (with --grasp POOL:all: a directory, one grasp_K.npz each)")
    add_json_option(p)
    p.set_defaults(handler=_simulate)


def object_from_args(args: argparse.Namespace) -> Any:
    """The library object named by --object, or the --mesh file imported (ObjectError if bad)."""
    if getattr(args, "mesh", None):
        from objects.importer import import_mesh

        return import_mesh(args.mesh, mass_g=args.mass_g, units=getattr(args, "units", "auto")).object
    from objects.library import get_object

    return get_object(args.object)


def _simulate(args: argparse.Namespace) -> int:
    if args.grasp:
        return _simulate_grasps(args)
    design = design_from_args(args)  # bad input is refused before pybullet loads
    obj = object_from_args(args)
    if args.out:
        prepare_output_file(args.out, "--out file")
    from studio.sim.trial import run_trial

    show_bar = not args.json and sys.stderr.isatty()
    label = f"{args.trial} {getattr(obj, 'name', 'object')}"
    with progress_bar(label, show_bar, transient=True, counts=False) as update:
        traj = run_trial(design, obj, args.trial, mechanism=args.mechanism, seed=args.seed,
                         progress=(lambda fraction: update(fraction, 1.0)) if show_bar else None,
                         approach=args.approach, verify=args.verify, engine=args.engine)
    data = traj.summary()
    data["estimator"] = _estimator_verdict(traj)
    if args.out:
        data["file"] = str(traj.save(args.out))
    m = ", ".join(f"{k} {v:.3g}" for k, v in traj.metrics.items())
    data["engine"] = args.engine
    human = (f"{data['trial']} {data['object']} ({data['mechanism']}, {args.engine}, seed {data['seed']}): "
             f"{traj.outcome}\n"
             f"  {traj.reason}\n  {m}" + (f"\n  saved {data['file']}" if args.out else "")
             + (f"\n  sensors say: {data['estimator']['outcome']} ({data['estimator']['reason']})"
                if data["estimator"] else ""))
    emit(args, data, human)
    return 0


def _simulate_grasps(args: argparse.Namespace) -> int:
    """--grasp POOL.npz:K|all: one trial per planned grasp, from the planned pose."""
    from pathlib import Path

    from studio.design import apply_overrides, load_design
    from studio.errors import SimulationError
    from studio.sim.grasp_start import GraspStart, parse_grasp_spec
    from studio.sim.trial import run_trial

    pool, indices, path = parse_grasp_spec(args.grasp)
    many = len(indices) > 1 or args.grasp.endswith(":all")
    rows: list[dict[str, Any]] = []
    human: list[str] = []
    for k in indices:
        start = GraspStart.from_pool(pool, k, source=path)
        base = load_design(args.design) if args.design else (start.planned_design() or design_from_args(args))
        design = apply_overrides(base, args.overrides or [])
        try:
            traj = run_trial(design, start.obj(), args.trial, mechanism=args.mechanism, seed=args.seed,
                             verify=args.verify, start=start, engine=args.engine)
        except SimulationError as exc:
            if not many:
                raise
            rows.append({"grasp": k, "object": start.object_name, "outcome": "refused", "reason": str(exc)})
            human.append(f"grasp {k:4d} {start.object_name:24s} refused: {exc}")
            continue
        data = traj.summary() | {"grasp": k, "planned_links": list(start.planned_links)}
        if args.out:
            out = Path(args.out) / f"grasp_{k}.npz" if many else Path(args.out)
            data["file"] = str(traj.save(out))
        rows.append(data)
        human.append(f"grasp {k:4d} {start.object_name:24s} {traj.outcome:9s} {traj.reason}"
                     + (f"\n  saved {data['file']}" if "file" in data else ""))
    if not many:
        emit(args, rows[0], human[0])
        return 0
    counts: dict[str, int] = {}
    for r in rows:
        counts[str(r["outcome"])] = counts.get(str(r["outcome"]), 0) + 1
    human.append(f"{len(rows)} grasps of {path}: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    emit(args, {"pool": path, "trial": args.trial, "counts": counts, "grasps": rows}, "\n".join(human))
    return 0


def _estimator_verdict(traj: Any) -> dict[str, Any] | None:
    """The grasp-state estimator's verdict from the trial's sensor readings (None for pick_place)."""
    if traj.metadata.get("trial") not in ("close", "lift"):
        return None
    from studio.detection import verdict_beside_truth

    return verdict_beside_truth(traj)


