"""`studio report --out DIR`: one self-contained HTML page and report.md, a row per claim of the paper."""

from __future__ import annotations

import argparse

from studio.cli import add_json_option, emit, output_path
from studio.files import prepare_output_dir
from studio.study.report import summary_text
from studio.study.report_inputs import build_report


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report", help="the paper's claims beside ours, with verdicts and figures, as one HTML page and report.md",
        description="For every numeric claim of the paper a row: the paper's value, ours with its spread, the "
        "verdict computed by an explicit rule, and the figure. Parts not given by --study/--anneal/--sensitivity "
        "are computed into DIR/runs/ (resumable). See docs/report.md.")
    p.add_argument("--out", type=output_path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--quick", action="store_true",
                   help="the small study, annealing and sensitivity (a few minutes on two workers)")
    p.add_argument("--study", default=None, metavar="DIR", help="a finished Fig. 13 study folder (studio study fig13)")
    p.add_argument("--anneal", default=None, metavar="DIR", help="a folder of annealing seeds (studio study anneal)")
    p.add_argument("--sensitivity", default=None, metavar="DIR", help="a finished sensitivity folder")
    p.add_argument("--static", default=None, metavar="DIR", help="also write the key figures (PNG) here")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (0 or 1: in this process; default: one per CPU)")
    add_json_option(p)
    p.set_defaults(handler=_report)


def _report(args: argparse.Namespace) -> int:
    out = prepare_output_dir(args.out, "--out folder")
    say = None if args.json else (lambda text: print(f"report: {text} …", flush=True))
    report = build_report(out, quick=args.quick, study_dir=args.study, anneal_dir=args.anneal,
                          sensitivity_dir=args.sensitivity, workers=args.workers, static_dir=args.static, say=say)
    data = {"rows": [{"claim": r.claim.id, "paper": r.claim.paper_value, "ours": r.ours, "verdict": r.verdict,
                      "why": r.why} for r in report.rows],
            "files": {k: str(v) for k, v in report.files.items()}, "seconds": report.seconds}
    emit(args, data, summary_text(report))
    return 0
