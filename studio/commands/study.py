"""`studio study fig13`: the fair test of the paper's Fig. 13 (see docs/study.md)."""

from __future__ import annotations

import argparse
from typing import Any

from studio.cli import UsageError, add_json_option, emit, output_path
from studio.commands.batch import add_runner_options
from studio.commands.progress import progress_bar
from studio.commands.study_extra import register_subcommands
from studio.study import NETWORKS, StudyConfig, run_study
from studio.study.config import ENGINES, parse_list
from studio.study.tables import summary_table


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("study", help="studies that test a claim of the paper with many trials",
                       description="Studies that test a claim of the paper with many trials.")
    studies = p.add_subparsers(dest="study", metavar="STUDY", required=True)
    f = studies.add_parser(
        "fig13", help="movable pulley vs one-by-one closing on light objects, from the side, palm gap swept",
        description="Every network on light objects and thin cylinders, from the side with the palm gap swept "
        "along the proximal link, at several masses and seeds: outcome rates with Wilson 95 % intervals, "
        "ejection maps and a conclusion computed from them. Resumes an interrupted run in the same --out.")
    f.add_argument("--quick", action="store_true", help="the quick grid (a couple of minutes on 2 workers)")
    f.add_argument("--out", type=output_path, metavar="DIR", default="study-fig13",
                   help="output folder (default: study-fig13); reused to resume")
    f.add_argument("--engine", choices=ENGINES, default=None, help="physics engine (default: mujoco)")
    f.add_argument("--gaps", type=int, metavar="N", default=None, help="palm gaps from 5 mm to the proximal's end")
    f.add_argument("--seeds", type=int, metavar="N", default=None, help="placement-jitter seeds per cell")
    f.add_argument("--masses-g", metavar="A,B,…", default=None, help="object masses in grams")
    f.add_argument("--networks", metavar="all|N,…", default=None, help=f"from {', '.join(NETWORKS)}")
    f.add_argument("--objects", metavar="NAME,…", default=None,
                   help="library objects and thin cylinders cylinder_<D>mm (default: the study's)")
    add_runner_options(f)
    add_json_option(f)
    f.set_defaults(handler=_fig13)
    register_subcommands(studies)


def config_from_args(args: argparse.Namespace) -> StudyConfig:
    """The study's config: --quick or the full grid, with the overrides given."""
    config = StudyConfig.quick() if args.quick else StudyConfig.full()
    changes: dict[str, Any] = {}
    if args.engine:
        changes["engine"] = args.engine
    if args.gaps is not None:
        changes["gaps"] = args.gaps
    if args.seeds is not None:
        changes["seeds"] = args.seeds
    if args.masses_g is not None:
        try:
            changes["masses_g"] = tuple(float(m) for m in parse_list(args.masses_g, "masses-g"))
        except ValueError:
            raise UsageError(f"--masses-g {args.masses_g!r}: give comma-separated numbers of grams") from None
    if args.networks is not None:
        changes["networks"] = parse_list(args.networks, "networks", NETWORKS)
    if args.objects is not None:
        names = parse_list(args.objects, "objects")
        changes["objects"] = tuple(n for n in names if not n.startswith("cylinder_"))
        try:
            changes["cylinders_mm"] = tuple(float(n[len("cylinder_"):].removesuffix("mm"))
                                            for n in names if n.startswith("cylinder_"))
        except ValueError:
            raise UsageError(f"--objects {args.objects!r}: a cylinder is named like cylinder_60mm") from None
    return config.replace(**changes)


def _fig13(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    with progress_bar(f"study fig13 ({config.engine})", enabled=not args.json) as update:
        result = run_study(config, args.out, workers=args.workers, scheduler=args.scheduler, progress=update)
    files = ["trials.jsonl", "trials.csv", "summary.csv", "summary.json", "map.csv", "conclusion.md",
             *(p.name for p in result.figures.values())]
    data = {"config": config.to_dict(), "out": str(args.out), "ran": result.ran, "trials": len(result.trials),
            "summary": result.summary, "conclusion": result.conclusion, "files": files}
    human = (f"{len(result.trials)} trials ({result.ran} run now, {len(result.trials) - result.ran} resumed) "
             f"in {args.out}\n\n{summary_table(result.summary)}\n\n{result.conclusion}\nwrote "
             + ", ".join(files))
    emit(args, data, human)
    return 0
