"""`studio export`: write STL per part, the 3MF plate, the URDF package and/or the zip bundle (atomically)."""

from __future__ import annotations

import argparse
from typing import Any

from cad.check import check_parts
from cad.export import FORMATS, check_formats, export_all
from cad.primitive import RESOLUTIONS
from studio.cli import add_design_options, add_json_option, design_from_args, emit, output_path
from studio.files import prepare_output_dir


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="write printable parts (STL, 3MF), the URDF or MJCF package or a zip bundle",
                       description="Build every printed part of the design and write the chosen formats under "
                       "--out. Each file is written atomically; prints per-part mass, volume and bounding box.")
    add_design_options(p)
    p.add_argument("--out", type=output_path, required=True, metavar="DIR",
                   help="output directory (created if missing)")
    p.add_argument("--format", default=",".join(FORMATS), metavar="LIST",
                   help=f"comma-separated formats from {','.join(FORMATS)} (default: all)")
    p.add_argument("--resolution", default="print", choices=RESOLUTIONS, help="mesh resolution (default: print)")
    add_json_option(p)
    p.set_defaults(handler=_export)


def _export(args: argparse.Namespace) -> int:
    design = design_from_args(args)
    formats = check_formats(args.format.split(","))
    prepare_output_dir(args.out, "--out folder")  # before the parts are built
    written = export_all(design, args.out, formats, args.resolution)
    checks = check_parts(design, args.resolution)
    parts: dict[str, Any] = {
        n: {"mass_g": c.mass_g, "volume_mm3": c.volume_mm3, "bounds_mm": c.bounds_mm, "size_mm": c.size_mm,
            "genus": c.genus, "watertight": c.watertight, "stl_watertight": c.stl_watertight,
            "fits_bed": c.fits_bed}
        for n, c in checks.items()
    }
    data = {"out": str(args.out), "formats": list(formats), "resolution": args.resolution,
            "files": [{"path": str(w.path), "kind": w.kind, "bytes": w.size_bytes} for w in written],
            "parts": parts}
    lines = [f"wrote {len(written)} files under {args.out}:"]
    lines += [f"  {w.path}  ({w.kind}, {w.size_bytes} bytes)" for w in written if not w.kind.endswith("-mesh")]
    for kind in ("urdf", "mjcf"):
        meshes = [w for w in written if w.kind == f"{kind}-mesh"]
        if meshes:
            lines.append(f"  + {len(meshes)} {kind.upper()} meshes under {meshes[0].path.parent}")
    lines.append("parts (print frame):")
    for n, c in checks.items():
        size = " x ".join(f"{s:.1f}" for s in c.size_mm)
        lines.append(f"  {n:9s} mass {c.mass_g:7.2f} g  volume {c.volume_mm3:10.1f} mm³  box {size} mm"
                     + ("" if c.ok else "  (check failed)"))
    emit(args, data, "\n".join(lines))
    return 0
