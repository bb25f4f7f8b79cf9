"""An export written as one set: every file staged in a temporary folder, moved into place, and a
manifest (the design's hash and every file's SHA-256) written last, so a reader can tell a whole set
from a mixed or unfinished one.

What a failure leaves:

* while the files are written (full disk, read-only folder, a kill): the previous set untouched,
  its manifest still true; the staging folder is removed, or, after a kill, by the next export;
* while the files are moved into place (renames in one folder, no data written): no manifest, so
  `verify_export` refuses the folder until an export completes.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from studio.design import GripperDesign, design_to_text
from studio.errors import StudioError, quote
from studio.files import make_temp_dir, quote_path, remove_stale_temporaries, write_atomic

#: The manifest's file name in the export folder.
MANIFEST_NAME = "export_manifest.json"
MANIFEST_VERSION = 1


class ExportError(StudioError):
    """An export folder cannot be written, or holds no complete set (names the path and the reason)."""


def design_hash(design: GripperDesign) -> str:
    """SHA-256 of the design's canonical TOML text: two exports of one design share it."""
    return hashlib.sha256(design_to_text(design, "toml").encode("utf-8")).hexdigest()


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _check_targets(out: Path, names: Sequence[str]) -> None:
    """Refuse before writing anything when a file stands where a folder must go, or the reverse."""
    if out.exists() and not out.is_dir():
        raise ExportError(f"cannot export into {quote_path(out)}: it is a file, not a folder")
    for rel in names:
        target = out / rel
        if target.is_dir():
            raise ExportError(f"cannot write {quote_path(target)}: a folder of that name is in the way")
        for parent in target.relative_to(out).parents:
            folder = out / parent
            if folder != out and folder.exists() and not folder.is_dir():
                raise ExportError(f"cannot write into {quote_path(folder)}: it is a file, not a folder")


def clean_export_folder(out: Path) -> list[Path]:
    """Remove what killed exports left in `out` (staging folders, temporaries); returns them."""
    removed = remove_stale_temporaries(out)
    for sub in ("stl", "urdf", "urdf/meshes"):
        removed += remove_stale_temporaries(out / sub)
    return removed


def write_export_set(out: Path, files: Mapping[str, bytes], design: GripperDesign, formats: Sequence[str],
                     resolution: str) -> Path:
    """Write `files` (relative path -> bytes) under `out` as one set; returns the manifest's path.

    Raises:
        ExportError: a file or folder stands in the way, or the files cannot be written (full disk):
            the previous set and its manifest are left as they were.
        OSError: `out` cannot be created or written at all.
    """
    names = sorted(files)
    _check_targets(out, [*names, MANIFEST_NAME])
    out.mkdir(parents=True, exist_ok=True)
    clean_export_folder(out)
    staging = make_temp_dir(out / "export")
    try:
        try:
            for rel in names:
                path = staging / rel
                path.parent.mkdir(parents=True, exist_ok=True)
                with open(path, "wb") as fh:
                    fh.write(files[rel])
                    fh.flush()
                    os.fsync(fh.fileno())
        except OSError as exc:
            raise ExportError(f"cannot write the export into {quote_path(out)}: {exc.strerror or exc}; "
                              "the folder's previous export is unchanged") from None
        (out / MANIFEST_NAME).unlink(missing_ok=True)  # from here until the end the set is unfinished
        for rel in names:
            (out / rel).parent.mkdir(parents=True, exist_ok=True)
            os.replace(staging / rel, out / rel)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    manifest = {
        "version": MANIFEST_VERSION, "design_sha256": design_hash(design), "formats": list(formats),
        "resolution": resolution,
        "files": {rel: {"sha256": _sha256(files[rel]), "bytes": len(files[rel])} for rel in names},
    }
    return write_atomic(out / MANIFEST_NAME, json.dumps(manifest, indent=2) + "\n")


def verify_export(out_dir: str | os.PathLike[str], design: GripperDesign | None = None) -> dict[str, Any]:
    """Check that `out_dir` holds one whole export set (of `design`, when given); returns the manifest.

    Raises:
        ExportError: no manifest (an unfinished or pre-manifest export), a file missing or changed,
            or the set of another design; names the file.
    """
    out = Path(out_dir)
    path = out / MANIFEST_NAME
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ExportError(f"{quote_path(out)} holds no complete export: {MANIFEST_NAME} is missing "
                          "(the export did not finish); export again") from None
    except (OSError, ValueError) as exc:
        raise ExportError(f"cannot read {quote_path(path)}: {quote(str(exc), 120)}") from None
    if not isinstance(manifest, dict) or manifest.get("version") != MANIFEST_VERSION:
        raise ExportError(f"{quote_path(path)} is not an export manifest of version {MANIFEST_VERSION}")
    if design is not None and manifest.get("design_sha256") != design_hash(design):
        raise ExportError(f"{quote_path(out)} holds the export of another design; export this one again")
    for rel, entry in manifest.get("files", {}).items():
        try:
            data = (out / rel).read_bytes()
        except OSError:
            raise ExportError(f"{quote_path(out / rel)} of the export is missing; export again") from None
        if _sha256(data) != entry.get("sha256"):
            raise ExportError(f"{quote_path(out / rel)} does not match the export manifest (changed or from "
                              "another export); export again")
    return manifest
