"""Replays: simulated trials as meshes and per-frame world poses for the 3-D view (mm)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from cad.assembly import INSTANCES
from cad.part import build_parts
from studio.design import GripperDesign
from studio.sim.arm import arm_visual_meshes
from studio.sim.trajectory import Trajectory


@dataclass(frozen=True, eq=False)
class Replay:
    """One or more simulated trials ready for the 3-D view: a mesh per body, world poses per frame.

    Attributes:
        t_s: (T,) frame times.
        keys: B body keys ("finger_0_proximal", or "coupled/finger_0_proximal" side by side).
        parts: key -> part name ("palm", "proximal", …, "object", "arm") for colouring.
        meshes: key -> mesh (mm) in the body's frame (URDF link frame, or the placed object's frame).
        positions_mm: (T, B, 3) world positions (trials side by side are shifted along world x).
        wxyz: (T, B, 4) world orientations.
        labels: (text, world position mm) per trial, e.g. the mechanism over each gripper.
        trajectories: the trials, in order.
        skipped: bodies that have no mesh here (the stand-in arm of pick_place has: "arm_link1", …).
    """

    t_s: np.ndarray
    keys: list[str]
    parts: dict[str, str]
    meshes: dict[str, trimesh.Trimesh]
    positions_mm: np.ndarray
    wxyz: np.ndarray
    labels: list[tuple[str, np.ndarray]]
    trajectories: list[Trajectory]
    skipped: tuple[str, ...] = ()

    def frame_at(self, t: float) -> int:
        """Index of the last frame at or before time t (clamped)."""
        return int(np.clip(np.searchsorted(self.t_s, t, side="right") - 1, 0, len(self.t_s) - 1))


@dataclass(frozen=True, eq=False)
class Run:
    """One trial placed in the replay: its label, design, object mesh and offset along world x (mm)."""

    label: str
    design: GripperDesign
    object_mesh: trimesh.Trimesh
    trajectory: Trajectory
    offset_mm: np.ndarray


def arm_meshes_mm() -> dict[str, trimesh.Trimesh]:
    """The pick_place arm's link meshes (Trajectory body name -> mesh in mm, URDF link frame)."""
    meshes = arm_visual_meshes()
    for mesh in meshes.values():
        mesh.apply_scale(1000.0)
    return meshes


class _Columns:
    """The replay's bodies as they are gathered, run by run."""

    def __init__(self, num_frames: int) -> None:
        self.num_frames = num_frames
        self.keys: list[str] = []
        self.parts: dict[str, str] = {}
        self.meshes: dict[str, trimesh.Trimesh] = {}
        self.positions: list[np.ndarray] = []
        self.rotations: list[np.ndarray] = []
        self.skipped: list[str] = []
        self.arm: dict[str, trimesh.Trimesh] | None = None  # loaded on the first arm body (pick_place)

    def body_mesh(self, body: str, run: Run, link_meshes: dict[str, trimesh.Trimesh]) -> tuple[trimesh.Trimesh,
                                                                                                 str] | None:
        if body == "object":
            return run.object_mesh, "object"
        if body in INSTANCES:
            return link_meshes[INSTANCES[body]], INSTANCES[body]
        if body.startswith("arm_"):
            if self.arm is None:
                self.arm = arm_meshes_mm()
            if body in self.arm:
                return self.arm[body], "arm"
        return None

    def add(self, key: str, mesh: trimesh.Trimesh, part: str, p: np.ndarray, q: np.ndarray) -> None:
        self.keys.append(key)
        self.parts[key] = part
        self.meshes[key] = mesh
        pad = self.num_frames - len(p)
        self.positions.append(np.concatenate([p, np.repeat(p[-1:], pad, axis=0)]) if pad else p)
        self.rotations.append(np.concatenate([q, np.repeat(q[-1:], pad, axis=0)]) if pad else q)


def build_replay(runs: list[Run]) -> Replay:
    """The replay of trials side by side (one run: no prefix, no labels); shorter runs hold their last frame."""
    cols = _Columns(max(len(r.trajectory.t_s) for r in runs))
    labels: list[tuple[str, np.ndarray]] = []
    t_s = max((r.trajectory.t_s for r in runs), key=len)
    for r in runs:
        tr = r.trajectory
        link_meshes = {name: part.link_mesh() for name, part in build_parts(r.design, "draft").items()}
        prefix = f"{r.label}/" if len(runs) > 1 else ""
        for b, body in enumerate(tr.body_names):
            found = cols.body_mesh(body, r, link_meshes)
            if found is None:
                cols.skipped.append(body)
                continue
            p = np.asarray(tr.positions_m[:, b], dtype=float) * 1000.0 + r.offset_mm
            cols.add(prefix + body, found[0], found[1], p, np.asarray(tr.wxyz[:, b], dtype=float))
        if len(runs) > 1:
            top = float(np.max(tr.positions_m[0, :, 2])) * 1000.0 + 40.0
            labels.append((r.label, r.offset_mm + np.array([0.0, 0.0, top])))
    return Replay(np.asarray(t_s, dtype=float), cols.keys, cols.parts, cols.meshes, np.stack(cols.positions, axis=1),
                  np.stack(cols.rotations, axis=1), labels, [r.trajectory for r in runs],
                  tuple(dict.fromkeys(cols.skipped)))
