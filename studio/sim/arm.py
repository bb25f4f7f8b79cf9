"""Visual meshes of the pick-and-place stand-in arm (the xArm6 URDF shipped in pybullet_data).

Read from the URDF's <visual> elements by yourdfpy (no physics): one mesh per link, in that link's URDF frame,
in metres, keyed by the body name the Trajectory records for the link ("arm_link_base", "arm_link1" …).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pybullet_data
import trimesh
import yourdfpy

from studio.sim.pick_place import ARM_BODY_PREFIX, ARM_URDF


def _resolve(filename: str, urdf_dir: Path, data_root: Path) -> Path:
    if filename.startswith("package://"):
        rel = filename[len("package://"):]
        for base in (urdf_dir, data_root):
            if (base / rel).is_file():
                return base / rel
        raise FileNotFoundError(filename)
    return urdf_dir / filename


def _geometry(geom: yourdfpy.Geometry, urdf_dir: Path, data_root: Path) -> trimesh.Trimesh | None:
    if geom.mesh is not None:
        mesh = trimesh.load(_resolve(geom.mesh.filename, urdf_dir, data_root), force="mesh")
        assert isinstance(mesh, trimesh.Trimesh)
        if geom.mesh.scale is not None:
            scale = np.broadcast_to(np.asarray(geom.mesh.scale, dtype=float), (3,))
            if not np.allclose(scale, 1.0):
                mesh.apply_transform(np.diag([*scale, 1.0]))
        return mesh
    if geom.box is not None:
        return trimesh.creation.box(extents=np.asarray(geom.box.size, dtype=float))
    if geom.cylinder is not None:
        return trimesh.creation.cylinder(radius=float(geom.cylinder.radius), height=float(geom.cylinder.length))
    if geom.sphere is not None:
        return trimesh.creation.icosphere(subdivisions=2, radius=float(geom.sphere.radius))
    return None


@functools.lru_cache(maxsize=1)
def _arm_visual_meshes() -> tuple[tuple[str, trimesh.Trimesh], ...]:
    data_root = Path(pybullet_data.getDataPath())
    urdf = data_root / ARM_URDF
    robot = yourdfpy.URDF.load(str(urdf), build_scene_graph=False, build_collision_scene_graph=False,
                               load_meshes=False, load_collision_meshes=False)
    out: list[tuple[str, trimesh.Trimesh]] = []
    for link in robot.robot.links:
        parts: list[trimesh.Trimesh] = []
        for visual in link.visuals:
            mesh = _geometry(visual.geometry, urdf.parent, data_root) if visual.geometry is not None else None
            if mesh is not None and len(mesh.faces):
                if visual.origin is not None:
                    mesh.apply_transform(np.asarray(visual.origin, dtype=float))
                parts.append(mesh)
        if parts:
            whole = parts[0] if len(parts) == 1 else trimesh.util.concatenate(parts)
            assert isinstance(whole, trimesh.Trimesh)
            out.append((ARM_BODY_PREFIX + link.name, whole))
    return tuple(out)


def arm_visual_meshes() -> dict[str, trimesh.Trimesh]:
    """Trajectory body name ("arm_link1", …) -> the link's visual mesh in its URDF link frame [m].

    The URDF is read once (cached); each call returns fresh copies the caller may modify.
    """
    return {name: mesh.copy() for name, mesh in _arm_visual_meshes()}
