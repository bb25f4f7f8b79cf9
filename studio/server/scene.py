"""The 3-D view of one tab: part meshes posed per instance, the object, replay bodies (mm -> m here)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import trimesh
import viser
import viser.transforms as vtf
from scipy.spatial.transform import Rotation

#: The view is in metres; the design, CAD and Session are in mm. The one conversion.
MM_TO_M = 1e-3

PART_COLORS: dict[str, tuple[int, int, int]] = {
    "palm": (120, 130, 145),
    "knuckle": (90, 150, 200),
    "proximal": (235, 140, 60),
    "distal": (245, 185, 70),
    "carriage": (120, 190, 120),
    "spool": (170, 120, 200),
    "arm": (150, 150, 155),  # the pick_place stand-in arm's links
}
OBJECT_COLOR = (80, 170, 190)
DEFAULT_COLOR = (180, 180, 180)


def pose_to_viser(T_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(wxyz, position in m) of a 4x4 transform in mm."""
    T = np.asarray(T_mm, dtype=float)
    wxyz = vtf.SO3.from_matrix(T[:3, :3]).wxyz
    return np.asarray(wxyz), T[:3, 3] * MM_TO_M


def poses_to_viser(T_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(wxyz (B, 4), positions in m (B, 3)) of B 4x4 transforms in mm, in one call (scipy's Rotation)."""
    T = np.asarray(T_mm, dtype=float).reshape(-1, 4, 4)
    return Rotation.from_matrix(T[:, :3, :3]).as_quat(scalar_first=True), T[:, :3, 3] * MM_TO_M


def part_color(part: str) -> tuple[int, int, int]:
    for key, color in PART_COLORS.items():
        if key in part:
            return color
    return DEFAULT_COLOR


class MeshGroup:
    """Mesh nodes under one scene root, one per instance, each showing a named mesh.

    Geometry updates assign `vertices`/`faces` in place when the shapes match and replace the node
    otherwise; pose updates set `position`/`wxyz`. Callers wrap a frame in the client's atomic().
    """

    def __init__(self, scene: viser.SceneApi, root: str) -> None:
        self.scene = scene
        self.root = root
        self.nodes: dict[str, viser.MeshHandle] = {}
        self._mesh_of: dict[str, int] = {}
        self._pose_of: dict[str, np.ndarray] = {}  # the last pose (4x4, mm) each node was given by set_poses
        self.mesh_updates = 0

    def set_meshes(self, meshes: Mapping[str, trimesh.Trimesh], instances: Mapping[str, str],
                   colors: Mapping[str, tuple[int, int, int]] | None = None) -> None:
        """Show `meshes[instances[name]]` at every instance node (mm in, m out)."""
        for name in list(self.nodes):
            if name not in instances:
                self.nodes.pop(name).remove()
                self._mesh_of.pop(name, None)
                self._pose_of.pop(name, None)
        cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for inst, part in instances.items():
            mesh = meshes[part]
            if self._mesh_of.get(inst) == id(mesh) and inst in self.nodes:
                continue
            if part not in cache:
                cache[part] = (np.asarray(mesh.vertices, dtype=np.float32) * np.float32(MM_TO_M),
                               np.asarray(mesh.faces, dtype=np.uint32))
            v, f = cache[part]
            node = self.nodes.get(inst)
            color = (colors or {}).get(inst) or part_color(part)
            if node is not None and node.vertices.shape == v.shape and node.faces.shape == f.shape:
                node.vertices = v
                node.faces = f
            else:
                kwargs: dict[str, Any] = {}
                if node is not None:
                    kwargs = {"wxyz": node.wxyz, "position": node.position, "visible": node.visible}
                    node.remove()
                self.nodes[inst] = self.scene.add_mesh_simple(
                    f"{self.root}/{inst}", v, f, color=color, flat_shading=True, **kwargs)
            self._mesh_of[inst] = id(mesh)
            self.mesh_updates += 1

    def set_poses(self, poses_mm: Mapping[str, np.ndarray]) -> None:
        """Pose the instances given; a node whose pose is the one it was last given is not touched, and
        one that only moved keeps its orientation (a length slider moves the links beyond it)."""
        moved: list[str] = []
        turned: list[str] = []
        for inst, T in poses_mm.items():
            last = self._pose_of.get(inst)
            if inst not in self.nodes or (last is not None and np.array_equal(last, T)):
                continue
            (moved if last is not None and np.array_equal(last[:3, :3], T[:3, :3]) else turned).append(inst)
        for inst in moved:
            self.nodes[inst].position = np.asarray(poses_mm[inst], dtype=float)[:3, 3] * MM_TO_M
        if turned:
            wxyz, pos = poses_to_viser(np.stack([poses_mm[inst] for inst in turned]))
            for inst, q, p in zip(turned, wxyz, pos, strict=True):
                node = self.nodes[inst]
                node.wxyz = q
                node.position = p
        for inst in moved + turned:
            self._pose_of[inst] = np.array(poses_mm[inst], dtype=float)

    def set_poses_wxyz(self, names: list[str], positions_mm: np.ndarray, wxyz: np.ndarray) -> None:
        """Poses given as positions (B, 3) in mm and orientations (B, 4), one row per name."""
        for name, p, q in zip(names, positions_mm, wxyz, strict=True):
            node = self.nodes.get(name)
            if node is not None:
                node.wxyz = q
                node.position = p * MM_TO_M
                self._pose_of.pop(name, None)

    def set_visible(self, visible: bool) -> None:
        for node in self.nodes.values():
            node.visible = visible

    def set_opacity(self, opacity: float) -> None:
        for node in self.nodes.values():
            node.opacity = opacity

    def clear(self) -> None:
        for node in self.nodes.values():
            node.remove()
        self.nodes.clear()
        self._mesh_of.clear()
        self._pose_of.clear()


class StudioView:
    """A tab's 3-D view: the gripper posed for the preview and the object on the table, in the
    simulation's world frame (z up, table z = 0), and a replay group for trajectories."""

    def __init__(self, scene: viser.SceneApi) -> None:
        self.scene = scene
        self.gripper_frame = scene.add_frame("/gripper", show_axes=False)
        self.gripper = MeshGroup(scene, "/gripper")
        self.replay = MeshGroup(scene, "/replay")
        self.object_node: viser.MeshHandle | None = None
        self._object_mesh: trimesh.Trimesh | None = None  # the mesh object_node shows (held: no id reuse)
        self.design_visible = True
        self._grasp_nodes: list[Any] = []
        self._poses_shown: tuple[bytes, bytes] | None = None  # the poses set_layout last showed

    def set_layout(self, world_T_gripper_mm: np.ndarray, object_mesh: trimesh.Trimesh | None,
                   world_T_object_mm: np.ndarray | None) -> None:
        """Pose the gripper's root frame and show (or hide) the object where a trial would start.

        A layout the view already shows is not sent again (a slider drag keeps the layout it started with).
        """
        if object_mesh is None or world_T_object_mm is None:
            object_mesh, world_T_object_mm = None, None
        poses = (np.asarray(world_T_gripper_mm, dtype=float).tobytes(),
                 b"" if world_T_object_mm is None else np.asarray(world_T_object_mm, dtype=float).tobytes())
        if poses == self._poses_shown and object_mesh is self._object_mesh:
            return
        self._poses_shown = poses
        wxyz, pos = pose_to_viser(world_T_gripper_mm)
        self.gripper_frame.wxyz = wxyz
        self.gripper_frame.position = pos
        if object_mesh is None or world_T_object_mm is None:
            if self.object_node is not None:
                self.object_node.remove()
                self.object_node, self._object_mesh = None, None
            return
        wxyz, pos = pose_to_viser(world_T_object_mm)
        if self._object_mesh is not object_mesh or self.object_node is None:
            if self.object_node is not None:
                self.object_node.remove()
            self.object_node = self.scene.add_mesh_simple(
                "/object", np.asarray(object_mesh.vertices, dtype=np.float32) * np.float32(MM_TO_M),
                np.asarray(object_mesh.faces, dtype=np.uint32), color=OBJECT_COLOR, flat_shading=False,
                opacity=0.85, wxyz=wxyz, position=pos)
            self._object_mesh = object_mesh
        else:
            self.object_node.wxyz = wxyz
            self.object_node.position = pos

    def show_design(self, visible: bool) -> None:
        """Design mode (preview gripper and object) or replay mode."""
        if visible == self.design_visible:
            return
        self.design_visible = visible
        self.gripper_frame.visible = visible
        self.gripper.set_visible(visible)
        if self.object_node is not None:
            self.object_node.visible = visible
        self.replay.set_visible(not visible)

    def show_grasp(self, world_T_gripper_mm: np.ndarray, poses_mm: Mapping[str, np.ndarray],
                   object_mesh: trimesh.Trimesh, contacts_mm: np.ndarray, normals: np.ndarray) -> None:
        """A planned grasp: the object at the origin, the gripper on it, contacts and their normals."""
        self.show_design(True)
        self.set_layout(world_T_gripper_mm, object_mesh, np.eye(4))
        self.gripper.set_poses(poses_mm)
        pts = np.asarray(contacts_mm, dtype=np.float32).reshape(-1, 3) * np.float32(MM_TO_M)
        # force arrows: 25 mm long, ending at the contact on the object's surface
        tips = pts - np.asarray(normals, dtype=np.float32).reshape(-1, 3) * np.float32(0.025)
        self.clear_grasp()
        self.gripper.set_opacity(0.45)  # the contacts sit on the links' faces: see them through the links
        if len(pts):
            self._grasp_nodes = [
                self.scene.add_point_cloud("/grasp/contacts", pts, colors=(220, 30, 60), point_size=0.006,
                                           point_shape="circle"),
                self.scene.add_line_segments("/grasp/normals", np.stack([pts, tips], axis=1),
                                             colors=(220, 30, 60), thickness=0.0015),
            ]

    def clear_grasp(self) -> None:
        if self._grasp_nodes:
            self.gripper.set_opacity(1.0)
        for node in self._grasp_nodes:
            node.remove()
        self._grasp_nodes = []
