"""The Session's scene: the object on the table (library or uploaded) and the trial's start layout."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt
import trimesh

from objects.household import HouseholdObject
from objects.importer import import_mesh, object_name
from objects.library import all_object_names, get_object
from studio.errors import ObjectError
from studio.session.state import Layout, SessionState
from studio.sim.layout import start_layout

#: Largest object mesh a user may upload.
MAX_UPLOAD_BYTES = 25 * 1024 * 1024


def _pose_mm(position_m: npt.ArrayLike, wxyz: npt.ArrayLike) -> np.ndarray:
    T = trimesh.transformations.quaternion_matrix(wxyz)
    T[:3, 3] = np.asarray(position_m, dtype=float) * 1000.0
    return T


class ScenePart(SessionState):
    """Which object the trials grasp, the meshes the user uploaded, and where the trial starts."""

    def object_names(self) -> list[str]:
        """The library's objects, the user's imported ones, then the meshes uploaded in this session."""
        known = all_object_names()
        return known + [n for n in self._uploaded if n not in known]

    @property
    def object_name(self) -> str | None:
        return self._object_name

    @property
    def current_object(self) -> HouseholdObject | None:
        """The selected HouseholdObject (library or uploaded), or None for free air."""
        if self._object_name is None:
            return None
        if self._object_name in self._uploaded:
            return self._uploaded[self._object_name]
        return get_object(self._object_name)

    def select_object(self, name: str | None) -> HouseholdObject | None:
        """Select a library or uploaded object by name (None: no object); ObjectError lists the names."""
        if name is not None and name not in self._uploaded:
            try:
                get_object(name)
            except ObjectError as exc:
                uploaded = f" Uploaded: {', '.join(self._uploaded)}" if self._uploaded else ""
                raise ObjectError(f"{exc}{uploaded}") from None
        self._object_name = name
        return self.current_object

    def _require_object(self, what: str) -> HouseholdObject:
        obj = self.current_object
        if obj is None:
            raise ObjectError(f"choose an object to {what} on first; objects: {', '.join(self.object_names())}")
        return obj

    @property
    def last_layout(self) -> Layout | None:
        """The most recently computed layout, perhaps of an earlier design (cheap, for slider drags)."""
        return self._layout.latest()

    def layout(self) -> Layout:
        """Gripper and object poses at the start of a trial, for the current design and object; cached.

        Placing the object (its collision model) takes a few hundred ms, so the server calls this
        once a slider settles and shows `last_layout` while it moves.
        """
        key = (self._design, self._object_name, self.approach)

        def make() -> Layout:
            start = start_layout(self._design, self.current_object, approach=self.approach)
            mesh = None if start.placed is None else start.placed.mesh
            return Layout(_pose_mm(start.palm_position_m, start.palm_wxyz), self._object_name, mesh,
                          None if mesh is None else _pose_mm(start.object_position_m, start.object_wxyz))

        return self._layout.get_or_make(key, make)

    def upload_object(self, filename: str, content: bytes) -> list[str]:
        """Import a user mesh (STL, OBJ, PLY, GLB) and select it; returns the import's messages.

        Raises:
            ObjectError: the file is too big, unreadable or not a usable solid (names the file).
        """
        if len(content) > MAX_UPLOAD_BYTES:
            raise ObjectError(f"{filename}: {len(content) / 1e6:.1f} MB is over the upload limit of "
                              f"{MAX_UPLOAD_BYTES / 1e6:.0f} MB")
        # the name the importer will give it, so that "Mug.stl" cannot hide the library's "mug"
        name = object_name(Path(filename).stem or "uploaded", filename)
        if name in all_object_names():
            name = f"{name}_uploaded"
        result = import_mesh(content, filename=filename, name=name)
        self._uploaded[result.object.name] = result.object
        self._object_name = result.object.name
        return list(result.messages)
