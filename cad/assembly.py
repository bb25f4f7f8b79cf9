"""Forward kinematics of the gripper's parts and a collision check over the joint range (mm, rad).

Gripper frame: palm face at z = 0, fingers along +z when open, finger 0 at x = -palm_width/2 and
finger 1 at x = +palm_width/2, joint axes along y (finger 0 flexes about +y, finger 1 about -y).
Finger 1 is finger 0 turned 180° about z, so its parts are finger 0's meshes under that pose.
`assemble` returns `gripper_T_instance`: the pose of each instance's print-frame mesh.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from cad import layout as geo
from cad.part import PART_NAMES, build_parts, link_T_print
from cad.primitive import apply, rot_y, rot_z, translation
from studio.design import GripperDesign
from studio.errors import GeometryError

FINGER_PARTS: tuple[str, ...] = ("knuckle", "proximal", "distal", "carriage", "spool")

#: Posed instance name -> printed part name.
INSTANCES: dict[str, str] = {"palm": "palm"} | {
    f"finger_{i}_{p}": p for i in (0, 1) for p in FINGER_PARTS
}

#: The bodies the collision check poses against each other (carriages and spools run inside).
COLLISION_BODIES: tuple[str, ...] = ("palm",) + tuple(
    f"finger_{i}_{p}" for i in (0, 1) for p in ("knuckle", "proximal", "distal"))

#: Pairs in permanent, intended contact (bolted faces), not collisions.
_MOUNTED = {frozenset(("palm", "finger_0_knuckle")), frozenset(("palm", "finger_1_knuckle"))}


def gripper_T_finger(design: GripperDesign, finger: int) -> np.ndarray:
    """Pose of finger `finger`'s base frame (on the palm face under its proximal joint)."""
    if finger not in (0, 1):
        raise GeometryError(f"finger={finger!r} is not allowed; choose 0 or 1")
    return rot_z(math.pi * finger) @ translation(-design.palm_width_mm / 2, 0.0, 0.0)


def _as_array(value: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), shape) if np.ndim(value) == 0 else np.asarray(
        value, dtype=float)
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise GeometryError(f"{name} must be a finite array of shape {shape}, got {np.shape(value)}")
    return arr


def link_poses(design: GripperDesign, q_rad: Any, carriage_mm: Any = 0.0,
               spool_rad: Any = 0.0) -> dict[str, np.ndarray]:
    """`gripper_T_link` of every instance's link frame (the frames of `cad.layout`)."""
    q = _as_array(q_rad, (2, 2), "q_rad")
    u = _as_array(carriage_mm, (2,), "carriage_mm")
    s = _as_array(spool_rad, (2,), "spool_rad")
    dr = geo.drive(design)
    out = {"palm": np.eye(4)}
    for i in (0, 1):
        base = gripper_T_finger(design, i)
        prox = base @ translation(0.0, 0.0, design.knuckle_length_mm) @ rot_y(q[i, 0])
        dist = prox @ translation(0.0, 0.0, design.proximal_length_mm) @ rot_y(q[i, 1])
        out[f"finger_{i}_knuckle"] = base
        out[f"finger_{i}_proximal"] = prox
        out[f"finger_{i}_distal"] = dist
        out[f"finger_{i}_carriage"] = base @ translation(dr.carriage_x, 0.0, dr.bearing_z_open - u[i])
        xs, ys, zs = dr.spool_centre
        out[f"finger_{i}_spool"] = base @ translation(xs, ys, zs) @ rot_y(s[i])
    return out


def assemble(design: GripperDesign, q_rad: Any, carriage_mm: Any = 0.0,
             spool_rad: Any = 0.0) -> dict[str, np.ndarray]:
    """`gripper_T_instance` (4x4, mm) for every instance: the pose of `build_parts()[INSTANCES[name]].mesh`.

    Args:
        design: the gripper.
        q_rad: joint angles (2 fingers, 2 joints), 0 = open stop, flexion positive.
        carriage_mm: carriage travel from its open position towards the palm, per finger.
        spool_rad: spool rotation per finger (positive winds the motor tendon).
    """
    links = link_poses(design, q_rad, carriage_mm, spool_rad)
    prints = {p: link_T_print(design, p) for p in PART_NAMES}
    return {name: links[name] @ prints[INSTANCES[name]] for name in INSTANCES}


def fingertips_mm(design: GripperDesign, q_rad: Any) -> np.ndarray:
    """Fingertip centres (2, 3) in the gripper frame (the distal link's end on its axis line)."""
    links = link_poses(design, q_rad)
    return np.array([(links[f"finger_{i}_distal"] @ np.array([0, 0, design.distal_length_mm, 1.0]))[:3]
                     for i in (0, 1)])


# ---------------------------------------------------------------- collisions


@dataclass(frozen=True)
class CollisionHit:
    q_deg: tuple[float, float]  # (proximal, distal), the same on both fingers
    a: str
    b: str
    volume_mm3: float


@dataclass(frozen=True, eq=False)
class CollisionReport:
    """Which bodies overlap where, over a grid of symmetric closings of both fingers."""

    proximal_deg: np.ndarray
    distal_deg: np.ndarray
    hits: tuple[CollisionHit, ...]
    resolution: str

    @property
    def collides(self) -> bool:
        return bool(self.hits)

    def pairs(self) -> dict[tuple[str, str], list[tuple[float, float]]]:
        out: dict[tuple[str, str], list[tuple[float, float]]] = {}
        for h in self.hits:
            out.setdefault((h.a, h.b), []).append(h.q_deg)
        return out

    def colliding_at(self, q_deg: tuple[float, float]) -> list[CollisionHit]:
        return [h for h in self.hits if np.allclose(h.q_deg, q_deg)]

    def message(self) -> str:
        if not self.hits:
            return (f"no collisions over proximal 0-{self.proximal_deg[-1]:g}° x distal "
                    f"0-{self.distal_deg[-1]:g}°")
        lines = []
        for (a, b), qs in self.pairs().items():
            first = min(qs, key=lambda q: (q[0] + q[1], q[0]))
            lines.append(f"{a} hits {b} at {len(qs)} of {self.proximal_deg.size * self.distal_deg.size} "
                         f"angle pairs, first at proximal {first[0]:.0f}°, distal {first[1]:.0f}°")
        return "; ".join(lines)


def _aabb(bounds: np.ndarray, pose: np.ndarray) -> np.ndarray:
    corners = np.array(list(itertools.product(*bounds.T)))
    world = corners @ pose[:3, :3].T + pose[:3, 3]
    return np.array([world.min(axis=0), world.max(axis=0)])


def check_collisions(design: GripperDesign, num_angles: int = 7, resolution: str = "draft",
                     min_volume_mm3: float = 0.05) -> CollisionReport:
    """Pose palm, knuckles and links over an n x n grid of (proximal, distal) angles, both fingers
    closing alike, and report every overlapping pair (finger-finger, finger-palm, link-link)."""
    if int(num_angles) < 2:
        raise GeometryError(f"num_angles={num_angles!r} is too small; allowed: >= 2")
    parts = build_parts(design, resolution)
    q1 = np.linspace(design.proximal_open_stop_deg, design.proximal_joint_limit_deg, int(num_angles))
    q2 = np.linspace(design.distal_open_stop_deg, design.distal_joint_limit_deg, int(num_angles))
    hits: list[CollisionHit] = []
    pairs = [(a, b) for a, b in itertools.combinations(COLLISION_BODIES, 2) if frozenset((a, b)) not in _MOUNTED]
    # both fingers close alike, so every pose is symmetric under the half turn about z that swaps the
    # fingers: test one pair of each mirror-image couple and report both
    mirror = {n: n.replace("finger_0", "finger_#").replace("finger_1", "finger_0").replace("finger_#", "finger_1")
              for n in COLLISION_BODIES}
    unique: list[tuple[str, str]] = []
    seen: set[frozenset[str]] = set()
    for a, b in pairs:
        if frozenset((a, b)) not in seen:
            unique.append((a, b))
            seen.update({frozenset((a, b)), frozenset((mirror[a], mirror[b]))})
    for a1, a2 in itertools.product(q1, q2):
        q = np.radians([[a1, a2], [a1, a2]])
        poses = assemble(design, q)
        boxes = {n: _aabb(parts[INSTANCES[n]].bounds_mm, poses[n]) for n in COLLISION_BODIES}
        posed = {}
        for a, b in unique:
            ba, bb = boxes[a], boxes[b]
            if np.any(ba[1] < bb[0]) or np.any(bb[1] < ba[0]):
                continue
            for n in (a, b):
                if n not in posed:
                    posed[n] = apply(parts[INSTANCES[n]].manifold, poses[n])
            vol = (posed[a] ^ posed[b]).volume()
            if vol > min_volume_mm3:
                for x, y in dict.fromkeys([(a, b), tuple(sorted((mirror[a], mirror[b]),
                                                                key=COLLISION_BODIES.index))]):
                    hits.append(CollisionHit((float(a1), float(a2)), x, y, float(vol)))
    return CollisionReport(q1, q2, tuple(hits), resolution)
