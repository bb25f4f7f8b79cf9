"""Visual meshes of the pick-and-place stand-in arm (the xArm6 URDF shipped in pybullet_data).

Read from the URDF's <visual> elements (no physics): one mesh per link, in that link's URDF frame,
in metres, keyed by the body name the Trajectory records for the link ("arm_link_base", "arm_link1" …).
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pybullet_data
import trimesh

from studio.sim.pick_place import ARM_BODY_PREFIX, ARM_URDF


def _floats(text: str | None, default: tuple[float, ...]) -> tuple[float, ...]:
    return tuple(float(v) for v in text.split()) if text else default


def _origin(visual: ET.Element) -> np.ndarray:
    o = visual.find("origin")
    xyz = _floats(o.get("xyz") if o is not None else None, (0.0, 0.0, 0.0))
    rpy = _floats(o.get("rpy") if o is not None else None, (0.0, 0.0, 0.0))
    T = trimesh.transformations.euler_matrix(rpy[0], rpy[1], rpy[2], "sxyz")  # URDF: Rz(yaw) Ry(pitch) Rx(roll)
    T[:3, 3] = xyz
    return np.asarray(T)


def _resolve(filename: str, urdf_dir: Path, data_root: Path) -> Path:
    if filename.startswith("package://"):
        rel = filename[len("package://"):]
        for base in (urdf_dir, data_root):
            if (base / rel).is_file():
                return base / rel
        raise FileNotFoundError(filename)
    return urdf_dir / filename


def _geometry(geom: ET.Element, urdf_dir: Path, data_root: Path) -> trimesh.Trimesh | None:
    if (m := geom.find("mesh")) is not None:
        mesh = trimesh.load(_resolve(m.get("filename", ""), urdf_dir, data_root), force="mesh")
        assert isinstance(mesh, trimesh.Trimesh)
        scale = _floats(m.get("scale"), (1.0, 1.0, 1.0))
        if scale != (1.0, 1.0, 1.0):
            mesh.apply_transform(np.diag([*scale, 1.0]))
        return mesh
    if (b := geom.find("box")) is not None:
        return trimesh.creation.box(extents=_floats(b.get("size"), (0.0, 0.0, 0.0)))
    if (c := geom.find("cylinder")) is not None:
        return trimesh.creation.cylinder(radius=float(c.get("radius", 0)), height=float(c.get("length", 0)))
    if (s := geom.find("sphere")) is not None:
        return trimesh.creation.icosphere(subdivisions=2, radius=float(s.get("radius", 0)))
    return None


@functools.lru_cache(maxsize=1)
def _arm_visual_meshes() -> tuple[tuple[str, trimesh.Trimesh], ...]:
    data_root = Path(pybullet_data.getDataPath())
    urdf = data_root / ARM_URDF
    out: list[tuple[str, trimesh.Trimesh]] = []
    for link in ET.parse(urdf).getroot().findall("link"):
        parts: list[trimesh.Trimesh] = []
        for visual in link.findall("visual"):
            geom = visual.find("geometry")
            mesh = _geometry(geom, urdf.parent, data_root) if geom is not None else None
            if mesh is not None and len(mesh.faces):
                mesh.apply_transform(_origin(visual))
                parts.append(mesh)
        if parts:
            whole = parts[0] if len(parts) == 1 else trimesh.util.concatenate(parts)
            assert isinstance(whole, trimesh.Trimesh)
            out.append((ARM_BODY_PREFIX + link.get("name", ""), whole))
    return tuple(out)


def arm_visual_meshes() -> dict[str, trimesh.Trimesh]:
    """Trajectory body name ("arm_link1", …) -> the link's visual mesh in its URDF link frame [m].

    The URDF is read once (cached); each call returns fresh copies the caller may modify.
    """
    return {name: mesh.copy() for name, mesh in _arm_visual_meshes()}
