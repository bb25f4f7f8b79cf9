"""Exports as bytes (for downloads) and as atomically written files: STL per part, a 3MF plate,
the URDF package, and a zip bundle with the BOM and the design file. Meshes in mm."""

from __future__ import annotations

import io
import zipfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from cad.bom import bill_of_materials, bom_csv, bom_markdown
from cad.check import PART_COUNTS, check_parts, format_checks, stl_bytes
from cad.mjcf import mjcf_package_files
from cad.part import PART_NAMES, build_part, build_parts
from cad.primitive import rot_z, translation
from cad.urdf import urdf_package_files
from studio.design import GripperDesign, design_to_text, write_atomic
from studio.errors import GeometryError

FORMATS: tuple[str, ...] = ("stl", "3mf", "urdf", "mjcf", "zip")
PLATE_GAP_MM = 6.0


@dataclass(frozen=True)
class WrittenFile:
    path: Path
    kind: str  # "stl", "3mf", "urdf", "urdf-mesh", "mjcf", "mjcf-mesh", "zip"
    size_bytes: int
    part: str | None = None


def check_formats(formats: Iterable[str]) -> tuple[str, ...]:
    out = tuple(dict.fromkeys(f.strip().lower() for f in formats if f.strip()))
    bad = [f for f in out if f not in FORMATS]
    if bad or not out:
        raise GeometryError(f"export format {', '.join(bad) or '(none)'} is not allowed; choose from: "
                            f"{', '.join(FORMATS)}")
    return out


def export_stl_bytes(design: GripperDesign, part: str, resolution: str = "print") -> bytes:
    """Binary STL of one part in its print frame (mm)."""
    if part not in PART_NAMES:
        raise GeometryError(f"unknown part {part!r}; parts: {', '.join(PART_NAMES)}")
    return stl_bytes(build_part(design, part, resolution).mesh)


def plate_layout(design: GripperDesign, resolution: str = "print") -> list[tuple[str, np.ndarray]]:
    """(part, bed_T_print) for every printed part of one gripper, in rows on the bed (mm)."""
    parts = build_parts(design, resolution)
    items = [(name, parts[name]) for name in PART_NAMES for _ in range(PART_COUNTS[name])]
    items.sort(key=lambda it: -max(it[1].mesh.extents[:2]))
    placed = []
    x = y = row_h = 0.0
    for name, part in items:
        lo, hi = part.mesh.bounds
        ext = hi - lo
        turn = ext[1] > ext[0]  # long side along x
        w, h = (ext[1], ext[0]) if turn else (ext[0], ext[1])
        if x > 0 and x + w > design.bed_x_mm:
            x, y, row_h = 0.0, y + row_h + PLATE_GAP_MM, 0.0
        centre = -(lo + hi) / 2
        pose = translation(x + w / 2, y + h / 2, -lo[2]) @ (rot_z(np.pi / 2) if turn else np.eye(4)) @ translation(
            centre[0], centre[1], 0.0)
        placed.append((name, pose))
        x += w + PLATE_GAP_MM
        row_h = max(row_h, h)
    return placed


def export_3mf_bytes(design: GripperDesign, resolution: str = "print") -> bytes:
    """One 3MF plate (unit millimetre) with every printed part of one gripper laid out in rows."""
    parts = build_parts(design, resolution)
    scene = trimesh.Scene()
    counts: dict[str, int] = {}
    for name, pose in plate_layout(design, resolution):
        counts[name] = counts.get(name, 0) + 1
        scene.add_geometry(parts[name].mesh, geom_name=name, node_name=f"{name}_{counts[name]}", transform=pose)
    return bytes(scene.export(file_type="3mf"))


def export_urdf_files(design: GripperDesign, resolution: str = "draft") -> dict[str, bytes]:
    """The URDF package as relative path -> bytes (gripper.urdf, meshes/*.stl)."""
    return urdf_package_files(design, resolution)


def export_mjcf_files(design: GripperDesign, resolution: str = "draft") -> dict[str, bytes]:
    """The MJCF (MuJoCo) package as relative path -> bytes (gripper.xml, meshes/*.stl)."""
    return mjcf_package_files(design, resolution)


def export_zip_bytes(design: GripperDesign, resolution: str = "print") -> bytes:
    """Everything in one zip: STLs, the 3MF plate, the URDF and MJCF packages, the BOM (CSV,
    Markdown), the print checks and the design file (TOML)."""
    buf = io.BytesIO()
    items = bill_of_materials(design)
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for name in PART_NAMES:
            z.writestr(f"stl/{name}.stl", export_stl_bytes(design, name, resolution))
        z.writestr("gripper_plate.3mf", export_3mf_bytes(design, resolution))
        for rel, data in export_urdf_files(design, resolution).items():
            z.writestr(f"urdf/{rel}", data)
        for rel, data in export_mjcf_files(design, resolution).items():
            z.writestr(f"mjcf/{rel}", data)
        z.writestr("bom.csv", bom_csv(items))
        z.writestr("bom.md", bom_markdown(items))
        z.writestr("print_checks.txt", format_checks(check_parts(design, resolution)) + "\n")
        z.writestr("design.toml", design_to_text(design, "toml"))
    return buf.getvalue()


def export_all(design: GripperDesign, out_dir: str | Path, formats: Iterable[str] = FORMATS,
               resolution: str = "print") -> list[WrittenFile]:
    """Write the chosen formats under `out_dir`. Every file is produced in memory first and then
    written atomically, so a failed export leaves no half-written file."""
    fmts = check_formats(formats)
    out = Path(out_dir)
    pending: list[tuple[Path, bytes, str, str | None]] = []
    if "stl" in fmts:
        for name in PART_NAMES:
            pending.append((out / "stl" / f"{name}.stl", export_stl_bytes(design, name, resolution), "stl", name))
    if "3mf" in fmts:
        pending.append((out / "gripper_plate.3mf", export_3mf_bytes(design, resolution), "3mf", None))
    if "urdf" in fmts:
        for rel, data in export_urdf_files(design, resolution).items():
            kind = "urdf" if rel.endswith(".urdf") else "urdf-mesh"
            pending.append((out / "urdf" / rel, data, kind, None))
    if "mjcf" in fmts:
        for rel, data in export_mjcf_files(design, resolution).items():
            kind = "mjcf" if rel.endswith(".xml") else "mjcf-mesh"
            pending.append((out / "mjcf" / rel, data, kind, None))
    if "zip" in fmts:
        pending.append((out / "gripper_bundle.zip", export_zip_bytes(design, resolution), "zip", None))
    return [WrittenFile(write_atomic(path, data), kind, len(data), part) for path, data, kind, part in pending]


def write_stl(design: GripperDesign, part: str, path: str | Path, resolution: str = "print") -> WrittenFile:
    """One part's binary STL, written atomically."""
    data = export_stl_bytes(design, part, resolution)
    return WrittenFile(write_atomic(path, data), "stl", len(data), part)


def write_3mf(design: GripperDesign, path: str | Path, resolution: str = "print") -> WrittenFile:
    """The 3MF plate, written atomically."""
    data = export_3mf_bytes(design, resolution)
    return WrittenFile(write_atomic(path, data), "3mf", len(data))


def write_zip(design: GripperDesign, path: str | Path, resolution: str = "print") -> WrittenFile:
    """The zip bundle, written atomically."""
    data = export_zip_bytes(design, resolution)
    return WrittenFile(write_atomic(path, data), "zip", len(data))
