"""The user's own objects: imported meshes kept in the data folder and used by name like library ones.

Each object is a folder `<name>/` holding `mesh.stl` (binary, mm, already placed on its base as the
import left it) and `object.json` (mass, friction, tags, where it came from). A folder is written
under a temporary name and renamed into place, so a reader never sees half an object.
"""

from __future__ import annotations

import io
import json
import os
import re
import shutil
import tempfile
from pathlib import Path

import trimesh

from objects.household import HouseholdObject
from studio.errors import ObjectError

#: Environment variable that overrides the folder of the user's objects.
OBJECTS_DIR_ENV = "GRIPPER_STUDIO_OBJECTS_DIR"

_NAME_RE = re.compile(r"^[a-z0-9_]{1,64}$")
_META = "object.json"
_MESH = "mesh.stl"


def user_objects_dir() -> Path:
    """$GRIPPER_STUDIO_OBJECTS_DIR, else $XDG_DATA_HOME (or ~/.local/share)/gripper-studio/objects."""
    env = os.environ.get(OBJECTS_DIR_ENV)
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "gripper-studio" / "objects"


class UserLibrary:
    """The folder of the user's imported objects.

    Args:
        directory: the folder; None uses `user_objects_dir()` (read when each call is made).
    """

    def __init__(self, directory: str | os.PathLike[str] | None = None) -> None:
        self._directory = None if directory is None else Path(directory).expanduser()

    @property
    def directory(self) -> Path:
        return self._directory if self._directory is not None else user_objects_dir()

    def names(self) -> list[str]:
        """The user's object names, sorted."""
        d = self.directory
        if not d.is_dir():
            return []
        return sorted(p.name for p in d.iterdir() if _NAME_RE.match(p.name) and (p / _META).is_file())

    def add(self, obj: HouseholdObject, *, reserved: set[str] | frozenset[str] = frozenset(),
            replace: bool = False) -> Path:
        """Keep an imported object; returns its folder.

        Raises:
            ObjectError: the name is a library object's (`reserved`), or already taken without `replace`.
        """
        name = obj.name
        if not _NAME_RE.match(name):
            raise ObjectError(f"object name {name[:40]!r} is not allowed; use 1-64 of a-z, 0-9 and '_'")
        if name in reserved:
            raise ObjectError(f"object name {name!r} is a library object's; pass another name (--name)")
        target = self.directory / name
        if target.exists() and not replace:
            raise ObjectError(f"the user library already has an object {name!r}; pass --replace to overwrite "
                              "it or --name for another name")
        meta = {"name": name, "description": obj.description, "source": obj.source, "mass_g": obj.mass_g,
                "friction_ratio": obj.friction_ratio, "tags": list(obj.tags)}
        self.directory.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{name}.", suffix=".partial", dir=self.directory))
        try:
            (tmp / _MESH).write_bytes(trimesh.exchange.stl.export_stl(obj.mesh))
            (tmp / _META).write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
            if target.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{name}.", suffix=".old", dir=self.directory))
                os.replace(target, old / name)
                os.replace(tmp, target)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(tmp, target)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        return target

    def get(self, name: str) -> HouseholdObject:
        """The user's object `name` (ObjectError if it is not there or its files are damaged)."""
        folder = self.directory / name
        if not _NAME_RE.match(name) or not (folder / _META).is_file():
            raise ObjectError(f"no user object {name[:40]!r}; user objects: {', '.join(self.names()) or 'none'}")
        try:
            meta = json.loads((folder / _META).read_text(encoding="utf-8"))
            mesh = trimesh.Trimesh(**trimesh.exchange.stl.load_stl(io.BytesIO((folder / _MESH).read_bytes())))
            return HouseholdObject(
                name=name, description=str(meta["description"]), source=str(meta["source"]),
                mass_g=float(meta["mass_g"]), friction_ratio=float(meta["friction_ratio"]),
                tags=tuple(str(t) for t in meta["tags"]), mesh=mesh)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ObjectError(f"user object {name!r} in {folder} is damaged ({type(exc).__name__}: {exc}); "
                              f"remove it with `studio objects remove {name}` and import it again") from None

    def remove(self, name: str) -> None:
        """Forget the user's object `name` (ObjectError if there is none)."""
        folder = self.directory / name
        if not _NAME_RE.match(name) or not folder.is_dir():
            raise ObjectError(f"no user object {name[:40]!r}; user objects: {', '.join(self.names()) or 'none'}")
        shutil.rmtree(folder)
