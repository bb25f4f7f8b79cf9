"""A sweep's results on disk: one record per design (written atomically), its files, and the table.

Under the output folder: `sweep.json` (the manifest), `designs/<design_id>.json` and
`designs/<design_id>/…` per design, and `results.csv` / `results.json` rebuilt from the records.
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path

from studio.batch.sweep import Sweep
from studio.files import make_temp_dir, write_atomic
from studio.jsonable import json_default

#: Result-file layout version; a file of another version is recomputed, never misread.
RESULT_VERSION = 1

Row = dict[str, object]


def sweep_manifest(sweep: Sweep) -> dict[str, object]:
    return {
        "source": sweep.source, "combine": sweep.combine, "fixed": dict(sweep.fixed),
        "fields": {a.name: {"source": a.source, "values": list(a.values)} for a in sweep.axes},
        "outputs": sweep.outputs.to_dict(), "outputs_key": sweep.outputs.key,
        "num_designs": sweep.num_points(),
    }


def _record_path(designs_dir: Path, did: str) -> Path:
    return designs_dir / f"{did}.json"


def finished(designs_dir: Path, did: str, key: str) -> bool:
    """A record of this design exists for these outputs, with all its files."""
    path = _record_path(designs_dir, did)
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    if record.get("version") != RESULT_VERSION or record.get("outputs_key") != key:
        return False
    return all((designs_dir / did / name).is_file() for name in record.get("files", []))


def write_record(designs_dir: Path, did: str, key: str, point: Mapping[str, object], fields: Mapping[str, object],
                 outputs: Mapping[str, object], error: str | None, seconds: float,
                 files: Sequence[str] = ()) -> None:
    record = {
        "version": RESULT_VERSION, "design_id": did, "outputs_key": key, "swept": dict(point),
        "design": dict(fields), "outputs": dict(outputs), "error": error, "seconds": seconds,
        "files": list(files),
    }
    write_atomic(_record_path(designs_dir, did), json.dumps(record, indent=2, default=json_default) + "\n")


def write_files(designs_dir: Path, did: str, files: Mapping[str, bytes]) -> None:
    """Put a design's exported files in place whole: write a side directory, then rename it."""
    if not files:
        return
    final = designs_dir / did
    staging = make_temp_dir(final)
    try:
        for name, data in files.items():
            target = staging / name
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        if final.exists():
            shutil.rmtree(final)
        os.replace(staging, final)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def table_rows(points: Sequence[Mapping[str, object]], ids: Sequence[str], designs_dir: Path) -> list[Row]:
    """One row per sweep point from the designs' records, in sweep order."""
    rows = []
    for index, (point, did) in enumerate(zip(points, ids, strict=True)):
        record = json.loads(_record_path(designs_dir, did).read_text(encoding="utf-8"))
        row: Row = {"index": index, "design_id": did, "status": "error" if record["error"] else "ok"}
        row.update(point)
        row.update(record["outputs"])
        row["error"] = record["error"] or ""
        row["seconds"] = round(float(record["seconds"]), 4)
        rows.append(row)
    return rows


def write_table(out: Path, rows: Sequence[Mapping[str, object]], sweep: Sweep) -> tuple[Path, Path]:
    """results.csv and results.json: the swept fields first, then every output, the error and the time."""
    columns: list[str] = ["index", "design_id", "status", *(a.name for a in sweep.axes)]
    for row in rows:
        for name in row:
            if name not in columns and name not in ("error", "seconds"):
                columns.append(name)
    columns += ["error", "seconds"]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, restval="", lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _csv_value(v) for k, v in row.items()})
    csv_path = write_atomic(out / "results.csv", buf.getvalue())
    json_path = write_atomic(out / "results.json", json.dumps(
        {"sweep": sweep_manifest(sweep), "columns": columns, "rows": list(rows)}, indent=2,
        default=json_default) + "\n")
    return csv_path, json_path


def _csv_value(value: object) -> object:
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    return value
