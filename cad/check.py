"""Printability checks per part: solid status, watertightness (also after an STL round trip), genus,
volume, bounding box, bed fit with rotation in the bed plane, and PLA mass (mm, g)."""

from __future__ import annotations

import io
import math
from dataclasses import dataclass

import manifold3d as m3d
import numpy as np
import trimesh
from shapely.geometry import MultiPoint

from cad.part import Part, build_parts
from studio.design import GripperDesign
from studio.errors import GeometryError


@dataclass(frozen=True)
class PartCheck:
    """The printability figures of one part (print frame, mm)."""

    name: str
    status: str
    watertight: bool
    stl_watertight: bool
    genus: int
    volume_mm3: float
    area_mm2: float
    bounds_mm: tuple[tuple[float, float, float], tuple[float, float, float]]
    size_mm: tuple[float, float, float]
    footprint_mm: tuple[float, float]  # the smallest rectangle around the part in the bed plane
    footprint_angle_deg: float  # turn the part by this about z to print it in that rectangle
    fits_bed: bool
    mass_g: float
    triangles: int

    @property
    def ok(self) -> bool:
        return self.status == "NoError" and self.watertight and self.stl_watertight and self.fits_bed


def pla_mass_g(volume_mm3: float, area_mm2: float, design: GripperDesign) -> float:
    """Printed mass: solid shells of `shell_thickness_mm` under the surface, `infill_ratio` inside."""
    shell = min(volume_mm3, area_mm2 * design.shell_thickness_mm)
    filled = shell + design.infill_ratio * (volume_mm3 - shell)
    return design.pla_density_g_per_cm3 * 1e-3 * filled


def stl_bytes(mesh: trimesh.Trimesh) -> bytes:
    """Binary STL of a mesh, in its own units (mm here)."""
    data = mesh.export(file_type="stl")
    if not isinstance(data, bytes):  # pragma: no cover - trimesh returns bytes for binary STL
        raise GeometryError("binary STL export did not return bytes")
    return data


def reload_stl(data: bytes) -> trimesh.Trimesh:
    loaded = trimesh.load(io.BytesIO(data), file_type="stl", force="mesh")
    if not isinstance(loaded, trimesh.Trimesh):  # pragma: no cover - an STL is always one mesh
        raise GeometryError("an STL file did not load as a single mesh")
    return loaded


def footprint(mesh: trimesh.Trimesh) -> tuple[float, float, float]:
    """(short side, long side, angle in degrees) of the minimum-area rectangle of the xy projection."""
    hull = MultiPoint([tuple(p) for p in np.asarray(mesh.vertices)[:, :2]]).convex_hull
    rect = hull.minimum_rotated_rectangle
    coords = np.asarray(rect.exterior.coords)[:4]
    edges = np.diff(np.vstack([coords, coords[:1]]), axis=0)
    lengths = np.linalg.norm(edges, axis=1)
    k = int(np.argmax(lengths[:2]))
    angle = math.degrees(math.atan2(edges[k, 1], edges[k, 0]))
    a, b = sorted(lengths[:2])
    ext = mesh.extents
    if max(ext[0], ext[1]) <= b + 1e-9 and min(ext[0], ext[1]) <= a + 1e-9:  # axis-aligned is as good
        return float(min(ext[0], ext[1])), float(max(ext[0], ext[1])), 0.0
    return float(a), float(b), float(angle)


def check_part(part: Part, design: GripperDesign) -> PartCheck:
    """Check one part; a solid with a bad manifold3d status is a GeometryError naming the part."""
    status = part.manifold.status()
    if status != m3d.Error.NoError:
        raise GeometryError(f"part {part.name!r} is not a valid solid: manifold3d status {status.name}")
    mesh = part.mesh
    reloaded = reload_stl(stl_bytes(mesh))
    lo, hi = np.asarray(mesh.bounds)
    size = hi - lo
    short, long_, angle = footprint(mesh)
    bed = sorted((design.bed_x_mm, design.bed_y_mm))
    fits = short <= bed[0] and long_ <= bed[1] and size[2] <= design.bed_z_mm
    area = float(part.manifold.surface_area())
    return PartCheck(
        name=part.name, status=status.name, watertight=bool(mesh.is_watertight),
        stl_watertight=bool(reloaded.is_watertight), genus=part.genus, volume_mm3=part.volume_mm3,
        area_mm2=area, bounds_mm=(tuple(map(float, lo)), tuple(map(float, hi))),  # type: ignore[arg-type]
        size_mm=tuple(map(float, size)),  # type: ignore[arg-type]
        footprint_mm=(short, long_), footprint_angle_deg=angle, fits_bed=bool(fits),
        mass_g=pla_mass_g(part.volume_mm3, area, design), triangles=len(mesh.faces),
    )


#: How many of each part one gripper needs.
PART_COUNTS: dict[str, int] = {"palm": 1, "knuckle": 2, "proximal": 2, "distal": 2, "carriage": 2, "spool": 2}


def check_parts(design: GripperDesign, resolution: str = "draft") -> dict[str, PartCheck]:
    """Every part's checks, in build order."""
    return {name: check_part(part, design) for name, part in build_parts(design, resolution).items()}


def total_printed_mass_g(checks: dict[str, PartCheck]) -> float:
    """Mass of all printed parts of one gripper (both fingers)."""
    return sum(PART_COUNTS[n] * c.mass_g for n, c in checks.items())


def format_checks(checks: dict[str, PartCheck]) -> str:
    """A table of the checks, one part per line."""
    lines = [f"{'part':9s} {'n':>2s} {'volume mm³':>11s} {'mass g':>7s} {'size mm':>20s} {'genus':>5s}  checks"]
    for n, c in checks.items():
        flags = "ok" if c.ok else ", ".join(
            k for k, v in (("status " + c.status, c.status == "NoError"), ("not watertight", c.watertight),
                           ("STL reload not watertight", c.stl_watertight), ("does not fit the bed", c.fits_bed))
            if not v)
        size = "x".join(f"{s:.1f}" for s in c.size_mm)
        lines.append(
            f"{n:9s} {PART_COUNTS[n]:>2d} {c.volume_mm3:11.1f} {c.mass_g:7.2f} {size:>20s} {c.genus:5d}  {flags}")
    lines.append(f"printed mass of one gripper: {total_printed_mass_g(checks):.1f} g")
    return "\n".join(lines)
