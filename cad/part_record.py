"""Part: a printed part's solid and mesh in its print frame (mm), and PartWire, the same as plain arrays
for passing between processes (a Manifold does not pickle). Built by `cad.part`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

from cad.primitive import Manifold, from_trimesh


@dataclass(frozen=True, eq=False)
class Part:
    """A printed part: its solid and mesh in the print frame (mm), plus where that frame sits in the link."""

    name: str
    mesh: trimesh.Trimesh
    volume_mm3: float
    genus: int
    resolution: str
    link_T_print: np.ndarray
    dims: dict[str, Any] = field(default_factory=dict)
    #: The solid; a part that came from another process gets it from its mesh when first asked.
    solid: Manifold | None = field(default=None, repr=False)

    @property
    def manifold(self) -> Manifold:
        if self.solid is None:  # two threads may both build it: the same solid, one is kept
            object.__setattr__(self, "solid", from_trimesh(self.mesh))
        assert self.solid is not None
        return self.solid

    def to_manifold(self) -> Manifold:
        return self.manifold

    def link_mesh(self) -> trimesh.Trimesh:
        """The mesh in the part's link frame (the frame `cad.assembly` poses and the URDF uses)."""
        mesh = self.mesh.copy()
        mesh.apply_transform(self.link_T_print)
        return mesh

    @property
    def bounds_mm(self) -> np.ndarray:
        return np.asarray(self.mesh.bounds)

    def to_wire(self) -> PartWire:
        """The part as plain arrays and numbers, to pass between processes (a Manifold does not pickle)."""
        return PartWire(self.name, np.asarray(self.mesh.vertices), np.asarray(self.mesh.faces), self.volume_mm3,
                        self.genus, self.resolution, self.link_T_print, dict(self.dims))

    @classmethod
    def from_wire(cls, w: PartWire) -> Part:
        """The part again; its solid is rebuilt from its mesh (manifold3d's own vertices, so it is exact) when
        first asked for (a part shown while a slider moves never needs it)."""
        mesh = trimesh.Trimesh(vertices=w.vertices, faces=w.faces, process=False)
        return cls(name=w.name, mesh=mesh, volume_mm3=w.volume_mm3, genus=w.genus,
                   resolution=w.resolution, link_T_print=w.link_T_print, dims=w.dims)


@dataclass(frozen=True)
class PartWire:
    """What `Part.to_wire` sends: a Part without its Manifold."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    volume_mm3: float
    genus: int
    resolution: str
    link_T_print: np.ndarray
    dims: dict[str, Any]
