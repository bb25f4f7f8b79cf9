"""Primitive collision shapes for the gripper's links: an oriented box fitted to each convex CAD piece.

An experiment beside the CAD hulls, for pybullet's speed: `primitive_urdf(path)` writes a copy of
a gripper URDF package's `gripper.urdf` whose every `<collision>` mesh (a convex piece,
`cad.urdf.convex_pieces`) is replaced by its minimum-volume oriented bounding box (trimesh), in
the same link frame. `tests/bench/bench_collision.py` runs the same trials with both and prints
the speed and whether the verdicts hold; docs/simulation.md has the figures and why this is not a
trial option.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

PRIMITIVE_FILE = "gripper_primitive.urdf"


def _floats(text: str | None, n: int = 3) -> np.ndarray:
    return np.array([float(v) for v in text.split()]) if text else np.zeros(n)


def _origin_T(col: ET.Element) -> np.ndarray:
    origin = col.find("origin")
    T = np.eye(4)
    if origin is not None:
        T[:3, :3] = Rotation.from_euler("xyz", _floats(origin.get("rpy"))).as_matrix()
        T[:3, 3] = _floats(origin.get("xyz"))
    return T


def box_for(mesh: trimesh.Trimesh, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """(4x4 pose of the box in the mesh frame, with the translation scaled; its full extents scaled)."""
    obb = mesh.bounding_box_oriented
    T = np.array(obb.primitive.transform, dtype=float)
    T[:3, 3] *= scale
    return T, np.asarray(obb.primitive.extents, dtype=float) * scale


def primitive_urdf(urdf: Path) -> Path:
    """Write `gripper_primitive.urdf` beside `urdf` (boxes instead of the convex collision meshes); its path."""
    urdf = Path(urdf)
    out = urdf.with_name(PRIMITIVE_FILE)
    if out.is_file() and out.stat().st_mtime >= urdf.stat().st_mtime:
        return out
    tree = ET.parse(urdf)
    for col in tree.getroot().iter("collision"):
        geom = col.find("geometry")
        mesh_el = geom.find("mesh") if geom is not None else None
        if geom is None or mesh_el is None:
            continue
        scale = float(_floats(mesh_el.get("scale"), 1)[0]) if mesh_el.get("scale") else 1.0
        mesh = trimesh.load_mesh(urdf.parent / mesh_el.get("filename", ""))
        T_box, extents = box_for(mesh, scale)
        T = _origin_T(col) @ T_box
        with warnings.catch_warnings():  # a box turned by 90° about y: the angles are still a valid rotation
            warnings.simplefilter("ignore", UserWarning)
            rpy = Rotation.from_matrix(T[:3, :3]).as_euler("xyz")
        for el in list(col):
            col.remove(el)
        ET.SubElement(col, "origin", xyz=" ".join(f"{v:.9g}" for v in T[:3, 3]),
                      rpy=" ".join(f"{v:.9g}" for v in rpy))
        g = ET.SubElement(col, "geometry")
        ET.SubElement(g, "box", size=" ".join(f"{v:.9g}" for v in extents))
    tree.write(out, xml_declaration=True, encoding="unicode")
    return out
