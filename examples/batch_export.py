"""Batch export of a sweep: printable STL parts and the derived figures of every design in a grid.

    python examples/batch_export.py --out sweep-export            # 2 x 2 link lengths, draft STL
    python examples/batch_export.py --out sweep-export --print    # print-resolution STL (slower)

A rerun into the same --out skips the designs already finished. The same sweep as a file:
`studio batch examples/sweep.toml --out DIR`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from studio import api


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--print", dest="resolution", action="store_const", const="print", default="draft",
                        help="export at print resolution (default: draft)")
    args = parser.parse_args(argv)

    sweep = api.parse_sweep({
        "sweep": {"combine": "grid"},
        "set": {"mechanism": "movable_pulley"},
        "fields": {"proximal_length_mm": [50.0, 58.4], "distal_length_mm": [36.0, 44.4]},
        "outputs": {"derived": True, "export": {"formats": ["stl"], "resolution": args.resolution}},
    })
    result = api.run_sweep(sweep, args.out, progress=lambda done, total: print(f"{done}/{total} designs"))
    print(f"{result.num_computed} computed, {result.num_skipped} skipped, {result.num_errors} refused")
    print(f"table: {result.csv_path}")
    for row in result.rows:
        print(f"  {row['design_id']}  proximal {row['proximal_length_mm']} mm, distal {row['distal_length_mm']} mm: "
              f"{row['derived.ejection.verdict']}, {row['export.files']} files ({row['export.bytes']} bytes) "
              f"in {args.out / 'designs' / row['design_id']}")
    return 0 if result.num_errors == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
