"""User mesh import (STL, OBJ, PLY, GLB) into a HouseholdObject: units to mm, validation, repair, mass.

The file's +z is taken as up; the object is moved so it rests on its lowest points with the origin
at the centre of that support patch (see `objects.household.support_centre`).

Unit rule for `units="auto"`, on the largest extent L in file units:
    L < 1        -> metres      (a 0.2-unit bottle is 200 mm)
    1 <= L < 5   -> centimetres (as mm it would be too small to grasp, as m too big)
    L >= 5       -> millimetres (what CAD tools and slicers write)
Inches are never inferred: pass units="in".

Every failure is an ObjectError whose one-line message names the file; an unexpected exception
inside the import becomes an ObjectError too, so import never crashes its caller.
"""

from __future__ import annotations

import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from objects.glb import GlbHeaderError, census
from objects.household import LIGHT_MASS_G, HouseholdObject, support_centre
from studio.errors import ObjectError

FORMATS: tuple[str, ...] = ("stl", "obj", "ply", "glb")
UNITS_TO_MM: dict[str, float] = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4}
#: Allowed largest extent after unit conversion: smaller is not graspable, larger not a household object.
MIN_SIZE_MM = 5.0
MAX_SIZE_MM = 500.0
#: Density used when neither mass_g nor density_g_per_cm3 is given: ABS/polystyrene, solid.
DEFAULT_DENSITY_G_PER_CM3 = 1.05
DEFAULT_FRICTION_RATIO = 0.5
#: GLB limits besides the triangle count, checked on the file's header before anything is built:
#: nodes in the scene graph, and the bytes all accessors decode to (a loader decodes every one).
MAX_GLB_NODES = 10_000
MAX_GLB_DECODED_BYTES = 64_000_000
#: A mesh whose volume is below this share of its bounding box is treated as flat (zero volume).
MIN_FILL_RATIO = 1e-6


@dataclass(frozen=True)
class ImportResult:
    """The imported object and what the importer did on the way (repairs, unit inference, mass)."""

    object: HouseholdObject
    messages: list[str] = field(default_factory=list)


def infer_units(largest_extent: float) -> str:
    """The unit the auto rule assigns to a largest extent in file units (see the module docstring)."""
    if largest_extent < 1.0:
        return "m"
    if largest_extent < 5.0:
        return "cm"
    return "mm"


def import_mesh(
    source: str | Path | bytes,
    *,
    filename: str | None = None,
    name: str | None = None,
    units: str = "auto",
    mass_g: float | None = None,
    density_g_per_cm3: float | None = None,
    max_triangles: int = 200_000,
    friction_ratio: float = DEFAULT_FRICTION_RATIO,
) -> ImportResult:
    """Import a user mesh as a HouseholdObject in mm, resting on its base.

    Args:
        source: a path, or the file's bytes (then pass `filename` for the format and messages).
        filename: name used for the format (by extension) and in every message.
        name: the object's name; default: the file's stem.
        units: "mm", "cm", "m", "in" or "auto" (the module docstring states the rule).
        mass_g: the object's mass; excludes `density_g_per_cm3`.
        density_g_per_cm3: density of a solid object; default DEFAULT_DENSITY_G_PER_CM3.
        max_triangles: refuse meshes with more triangles than this.
        friction_ratio: Coulomb coefficient against the fingertip.

    Returns:
        ImportResult with the object and the list of repairs and inferences made.

    Raises:
        ObjectError: one line naming the file: empty or unreadable file, unknown format, an open
            or non-manifold mesh that could not be repaired, absurd size, too many triangles, zero
            volume, or bad arguments.
    """
    label = filename or (str(source) if isinstance(source, str | Path) else "<bytes>")
    try:
        return _import(source, label, filename, name, units, mass_g, density_g_per_cm3, max_triangles,
                       friction_ratio)
    except ObjectError:
        raise
    except Exception as exc:  # import never crashes its caller
        raise ObjectError(f"{label}: could not import: {type(exc).__name__}: {exc}") from exc


def _import(source: str | Path | bytes, label: str, filename: str | None, name: str | None, units: str,
            mass_g: float | None, density: float | None, max_triangles: int,
            friction_ratio: float) -> ImportResult:
    _check_arguments(label, units, mass_g, density, max_triangles)
    data, fmt = _read(source, label, filename)
    messages: list[str] = []
    mesh = _parse(data, fmt, label, max_triangles)
    if len(mesh.faces) > max_triangles:
        raise _too_many(label, len(mesh.faces), max_triangles)
    if len(mesh.faces) == 0:
        raise ObjectError(f"{label}: the file holds no triangles")
    if not np.all(np.isfinite(mesh.vertices)):
        raise ObjectError(f"{label}: vertex coordinates are not all finite numbers")
    with np.errstate(invalid="ignore", divide="ignore"):  # a flat mesh has no centre of mass
        mesh = _repair(mesh, label, fmt, messages)
        mesh = _to_mm(mesh, label, units, messages)
        volume = float(mesh.volume)
    box = float(np.prod(mesh.extents))
    if not volume > MIN_FILL_RATIO * box:
        raise ObjectError(f"{label}: zero volume ({volume:.3g} mm³ in a {_dims(mesh.extents)} box): "
                          "a flat or inside-out surface is not a solid")
    mesh.apply_translation(-support_centre(np.asarray(mesh.vertices)))
    messages.append("placed on its lowest points (the file's +z is up), origin at the support centre")
    if mass_g is None:
        rho = DEFAULT_DENSITY_G_PER_CM3 if density is None else density
        mass_g = volume * 1e-3 * rho
        why = "the default" if density is None else "the given"
        messages.append(f"mass {mass_g:.1f} g from {why} density {rho:g} g/cm³ over {volume / 1e3:.1f} cm³")
    obj_name = object_name(name if name is not None else Path(label).stem, label)
    tags = ["imported"] + (["light"] if mass_g <= LIGHT_MASS_G else [])
    if mesh.volume < 0.95 * mesh.convex_hull.volume:
        tags.append("concave")
    obj = HouseholdObject(
        name=obj_name, description=f"imported from {Path(label).name}", source=f"user mesh {Path(label).name}",
        mass_g=float(mass_g), friction_ratio=friction_ratio, tags=tuple(tags), mesh=mesh,
    )
    return ImportResult(obj, messages)


def _check_arguments(label: str, units: str, mass_g: float | None, density: float | None,
                     max_triangles: int) -> None:
    if units != "auto" and units not in UNITS_TO_MM:
        raise ObjectError(f"{label}: units={units!r} is not allowed; choose one of: auto, "
                          f"{', '.join(UNITS_TO_MM)}")
    if mass_g is not None and density is not None:
        raise ObjectError(f"{label}: give mass_g or density_g_per_cm3, not both")
    if mass_g is not None and not (isinstance(mass_g, int | float) and math.isfinite(mass_g) and mass_g > 0):
        raise ObjectError(f"{label}: mass_g={mass_g!r} must be a positive number of grams")
    if density is not None and not (isinstance(density, int | float) and math.isfinite(density)
                                    and 0.001 <= density <= 25.0):
        raise ObjectError(f"{label}: density_g_per_cm3={density!r} is out of range; allowed: 0.001 to 25")
    if not (isinstance(max_triangles, int) and max_triangles > 0):
        raise ObjectError(f"{label}: max_triangles={max_triangles!r} must be a positive whole number")


def _read(source: str | Path | bytes, label: str, filename: str | None) -> tuple[bytes, str]:
    if isinstance(source, bytes | bytearray | memoryview):
        data = bytes(source)
        fmt = _format_of(filename, label) if filename else _sniff(data, label)
    else:
        path = Path(source)
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise ObjectError(f"{label}: no such file") from None
        except OSError as exc:
            raise ObjectError(f"{label}: cannot be read: {exc.strerror or exc}") from None
        fmt = _format_of(filename or path.name, label)
    if not data:
        raise ObjectError(f"{label}: the file is empty")
    return data, fmt


def _format_of(filename: str, label: str) -> str:
    ext = Path(filename).suffix.lower().lstrip(".")
    if ext not in FORMATS:
        raise ObjectError(f"{label}: unknown format {ext or '(no extension)'!r}; allowed: "
                          f"{', '.join('.' + f for f in FORMATS)}")
    return ext


def _sniff(data: bytes, label: str) -> str:
    if data[:4] == b"glTF":
        return "glb"
    if data[:3] == b"ply":
        return "ply"
    if len(data) >= 84 and 84 + 50 * int.from_bytes(data[80:84], "little") == len(data):
        return "stl"
    head = data[:4096].decode("ascii", errors="replace")
    if head.lstrip().startswith("solid"):
        return "stl"
    if re.search(r"^\s*v\s+[-+.\d]", head, flags=re.MULTILINE):
        return "obj"
    raise ObjectError(f"{label}: unknown format (pass filename with one of "
                      f"{', '.join('.' + f for f in FORMATS)})")


def _too_many(label: str, count: int, limit: int) -> ObjectError:
    return ObjectError(f"{label}: {count} triangles is more than the limit of {limit}; "
                       "simplify the mesh or raise max_triangles")


def _parse(data: bytes, fmt: str, label: str, max_triangles: int) -> trimesh.Trimesh:
    if fmt == "stl" and data.lstrip()[:5].lower() != b"solid":
        # binary STL: the header's triangle count must match the size, else it is truncated
        if len(data) < 84:
            raise ObjectError(f"{label}: truncated binary STL ({len(data)} bytes, the header alone is 84)")
        count = int.from_bytes(data[80:84], "little")
        if count > max_triangles and len(data) >= 84 + 50 * count:
            raise _too_many(label, count, max_triangles)  # before parsing a huge file
        if len(data) < 84 + 50 * count:
            raise ObjectError(f"{label}: truncated binary STL: the header announces {count} triangles "
                              f"({84 + 50 * count} bytes) but the file has {len(data)} bytes")
    if fmt == "glb":
        _check_glb(data, label, max_triangles)
    try:
        loaded = trimesh.load(io.BytesIO(data), file_type=fmt, force="mesh", process=False)
    except Exception as exc:
        raise ObjectError(f"{label}: unreadable {fmt.upper()} file: {type(exc).__name__}: {exc}") from None
    if not isinstance(loaded, trimesh.Trimesh):
        raise ObjectError(f"{label}: the {fmt.upper()} file holds no triangle mesh")
    return loaded


def _check_glb(data: bytes, label: str, max_triangles: int) -> None:
    """Refuse a GLB whose header declares more than the limits, before trimesh expands its scene."""
    try:
        found = census(data)
    except GlbHeaderError as exc:
        raise ObjectError(f"{label}: unreadable GLB file: {exc}") from None
    limits = (("triangles", found.triangles, max_triangles), ("vertices", found.vertices, 3 * max_triangles),
              ("nodes", found.nodes, MAX_GLB_NODES), ("bytes decoded", found.decoded_bytes, MAX_GLB_DECODED_BYTES),
              ("bytes of buffers (the file's size)", found.buffer_bytes, len(data)))
    over = [f"{count} {what} is more than the limit of {limit}" for what, count, limit in limits if count > limit]
    if over:
        raise ObjectError(f"{label}: {'; '.join(over)} (counted from the GLB's header before loading: it declares "
                          f"{found.describe()}); simplify the mesh or flatten its instancing")


def _repair(mesh: trimesh.Trimesh, label: str, fmt: str, messages: list[str]) -> trimesh.Trimesh:
    mesh = trimesh.Trimesh(vertices=np.asarray(mesh.vertices, dtype=float), faces=np.asarray(mesh.faces),
                           process=False)
    n_vertices, n_faces = len(mesh.vertices), len(mesh.faces)
    mesh.merge_vertices()
    if len(mesh.vertices) < n_vertices and fmt != "stl":  # STL never shares vertices: not a repair
        messages.append(f"merged {n_vertices - len(mesh.vertices)} duplicate vertices")
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    if len(mesh.faces) < n_faces:
        messages.append(f"removed {n_faces - len(mesh.faces)} degenerate or duplicate triangles")
    mesh.remove_unreferenced_vertices()
    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
        if mesh.is_winding_consistent:
            messages.append("made the triangle winding consistent")
    if not mesh.is_watertight:
        filled = _fill_flat_holes(mesh)
        if filled:
            mesh = filled[0]
            messages.append(f"filled {filled[1]} flat hole(s) bounded by {filled[2]} open edges")
    if not mesh.is_watertight:
        raise ObjectError(f"{label}: open or non-manifold mesh that could not be repaired "
                          f"({_open_edges(mesh)} edges not shared by exactly two triangles after merging "
                          "vertices and filling flat holes); close it in a mesh editor")
    if not mesh.is_winding_consistent:
        raise ObjectError(f"{label}: triangle orientations are inconsistent and could not be fixed")
    if mesh.volume < 0:
        mesh.invert()
        messages.append("turned the mesh right side out (its normals pointed inward)")
    bodies = mesh.body_count
    if bodies > 1:
        messages.append(f"the mesh has {bodies} separate bodies; they are kept as one object")
    return mesh


def _fill_flat_holes(mesh: trimesh.Trimesh,
                     flatness_ratio: float = 0.02) -> tuple[trimesh.Trimesh, int, int] | None:
    """Close each hole whose boundary is a flat loop, star-shaped about its centroid (a missing face).

    The fill is a fan from the loop's centroid, wound against the boundary so it joins the
    surface's orientation. Returns (mesh, holes, edges), or None when any hole is not like that
    (non-manifold edges, a branching or a warped boundary): such a mesh is not guessed at.
    """
    directed = np.asarray(mesh.edges)
    undirected = np.sort(directed, axis=1)
    _, inverse, counts = np.unique(undirected, axis=0, return_inverse=True, return_counts=True)
    per_edge = counts[inverse.reshape(-1)]
    if np.any(per_edge > 2):
        return None
    boundary = directed[per_edge == 1]
    following: dict[int, int] = {}
    for a, b in boundary:
        if int(a) in following:
            return None  # two open edges leave one vertex: the boundary branches
        following[int(a)] = int(b)
    vertices = np.asarray(mesh.vertices)
    new_vertices: list[np.ndarray] = []
    new_faces: list[tuple[int, int, int]] = []
    seen: set[int] = set()
    holes = 0
    for start in following:
        if start in seen:
            continue
        loop = [start]
        seen.add(start)
        while following.get(loop[-1]) not in (None, start):
            loop.append(following[loop[-1]])
            if loop[-1] in seen:
                return None
            seen.add(loop[-1])
        if following.get(loop[-1]) != start or len(loop) < 3:
            return None
        pts = vertices[loop]
        centre = pts.mean(axis=0)
        _, sv, vt = np.linalg.svd(pts - centre)
        size = float(np.ptp(pts, axis=0).max())
        if sv[-1] / math.sqrt(len(loop)) > flatness_ratio * size:
            return None
        normal = vt[2]
        c_index = len(vertices) + len(new_vertices)
        new_vertices.append(centre)
        signs = []
        for a, b in zip(loop, loop[1:] + loop[:1], strict=True):
            new_faces.append((b, a, c_index))
            signs.append(float(np.cross(vertices[a] - centre, vertices[b] - centre) @ normal))
        if not (all(x > 0 for x in signs) or all(x < 0 for x in signs)):
            return None  # not star-shaped about its centroid: a fan would fold over
        holes += 1
    if not holes:
        return None
    repaired = trimesh.Trimesh(vertices=np.vstack([vertices, new_vertices]),
                               faces=np.vstack([mesh.faces, new_faces]), process=False)
    return repaired, holes, len(boundary)


def _open_edges(mesh: trimesh.Trimesh) -> int:
    edges = np.sort(mesh.edges, axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return int(np.sum(counts != 2))


def _to_mm(mesh: trimesh.Trimesh, label: str, units: str, messages: list[str]) -> trimesh.Trimesh:
    largest = float(mesh.extents.max())
    if units == "auto":
        units = infer_units(largest)
        messages.append(f"units inferred as {units!r} from the largest extent {largest:g} "
                        "(rule: < 1 -> m, 1 to 5 -> cm, >= 5 -> mm); pass units= to override")
    scale = UNITS_TO_MM[units]
    if scale != 1.0:
        mesh.apply_scale(scale)
    size = largest * scale
    if not (MIN_SIZE_MM <= size <= MAX_SIZE_MM):
        raise ObjectError(f"{label}: largest extent {size:g} mm (as {units}) is outside the allowed "
                          f"{MIN_SIZE_MM:g} to {MAX_SIZE_MM:g} mm; pass the right units= if the file is not in {units}")
    return mesh


def _dims(extents: np.ndarray) -> str:
    return " x ".join(f"{v:.3g}" for v in extents) + " mm"


def object_name(raw: str, label: str = "object") -> str:
    """The registry name an imported object gets from a name or file stem: lower_snake_case."""
    clean = re.sub(r"[^a-z0-9_]+", "_", raw.strip().lower()).strip("_")[:64]
    if not clean:
        raise ObjectError(f"{label}: name {raw!r} has no letters or digits; pass name=")
    return clean
