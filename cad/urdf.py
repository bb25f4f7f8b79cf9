"""URDF package of the gripper: links with PLA mass properties, joints, visual and convex collision meshes.

SI units in the URDF (m, kg, kg·m², N, N·m); meshes are binary STL in mm with scale 0.001.
Every link frame is aligned with the gripper frame at q = 0 and sits on its joint axis, so joint
axes read directly in gripper axes: +y for finger 0's revolute and spool joints, -y for finger 1's,
-z (towards the palm) for both carriages. Finger 1's meshes are finger 0's turned 180° about z.
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from cad import layout as geo
from cad.assembly import gripper_T_finger
from cad.check import pla_mass_g, stl_bytes
from cad.part import Part, build_parts
from cad.primitive import apply, box, to_trimesh
from studio.design import GripperDesign, write_atomic
from studio.files import user_dir
from studio.mechanism import MotorModel

ROBOT_NAME = "gripper_studio_gripper"
MM = 1e-3


@dataclass(frozen=True, eq=False)
class MassProperties:
    """Of one link, in its link frame (SI)."""

    mass_kg: float
    com_m: np.ndarray
    inertia_kg_m2: np.ndarray  # about the COM, link axes


def mass_properties(part: Part, design: GripperDesign) -> MassProperties:
    """PLA mass from shells and infill; inertia of the solid shape scaled to that mass."""
    mesh = part.link_mesh()
    volume = float(mesh.volume)
    mass_g = pla_mass_g(part.volume_mm3, float(part.manifold.surface_area()), design)
    mass_kg = mass_g * 1e-3
    inertia_mm5 = np.asarray(mesh.moment_inertia)  # density 1, about the centre of mass
    inertia = inertia_mm5 * (mass_kg / volume) * MM**2
    return MassProperties(mass_kg, np.asarray(mesh.center_mass) * MM, inertia)


def _regions(design: GripperDesign, name: str) -> list[tuple[float, float, float, float, float, float]]:
    """Boxes (link frame, mm) cutting a part into its natural sub-solids: tongue, body, fork cheeks."""
    j = geo.joint_layout(design)
    big = 1000.0
    if name in ("proximal", "knuckle"):
        joint_z = design.proximal_length_mm if name == "proximal" else design.knuckle_length_mm
        fork = joint_z - j.slot_depth
        out = [(-big, -big, fork, big, j.gap_y0, big), (-big, j.gap_y1, fork, big, big, big)]
        if name == "proximal":
            out += [(-big, -big, -big, big, big, j.body_start), (-big, -big, j.body_start, big, big, fork)]
        else:
            out += [(-big, -big, -big, big, big, fork)]
        return out
    if name == "distal":
        mid = 0.5 * (j.body_start + design.distal_length_mm)
        return [(-big, -big, -big, big, big, j.body_start), (-big, -big, j.body_start, big, big, mid),
                (-big, -big, mid, big, big, big)]
    return [(-big, -big, -big, big, big, big)]


def convex_pieces(part: Part, design: GripperDesign) -> list[trimesh.Trimesh]:
    """Convex hulls of the part's sub-solids in its link frame (mm): one `<collision>` each."""
    solid = apply(part.manifold, part.link_T_print)
    pieces = []
    for region in _regions(design, part.name):
        chunk = solid ^ box(*region)
        if chunk.is_empty() or chunk.volume() < 1.0:
            continue
        pieces.append(to_trimesh(chunk.hull()))
    return pieces


def _fmt(values: np.ndarray | tuple[float, ...] | list[float]) -> str:
    return " ".join(f"{(0.0 if abs(float(v)) < 1e-12 else float(v)):.9g}" for v in values)


def _origin(parent: ET.Element, xyz: np.ndarray | tuple[float, ...],
            rpy: tuple[float, float, float] = (0, 0, 0)) -> None:
    ET.SubElement(parent, "origin", xyz=_fmt(xyz), rpy=_fmt(rpy))


def _add_link(robot: ET.Element, link_name: str, part: str, mp: MassProperties, n_pieces: int, turned: bool) -> None:
    link = ET.SubElement(robot, "link", name=link_name)
    rz = np.diag([-1.0, -1.0, 1.0]) if turned else np.eye(3)
    rpy = (0.0, 0.0, math.pi) if turned else (0.0, 0.0, 0.0)
    inertial = ET.SubElement(link, "inertial")
    _origin(inertial, rz @ mp.com_m)
    ET.SubElement(inertial, "mass", value=f"{mp.mass_kg:.9g}")
    inertia = rz @ mp.inertia_kg_m2 @ rz.T
    ET.SubElement(inertial, "inertia", ixx=f"{inertia[0, 0]:.9g}", ixy=f"{inertia[0, 1]:.9g}",
                  ixz=f"{inertia[0, 2]:.9g}", iyy=f"{inertia[1, 1]:.9g}", iyz=f"{inertia[1, 2]:.9g}",
                  izz=f"{inertia[2, 2]:.9g}")
    visual = ET.SubElement(link, "visual", name=f"{link_name}_visual")
    _origin(visual, (0.0, 0.0, 0.0), rpy)
    geom = ET.SubElement(visual, "geometry")
    ET.SubElement(geom, "mesh", filename=f"meshes/{part}.stl", scale="0.001 0.001 0.001")
    material = ET.SubElement(visual, "material", name="pla")
    ET.SubElement(material, "color", rgba="0.85 0.85 0.8 1")
    for k in range(n_pieces):
        col = ET.SubElement(link, "collision", name=f"{link_name}_collision_{k}")
        _origin(col, (0.0, 0.0, 0.0), rpy)
        geom = ET.SubElement(col, "geometry")
        ET.SubElement(geom, "mesh", filename=f"meshes/{part}_convex_{k}.stl", scale="0.001 0.001 0.001")


def _add_joint(robot: ET.Element, name: str, kind: str, parent: str, child: str, xyz: np.ndarray,
               axis: tuple[float, float, float] | None = None, limit: dict[str, float] | None = None,
               damping: float | None = None) -> None:
    joint = ET.SubElement(robot, "joint", name=name, type=kind)
    _origin(joint, xyz)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    if axis is not None:
        ET.SubElement(joint, "axis", xyz=_fmt(axis))
    if limit is not None:
        ET.SubElement(joint, "limit", {k: f"{v:.9g}" for k, v in limit.items()})
    if damping is not None:
        ET.SubElement(joint, "dynamics", damping=f"{damping:.9g}", friction="0")


@dataclass(frozen=True, eq=False)
class LinkAssets:
    """What a robot description needs of every printed part: its mesh files, convex pieces, PLA mass."""

    files: dict[str, bytes]  # meshes/<part>.stl and meshes/<part>_convex_<k>.stl (link frame, mm)
    num_pieces: dict[str, int]  # part -> number of convex pieces
    props: dict[str, MassProperties]  # part -> mass properties (link frame, SI)


def link_assets(design: GripperDesign, resolution: str = "draft", *, visual: bool = True) -> LinkAssets:
    """The parts' link-frame meshes (if `visual`), their convex pieces and their PLA mass properties."""
    parts = build_parts(design, resolution)
    files: dict[str, bytes] = {}
    pieces: dict[str, int] = {}
    props: dict[str, MassProperties] = {}
    for name, part in parts.items():
        if visual:
            files[f"meshes/{name}.stl"] = stl_bytes(part.link_mesh())
        hulls = convex_pieces(part, design)
        for k, hull in enumerate(hulls):
            files[f"meshes/{name}_convex_{k}.stl"] = stl_bytes(hull)
        pieces[name] = len(hulls)
        props[name] = mass_properties(part, design)
    return LinkAssets(files, pieces, props)


def urdf_package_files(design: GripperDesign, resolution: str = "draft") -> dict[str, bytes]:
    """Every file of the URDF package (relative path -> bytes): gripper.urdf and meshes/*.stl."""
    assets = link_assets(design, resolution)
    files, pieces, props = dict(assets.files), assets.num_pieces, assets.props
    robot = ET.Element("robot", name=ROBOT_NAME)
    _add_link(robot, "palm", "palm", props["palm"], pieces["palm"], False)
    dr = geo.drive(design)
    motor = MotorModel.from_design(design)
    f_max = motor.max_force_n
    damping = design.joint_damping_nmms_per_rad * 1e-3
    for i in (0, 1):
        turned = i == 1
        sign = -1.0 if turned else 1.0
        pre = f"finger_{i}"
        for p in ("knuckle", "proximal", "distal", "carriage", "spool"):
            _add_link(robot, f"{pre}_{p}", p, props[p], pieces[p], turned)
        base = gripper_T_finger(design, i)
        _add_joint(robot, f"{pre}_knuckle_joint", "fixed", "palm", f"{pre}_knuckle", base[:3, 3] * MM)
        for joint, parent, offset, r in (
            ("proximal", f"{pre}_knuckle", design.knuckle_length_mm, design.proximal_pulley_radius_mm),
            ("distal", f"{pre}_proximal", design.proximal_length_mm, design.distal_pulley_radius_mm),
        ):
            limit_rad = math.radians(getattr(design, f"{joint}_joint_limit_deg"))
            open_rad = math.radians(getattr(design, f"{joint}_open_stop_deg"))
            _add_joint(robot, f"{pre}_{joint}_joint", "revolute", parent, f"{pre}_{joint}",
                       np.array([0.0, 0.0, offset * MM]), (0.0, sign, 0.0),
                       {"lower": open_rad, "upper": limit_rad, "effort": r * MM * f_max / 2, "velocity": 20.0}, damping)
        carriage_xyz = np.array([sign * dr.carriage_x, 0.0, dr.bearing_z_open]) * MM
        _add_joint(robot, f"{pre}_carriage_joint", "prismatic", f"{pre}_knuckle", f"{pre}_carriage", carriage_xyz,
                   (0.0, 0.0, -1.0), {"lower": 0.0, "upper": dr.travel_mm * MM, "effort": f_max, "velocity": 1.0})
        spool_xyz = (base @ np.array([*dr.spool_centre, 1.0]))[:3] * MM
        _add_joint(robot, f"{pre}_spool_joint", "continuous", "palm", f"{pre}_spool", spool_xyz, (0.0, sign, 0.0),
                   {"effort": f_max * dr.spool_r * MM, "velocity": 2 * math.pi * 20.0})
    ET.indent(robot)
    files["gripper.urdf"] = (b'<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="utf-8") + b"\n")
    return files


def write_urdf_package(design: GripperDesign, out_dir: str | Path, resolution: str = "draft") -> Path:
    """Write gripper.urdf and its meshes under `out_dir` (each file atomically); return the .urdf path."""
    out = Path(out_dir)
    files = urdf_package_files(design, resolution)
    for rel, data in files.items():
        write_atomic(out / rel, data)
    return out / "gripper.urdf"


#: Environment variable that overrides the cache folder (URDF packages the simulator loads).
CACHE_DIR_ENV = "GRIPPER_STUDIO_CACHE_DIR"
#: URDF packages the cache folder keeps; older ones beyond this are removed.
MAX_CACHED_PACKAGES = 32
#: A package used this recently is never removed (another process may be about to load it).
_KEEP_RECENT_S = 600.0


def cache_dir() -> Path:
    """$GRIPPER_STUDIO_CACHE_DIR, else $XDG_CACHE_HOME (or ~/.cache)/gripper-studio."""
    return user_dir(CACHE_DIR_ENV, "XDG_CACHE_HOME", ".cache")


def cached_urdf_package(design: GripperDesign, resolution: str = "draft", root: Path | None = None) -> Path:
    """The design's URDF package in the cache folder; returns the .urdf path.

    A package's folder is named by the hash of its files, so designs that differ only in fields the
    URDF does not read (the mechanism, the tendon routing model, sensors, ...) share one package, and
    a new package costs disk only when the geometry, masses or joint limits change. Each package is
    written into a temporary folder and renamed into place, so a reader (another process) never
    sees half a package. At most `MAX_CACHED_PACKAGES` are kept, oldest use first.
    """
    files = urdf_package_files(design, resolution)
    digest = hashlib.sha256()
    for rel in sorted(files):
        digest.update(rel.encode() + b"\0" + hashlib.sha256(files[rel]).digest())
    folder = (root or cache_dir()) / "urdf"
    target = folder / digest.hexdigest()[:20]
    if not (target / "gripper.urdf").is_file():
        folder.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".partial-", dir=folder))
        try:
            for rel, data in files.items():
                (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
                (tmp / rel).write_bytes(data)
            try:
                os.rename(tmp, target)
            except OSError:  # another process put the same package in place first
                if not (target / "gripper.urdf").is_file():
                    raise
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    os.utime(target)
    _prune(folder, keep=target)
    return target / "gripper.urdf"


def _prune(folder: Path, keep: Path) -> None:
    now = time.time()
    entries = []
    for p in folder.iterdir():
        try:
            entries.append((p.stat().st_mtime, p))
        except FileNotFoundError:
            continue
    entries.sort(reverse=True)
    for mtime, p in entries[MAX_CACHED_PACKAGES:]:
        if p != keep and now - mtime > _KEEP_RECENT_S:
            shutil.rmtree(p, ignore_errors=True)
