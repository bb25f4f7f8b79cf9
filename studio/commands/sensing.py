"""`studio sensing`: how well the grasp-state estimator reads library trials from the sensors alone."""

from __future__ import annotations

import argparse
from typing import Any

from studio.cli import UsageError, add_design_options, add_json_option, design_from_args, emit
from studio.design import MECHANISMS
from studio.sim.trajectory import ENGINES


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sensing", help="score the grasp-state estimator (hall encoders + motor current) against the simulator",
        description="Simulate library trials, run the firmware's grasp-state estimator on what the gripper's "
        "own sensors read (joint hall encoders at the design's resolution, noise and rate; motor current; spool "
        "angle), and score it against the simulator's contacts and outcomes: agreement, the outcome confusion "
        "matrix, per-link contact precision and recall, detection delay, width error. --sweep re-reads the "
        "same trials with other encoders (bits, noise, rate).")
    add_design_options(p)
    p.add_argument("--objects", default="all", metavar="LIST",
                   help="comma-separated library objects (default: all; `studio objects list`)")
    p.add_argument("--seeds", type=int, default=1, metavar="N", help="seeds 0..N-1 per object (default 1)")
    p.add_argument("--trial", choices=("lift", "close"), default="lift", help="trial to simulate (default lift)")
    p.add_argument("--mechanism", choices=MECHANISMS, default=None, help="tendon network (default: the design's)")
    p.add_argument("--engine", choices=ENGINES, default="pybullet", help="physics engine (default pybullet)")
    p.add_argument("--sweep", action="store_true", help="also sweep the encoder's bits, noise and rate")
    p.add_argument("--plot", default=None, metavar="FILE.png",
                   help="with --sweep: also draw the sweep (agreement, precision, recall, delay, width) as a PNG")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: one per CPU; 0 or 1: in-process)")
    add_json_option(p)
    p.set_defaults(handler=_sensing)


def _sensing(args: argparse.Namespace) -> int:
    from studio.batch import resolve_objects
    from studio.detection import run_trials, score_trial, summarise, sweep_sensors
    from studio.engine import make_runner

    if args.seeds < 1:
        raise UsageError(f"--seeds {args.seeds} is not allowed; allowed: 1 or more")
    if args.plot is not None and not args.sweep:
        raise UsageError("--plot draws the sensor sweep; allowed: with --sweep")
    if args.plot is not None and not args.plot.lower().endswith(".png"):
        raise UsageError(f"--plot {args.plot!r} is not allowed; allowed: a file name ending in .png")
    design = design_from_args(args)
    objects = resolve_objects([o.strip() for o in args.objects.split(",") if o.strip()])
    from objects.library import get_object

    for name in objects:
        get_object(name)  # an unknown name fails here, before any simulation
    with make_runner(args.workers) as runner:
        trajs, errors = run_trials(design, objects, range(args.seeds), runner, trial=args.trial,
                                   mechanism=args.mechanism, engine=args.engine)
        report = summarise([score_trial(t) for t in trajs])
        sweep = sweep_sensors(trajs, runner) if args.sweep else None
    data: dict[str, Any] = {"trial": args.trial, "engine": args.engine, "mechanism": args.mechanism or design.mechanism,
                            "objects": objects, "seeds": args.seeds, "errors": errors} | report.to_dict()
    if sweep is not None:
        data["sweep"] = sweep
        if args.plot is not None:
            _write_plot(args.plot, sweep, design, data)
    emit(args, data, _human(data))
    return 0


def _write_plot(path: str, sweep: list[dict[str, Any]], design: Any, data: dict[str, Any]) -> None:
    from studio.sensing_plot import FIELD_TITLES, sweep_png

    title = (f"{data['trial']} trials ({data['mechanism']}, {data['engine']}), {data['num_trials']} run; "
             f"the estimator rebuilt for each encoder, one field at a time")
    png = sweep_png(sweep, {name: getattr(design, name) for name in FIELD_TITLES}, title)
    try:
        with open(path, "wb") as fh:
            fh.write(png)
    except OSError as exc:
        raise UsageError(f"--plot {path!r} cannot be written ({exc.strerror}); allowed: a writable file") from exc
    data["plot"] = path


def _pct(v: float | None) -> str:
    return "  -  " if v is None else f"{100 * v:5.1f}"


def _mm(v: float | None, unit: str = "") -> str:
    return "-" if v is None else f"{v:.1f}{unit}"


def _human(d: dict[str, Any]) -> str:
    lines = [f"{d['trial']} trials ({d['mechanism']}, {d['engine']}), {d['num_trials']} run, {d['num_scored']} scored: "
             f"estimator agrees with the simulator in {100 * d['agreement_ratio']:.1f} % "
             f"(held or not: {100 * d['held_agreement_ratio']:.1f} %)"]
    lines.append("confusion (rows: simulator as estimator class, columns: estimator)")
    classes = list(d["confusion"])
    lines.append("  " + " " * 9 + "".join(f"{c:>9s}" for c in classes))
    lines += ["  " + f"{r:9s}" + "".join(f"{d['confusion'][r][c]:9d}" for c in classes) for r in classes]
    lines.append("contacts at the end of closing (precision / recall %, over every tick in brackets):")
    for name, s in d["links"].items():
        lines.append(f"  {name:18s} {_pct(s['precision'])} / {_pct(s['recall'])}   "
                     f"({_pct(s['sample_precision'])} / {_pct(s['sample_recall'])})   true contacts "
                     f"{s['true_contacts']}")
    dl, w = d["delay_ms"], d["width_error_mm"]
    lines.append(f"detection delay: median {_mm(dl['median'], ' ms')}, p90 {_mm(dl['p90'], ' ms')}, max "
                 f"{_mm(dl['max'], ' ms')}; width error: mean |e| {_mm(w['mean_abs'], ' mm')}, max "
                 f"{_mm(w['max_abs'], ' mm')} (mean {_mm(w['mean'], ' mm')}, n {int(w['n'])})")
    for dis in d["disagreements"]:
        lines.append(f"  disagrees: {dis['object']} seed {dis['seed']}: simulator {dis['simulator']}, estimator "
                     f"{dis['estimator']} ({dis['reason']})")
    for e in d["errors"]:
        lines.append(f"  not run: {e}")
    if "sweep" in d:
        lines.append("sensor sweep (one field at a time; agreement %, contact precision / recall %, delay, width):")
        for r in d["sweep"]:
            lines.append(f"  {r['field']:24s} {r['value']:>7g}  {_pct(r['agreement_ratio'])}  "
                         f"{_pct(r['contact_precision'])} / {_pct(r['contact_recall'])}  "
                         f"{_mm(r['delay_median_ms'], ' ms'):>7s}  {_mm(r['width_error_mean_abs_mm'], ' mm')}")
    if "plot" in d:
        lines.append(f"sweep plot written to {d['plot']}")
    return "\n".join(lines)
