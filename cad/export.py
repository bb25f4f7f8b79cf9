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
from cad.check import PART_COUNTS, check_parts, footprint, format_checks, stl_bytes
from cad.export_set import ExportError, write_export_set
from cad.mjcf import mjcf_package_files
from cad.part import PART_NAMES, build_part, build_parts
from cad.primitive import rot_z, translation
from cad.urdf import urdf_package_files
from studio.design import GripperDesign, design_to_text
from studio.errors import GeometryError
from studio.files import write_atomic
from studio.firmware import firmware_files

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


def plate_layouts(design: GripperDesign, resolution: str = "print") -> list[list[tuple[str, np.ndarray]]]:
    """Every printed part of one gripper packed onto as many beds as it takes: one list of
    (part, bed_T_print) per plate, in mm.

    Each part is turned about z so that its smallest footprint rectangle is axis-aligned with its long
    side along x, then laid in shelves (rows) across the bed; a row that would run past the bed's y
    starts a new plate.

    Raises:
        GeometryError: a part's footprint or height does not fit the bed in any orientation (names the
            part, its size and the bed's).
    """
    parts = build_parts(design, resolution)
    flat = {name: _flat_pose(name, parts[name].mesh, design) for name in PART_NAMES}
    turned = [(name, flat[name]) for name in PART_NAMES for _ in range(PART_COUNTS[name])]
    turned.sort(key=lambda it: -it[1][1][0])
    plates: list[list[tuple[str, np.ndarray]]] = [[]]
    x = y = row_h = 0.0
    for name, (pose, (w, h)) in turned:
        if x > 0 and x + w > design.bed_x_mm:
            x, y, row_h = 0.0, y + row_h + PLATE_GAP_MM, 0.0
        if y > 0 and y + h > design.bed_y_mm:
            plates.append([])
            x = y = row_h = 0.0
        plates[-1].append((name, translation(x + w / 2, y + h / 2, 0.0) @ pose))
        x += w + PLATE_GAP_MM
        row_h = max(row_h, h)
    return plates


def _flat_pose(name: str, mesh: trimesh.Trimesh, design: GripperDesign) -> tuple[np.ndarray, tuple[float, float]]:
    """The part's pose centred on the origin, on the bed (z from 0), its footprint axis-aligned with the
    long side along x; and that footprint (x, y) in mm."""
    _short, _long, angle = footprint(mesh)
    turn = rot_z(-np.radians(angle))
    pts = trimesh.transform_points(np.asarray(mesh.vertices), turn)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    ext = hi - lo
    if ext[1] > ext[0]:
        turn = rot_z(np.pi / 2) @ turn
        lo, hi = np.array([-hi[1], lo[0], lo[2]]), np.array([-lo[1], hi[0], hi[2]])
        ext = hi - lo
    w, h = float(ext[0]), float(ext[1])
    if w > design.bed_x_mm or h > design.bed_y_mm or ext[2] > design.bed_z_mm:
        fits_turned = h <= design.bed_x_mm and w <= design.bed_y_mm and ext[2] <= design.bed_z_mm
        if not fits_turned:
            raise GeometryError(
                f"part {name!r} ({w:.1f} x {h:.1f} x {ext[2]:.1f} mm) does not fit the bed "
                f"({design.bed_x_mm:g} x {design.bed_y_mm:g} x {design.bed_z_mm:g} mm, fields bed_x_mm, "
                f"bed_y_mm, bed_z_mm) in any orientation on its print face")
        turn = rot_z(np.pi / 2) @ turn
        lo, hi = np.array([-hi[1], lo[0], lo[2]]), np.array([-lo[1], hi[0], hi[2]])
        w, h = h, w
    centre = -(lo + hi) / 2
    return translation(centre[0], centre[1], -lo[2]) @ turn, (w, h)


def plate_file_names(count: int) -> list[str]:
    """File names of the plates: one plate is gripper_plate.3mf, several are gripper_plate_1.3mf, ..."""
    return ["gripper_plate.3mf"] if count == 1 else [f"gripper_plate_{i}.3mf" for i in range(1, count + 1)]


def export_3mf_plates(design: GripperDesign, resolution: str = "print") -> dict[str, bytes]:
    """One 3MF (unit millimetre) per bed-sized plate, every printed part of one gripper on them:
    file name -> bytes (see `plate_file_names`)."""
    parts = build_parts(design, resolution)
    plates = plate_layouts(design, resolution)
    out: dict[str, bytes] = {}
    for fname, plate in zip(plate_file_names(len(plates)), plates, strict=True):
        scene = trimesh.Scene()
        counts: dict[str, int] = {}
        for name, pose in plate:
            counts[name] = counts.get(name, 0) + 1
            scene.add_geometry(parts[name].mesh, geom_name=name, node_name=f"{name}_{counts[name]}", transform=pose)
        out[fname] = bytes(scene.export(file_type="3mf"))
    return out


def export_3mf_download(design: GripperDesign, resolution: str = "print") -> tuple[str, bytes]:
    """The plate(s) as one download: the 3MF itself, or a zip of the plates when the bed takes several."""
    plates = export_3mf_plates(design, resolution)
    if len(plates) == 1:
        return next(iter(plates.items()))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for fname, data in plates.items():
            z.writestr(fname, data)
    return "gripper_plates.zip", buf.getvalue()


def export_urdf_files(design: GripperDesign, resolution: str = "draft") -> dict[str, bytes]:
    """The URDF package as relative path -> bytes (gripper.urdf, meshes/*.stl)."""
    return urdf_package_files(design, resolution)


def export_mjcf_files(design: GripperDesign, resolution: str = "draft") -> dict[str, bytes]:
    """The MJCF (MuJoCo) package as relative path -> bytes (gripper.xml, meshes/*.stl)."""
    return mjcf_package_files(design, resolution)


def export_zip_bytes(design: GripperDesign, resolution: str = "print") -> bytes:
    """Everything in one zip: STLs, the 3MF plate, the URDF and MJCF packages, the BOM (CSV,
    Markdown), the print checks, the design file (TOML) and the grasp estimator's firmware
    parameters."""
    buf = io.BytesIO()
    items = bill_of_materials(design)
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for name in PART_NAMES:
            z.writestr(f"stl/{name}.stl", export_stl_bytes(design, name, resolution))
        for fname, data in export_3mf_plates(design, resolution).items():
            z.writestr(fname, data)
        for rel, data in export_urdf_files(design, resolution).items():
            z.writestr(f"urdf/{rel}", data)
        for rel, data in export_mjcf_files(design, resolution).items():
            z.writestr(f"mjcf/{rel}", data)
        z.writestr("bom.csv", bom_csv(items))
        z.writestr("bom.md", bom_markdown(items))
        z.writestr("print_checks.txt", format_checks(check_parts(design, resolution)) + "\n")
        z.writestr("design.toml", design_to_text(design, "toml"))
        for name, data in firmware_files(design).items():
            z.writestr(f"firmware/{name}", data)
    return buf.getvalue()


def export_all(design: GripperDesign, out_dir: str | Path, formats: Iterable[str] = FORMATS,
               resolution: str = "print") -> list[WrittenFile]:
    """Write the chosen formats under `out_dir` as one set (see `write_export_set`).

    Raises:
        ExportError: an empty `out_dir` (it would mean the current folder) or a path in the way.
        OSError: the folder cannot be written (read-only, full disk); the previous set is intact.
    """
    if not str(out_dir).strip():
        raise ExportError("export folder '' is not allowed; give a folder name")
    fmts = check_formats(formats)
    pending: list[tuple[str, bytes, str, str | None]] = []
    if "stl" in fmts:
        for name in PART_NAMES:
            pending.append((f"stl/{name}.stl", export_stl_bytes(design, name, resolution), "stl", name))
    if "3mf" in fmts:
        for fname, data in export_3mf_plates(design, resolution).items():
            pending.append((fname, data, "3mf", None))
    if "urdf" in fmts:
        for rel, data in export_urdf_files(design, resolution).items():
            kind = "urdf" if rel.endswith(".urdf") else "urdf-mesh"
            pending.append((f"urdf/{rel}", data, kind, None))
    if "mjcf" in fmts:
        for rel, data in export_mjcf_files(design, resolution).items():
            kind = "mjcf" if rel.endswith(".xml") else "mjcf-mesh"
            pending.append((f"mjcf/{rel}", data, kind, None))
    if "zip" in fmts:
        pending.append(("gripper_bundle.zip", export_zip_bytes(design, resolution), "zip", None))
    out = Path(out_dir)
    write_export_set(out, {rel: data for rel, data, _, _ in pending}, design, fmts, resolution)
    return [WrittenFile(out / rel, kind, len(data), part) for rel, data, kind, part in pending]


def write_stl(design: GripperDesign, part: str, path: str | Path, resolution: str = "print") -> WrittenFile:
    """One part's binary STL, written atomically."""
    data = export_stl_bytes(design, part, resolution)
    return WrittenFile(write_atomic(path, data), "stl", len(data), part)


def write_zip(design: GripperDesign, path: str | Path, resolution: str = "print") -> WrittenFile:
    """The zip bundle, written atomically."""
    data = export_zip_bytes(design, resolution)
    return WrittenFile(write_atomic(path, data), "zip", len(data))
