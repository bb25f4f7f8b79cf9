"""HouseholdObject: one graspable object, its mesh (mm, z up, origin at the resting base centre) and mass properties.

Mass properties come from the shape with the object's real mass: a solid of uniform density, or,
for a hollow object (an empty bottle, a ball), a wall of uniform thickness `wall_mm` under the
outer surface. Inertia is reported about the centre of mass in SI (kg·m²), axes of the object frame.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import trimesh

from objects.collision import convex_pieces
from studio.errors import ObjectError

#: Objects at or below this mass get the "light" tag (the paper's hard cases: an empty bottle, a cup).
LIGHT_MASS_G = 60.0
#: Points within this height of the lowest point form the support patch whose centre is the origin.
SUPPORT_TOLERANCE_MM = 0.5


@dataclass(frozen=True)
class RestingPose:
    """A way the object rests on a table: `pose_T_object` maps object-frame points (mm) into it.

    In the pose frame the table is z = 0 and the origin is the centre of the support patch.
    """

    name: str
    pose_T_object: np.ndarray = field(repr=False)


@dataclass(frozen=True, eq=False)
class HouseholdObject:
    """A graspable object with its real mass and a watertight mesh in mm.

    Attributes:
        name: registry name (lower_snake_case).
        description: one line for people.
        source: citation of the dimensions and the mass.
        mass_g: total mass in grams.
        friction_ratio: Coulomb friction coefficient against a printed (PLA) fingertip.
        tags: shape and behaviour tags (light, cylindrical, box, round, concave, handle, bottle, ...).
        mesh: watertight triangle mesh in mm, z up, origin at the centre of its resting base. Treat
            it as read-only; the transforming methods return new objects.
        wall_mm: None for a solid of uniform density; else the wall thickness of a hollow shell.
        long_axis: unit vector (object frame) of the axis that lies along y when the object is laid
            on its side (a bottle's or can's axis), or None for objects that do not lie on a side.
        pose: "upright" for the library's standing pose, "on_side" for `laid_on_side()`.
        piece_points: point sets (mm) whose convex hulls are the collision pieces, when the
            construction provides them; else they are computed from the mesh.
    """

    name: str
    description: str
    source: str
    mass_g: float
    friction_ratio: float
    tags: tuple[str, ...]
    mesh: trimesh.Trimesh = field(repr=False)
    wall_mm: float | None = None
    long_axis: tuple[float, float, float] | None = None
    pose: str = "upright"
    piece_points: tuple[np.ndarray, ...] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mass_g) and self.mass_g > 0):
            raise ObjectError(f"{self.name}: mass_g={self.mass_g!r} must be a positive number of grams")
        if not (math.isfinite(self.friction_ratio) and 0 < self.friction_ratio <= 3):
            raise ObjectError(f"{self.name}: friction_ratio={self.friction_ratio!r} must be in (0, 3]")
        if self.wall_mm is not None and not (math.isfinite(self.wall_mm) and self.wall_mm > 0):
            raise ObjectError(f"{self.name}: wall_mm={self.wall_mm!r} must be positive (or None for a solid)")
        if not self.mesh.is_watertight or self.mesh.volume <= 0:
            raise ObjectError(f"{self.name}: the mesh must be a closed solid with positive volume")

    # ------------------------------------------------------------------ geometry

    @property
    def size_mm(self) -> tuple[float, float, float]:
        """Extents along x, y, z in mm."""
        e = self.mesh.extents
        return (float(e[0]), float(e[1]), float(e[2]))

    @property
    def volume_mm3(self) -> float:
        """Volume enclosed by the outer surface (displacement) in mm³."""
        return float(self.mesh.volume)

    @property
    def mass_kg(self) -> float:
        return self.mass_g * 1e-3

    @property
    def mass_model(self) -> str:
        """"solid" or "shell <wall> mm"."""
        return "solid" if self.wall_mm is None else f"shell {self.wall_mm:g} mm"

    @cached_property
    def _mass_properties(self) -> tuple[float, np.ndarray, np.ndarray]:
        return material_mass_properties(self.mesh, self.wall_mm, self.name)

    @property
    def material_volume_mm3(self) -> float:
        """Volume of material: the solid's volume, or the shell's wall volume, in mm³."""
        return self._mass_properties[0]

    @property
    def center_of_mass_mm(self) -> np.ndarray:
        """Centre of mass in the object frame, mm."""
        return self._mass_properties[1].copy()

    @property
    def center_of_mass_m(self) -> np.ndarray:
        return self.center_of_mass_mm * 1e-3

    @property
    def inertia_kg_m2(self) -> np.ndarray:
        """3x3 inertia tensor about the centre of mass, object-frame axes, kg·m², for the real mass."""
        volume, _, unit = self._mass_properties
        density_g_per_mm3 = self.mass_g / volume
        return unit * density_g_per_mm3 * 1e-9  # g·mm² -> kg·m²

    def principal_inertia(self) -> tuple[np.ndarray, np.ndarray]:
        """Principal moments (kg·m², ascending) and `object_R_principal` (3x3, columns = axes).

        pybullet wants exactly this: `localInertiaDiagonal` and the inertial frame's orientation.
        """
        moments, axes = np.linalg.eigh(self.inertia_kg_m2)
        if np.linalg.det(axes) < 0:
            axes[:, 2] *= -1.0
        return moments, axes

    # ------------------------------------------------------------------ collision

    @cached_property
    def _pieces(self) -> tuple[trimesh.Trimesh, ...]:
        if self.piece_points is not None:
            return tuple(trimesh.convex.convex_hull(p) for p in self.piece_points)
        return tuple(convex_pieces(self.mesh, name=self.name))

    def collision_pieces(self) -> list[trimesh.Trimesh]:
        """Convex pieces (mm, object frame) for the simulator: one hull if convex, else several."""
        return list(self._pieces)

    def collision_obj(self) -> str:
        """The collision pieces as Wavefront OBJ text, one `o` per piece, in mm.

        pybullet's `createCollisionShape(GEOM_MESH, fileName=..., meshScale=[1e-3] * 3)` makes one
        convex hull per `o`, i.e. exactly these pieces, in metres.
        """
        lines = [f"# {self.name}: {len(self._pieces)} convex collision pieces, mm"]
        offset = 1
        for i, piece in enumerate(self._pieces):
            lines.append(f"o piece_{i}")
            lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in piece.vertices]
            lines += [f"f {a + offset} {b + offset} {c + offset}" for a, b, c in piece.faces]
            offset += len(piece.vertices)
        return "\n".join(lines) + "\n"

    # ------------------------------------------------------------------ poses

    def resting_poses(self) -> list[RestingPose]:
        """The poses the library offers: "upright" and, with a long axis, "on_side"."""
        poses = [RestingPose(self.pose, np.eye(4))]
        if self.long_axis is not None and self.pose == "upright":
            poses.append(RestingPose("on_side", self._side_transform()))
        return poses

    def laid_on_side(self) -> HouseholdObject:
        """A copy rotated so its long axis lies along +y, origin at the centre of its new support.

        Raises:
            ObjectError: if the object has no long axis (a ball, a mug) or already lies on its side.
        """
        if self.long_axis is None:
            raise ObjectError(f"{self.name} has no long axis to lay it on; objects that have one: "
                              "tag 'cylindrical', 'box' or 'bottle'")
        if self.pose != "upright":
            raise ObjectError(f"{self.name} already lies on its side")
        return self._on_side

    @cached_property
    def _on_side(self) -> HouseholdObject:
        """The object laid on its side, made once: a trial from a lying pool's grasp asks for it again,
        and the simulation's per-object caches (its placed hulls) then find the same object."""
        return self.transformed(self._side_transform(), pose="on_side", long_axis=(0.0, 1.0, 0.0))

    def _side_transform(self) -> np.ndarray:
        assert self.long_axis is not None
        R = np.eye(4)
        if np.allclose(self.long_axis, (0.0, 0.0, 1.0)):
            R[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]  # exactly z -> +y, the +y facet down
        else:
            R[:3, :3] = trimesh.geometry.align_vectors(np.asarray(self.long_axis), [0.0, 1.0, 0.0])[:3, :3]
        rotated = self.mesh.vertices @ R[:3, :3].T
        T = np.eye(4)
        T[:3, 3] = -support_centre(rotated)
        return T @ R

    def transformed(self, pose_T_object: np.ndarray, **changes: Any) -> HouseholdObject:
        """A copy with the mesh and pieces moved by a rigid 4x4 transform (mm)."""
        mesh = self.mesh.copy()
        mesh.apply_transform(pose_T_object)
        pieces = None
        if self.piece_points is not None:
            R, t = pose_T_object[:3, :3], pose_T_object[:3, 3]
            pieces = tuple(p @ R.T + t for p in self.piece_points)
        return dataclasses.replace(self, mesh=mesh, piece_points=pieces, **changes)

    # ------------------------------------------------------------------ export

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (mm, g; inertia in kg·m²)."""
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "mass_g": self.mass_g,
            "friction_ratio": self.friction_ratio,
            "tags": list(self.tags),
            "pose": self.pose,
            "size_mm": [round(v, 3) for v in self.size_mm],
            "volume_mm3": round(self.volume_mm3, 1),
            "mass_model": self.mass_model,
            "center_of_mass_mm": [round(float(v), 3) for v in self.center_of_mass_mm],
            "inertia_kg_m2": [[float(f"{v:.6g}") for v in row] for row in self.inertia_kg_m2],
            "long_axis": list(self.long_axis) if self.long_axis is not None else None,
            "num_triangles": int(len(self.mesh.faces)),
        }


def support_centre(vertices: np.ndarray) -> np.ndarray:
    """Point on the table under the support patch: xy centre of the lowest points' bounding box, z min."""
    z0 = float(vertices[:, 2].min())
    low = vertices[vertices[:, 2] <= z0 + SUPPORT_TOLERANCE_MM]
    mid = (low[:, :2].min(axis=0) + low[:, :2].max(axis=0)) / 2.0
    return np.array([mid[0], mid[1], z0])


def _about_origin(inertia_com: np.ndarray, com: np.ndarray, mass: float) -> np.ndarray:
    return inertia_com + mass * (float(com @ com) * np.eye(3) - np.outer(com, com))


def material_mass_properties(mesh: trimesh.Trimesh, wall_mm: float | None,
                             name: str) -> tuple[float, np.ndarray, np.ndarray]:
    """(material volume mm³, centre of mass mm, inertia about it per unit density mm⁵).

    A shell is the solid minus the solid under it offset inward by `wall_mm` along the vertex
    normals; the wall volume is checked against area x thickness so an inverted offset is caught.

    Raises:
        ObjectError: if the wall is too thick for the shape (names the object and the wall).
    """
    outer = mesh.mass_properties
    v_out, c_out, i_out = float(outer.volume), np.asarray(outer.center_mass), np.asarray(outer.inertia)
    if wall_mm is None:
        return v_out, c_out, i_out
    inner_mesh = trimesh.Trimesh(vertices=mesh.vertices - wall_mm * mesh.vertex_normals,
                                 faces=mesh.faces, process=False)
    inner = inner_mesh.mass_properties
    v_in, c_in, i_in = float(inner.volume), np.asarray(inner.center_mass), np.asarray(inner.inertia)
    v = v_out - v_in
    expected = float(mesh.area) * wall_mm
    if not (0 < v_in < v_out) or abs(v - expected) > 0.25 * expected:
        raise ObjectError(f"{name}: wall_mm={wall_mm:g} is too thick for this shape "
                          f"(shell volume {v:.0f} mm³ vs area x wall {expected:.0f} mm³)")
    com = (v_out * c_out - v_in * c_in) / v
    about_origin = _about_origin(i_out, c_out, v_out) - _about_origin(i_in, c_in, v_in)
    inertia = about_origin - v * (float(com @ com) * np.eye(3) - np.outer(com, com))
    return v, com, inertia
