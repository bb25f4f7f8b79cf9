"""DesignStore: the folder of TOML designs a session autosaves to and saves by name."""

from __future__ import annotations

import os
import re
from pathlib import Path

from studio.design import GripperDesign, design_to_text, load_design, write_atomic
from studio.errors import DesignError
from studio.files import remove_stale_temporaries, user_dir

#: Environment variable that overrides where designs are autosaved and saved by name.
DESIGNS_DIR_ENV = "GRIPPER_STUDIO_DESIGNS_DIR"

#: File name (in the designs folder) of the autosaved last design of a session without a slot.
AUTOSAVE_NAME = "_autosave"

#: Folder (in the designs folder) of the per-tab autosave slots, one TOML file per slot.
AUTOSAVE_SLOTS_DIR = "_autosave_slots"

#: How many slot files the folder keeps; the oldest beyond this are removed.
MAX_AUTOSAVE_SLOTS = 64

_SLOT_RE = re.compile(r"^[A-Za-z0-9-]{1,64}$")
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9 _.-]{0,63}$")


def default_designs_dir() -> Path:
    """The designs folder: $GRIPPER_STUDIO_DESIGNS_DIR, else $XDG_DATA_HOME (or ~/.local/share)/gripper-studio."""
    return user_dir(DESIGNS_DIR_ENV, "XDG_DATA_HOME", ".local/share", "designs")


class DesignStore:
    """A folder of TOML designs: the autosaved last design and designs saved by name."""

    def __init__(self, directory: str | os.PathLike[str] | None = None) -> None:
        self.directory = Path(directory).expanduser() if directory is not None else default_designs_dir()
        remove_stale_temporaries(self.directory)  # what autosaves killed mid-write left behind

    def _path(self, name: str) -> Path:
        return self.directory / f"{name}.toml"

    @staticmethod
    def check_name(name: str) -> str:
        """Return the stripped name or raise DesignError saying which names are allowed."""
        clean = name.strip()
        if not _NAME_RE.match(clean):
            raise DesignError(
                f"design name {name!r} is not allowed; use 1-64 letters, digits, spaces, '.', '_' or '-', "
                "starting with a letter or digit"
            )
        return clean

    def names(self) -> list[str]:
        """Names of the designs saved by name, sorted (the autosave is not listed)."""
        if not self.directory.is_dir():
            return []
        return sorted(p.stem for p in self.directory.glob("*.toml") if _NAME_RE.match(p.stem))

    def save(self, name: str, design: GripperDesign) -> Path:
        return write_atomic(self._path(self.check_name(name)), design_to_text(design))

    def load(self, name: str) -> GripperDesign:
        clean = self.check_name(name)
        path = self._path(clean)
        if not path.exists():
            names = ", ".join(self.names()) or "none yet"
            raise DesignError(f"no saved design named {clean!r}. Saved designs: {names}")
        return load_design(path)

    @staticmethod
    def check_slot(slot: str) -> str:
        """Return the slot name or raise DesignError: 1-64 letters, digits or '-'."""
        if not _SLOT_RE.match(slot):
            raise DesignError(f"autosave slot {slot[:40]!r} is not allowed; use 1-64 letters, digits or '-'")
        return slot

    def _autosave_path(self, slot: str | None) -> Path:
        if slot is None:
            return self._path(AUTOSAVE_NAME)
        return self.directory / AUTOSAVE_SLOTS_DIR / f"{self.check_slot(slot)}.toml"

    def autosave(self, design: GripperDesign, slot: str | None = None) -> Path:
        """Write the autosave of one slot (a browser tab), or the slot-less one of scripts."""
        path = write_atomic(self._autosave_path(slot), design_to_text(design))
        if slot is not None:
            self._prune_slots()
        return path

    def has_autosave(self, slot: str | None = None) -> bool:
        return self._autosave_path(slot).is_file()

    def load_autosave(self, slot: str | None = None) -> GripperDesign | None:
        """The slot's autosaved design, None when there is none; DesignError when the file is invalid."""
        path = self._autosave_path(slot)
        return load_design(path) if path.exists() else None

    def load_latest_autosave(self) -> GripperDesign | None:
        """The most recently autosaved design of any slot (what a tab seen for the first time opens)."""
        paths = self._slot_files()
        legacy = self._path(AUTOSAVE_NAME)
        if legacy.is_file():
            paths.append(legacy)
        if not paths:
            return None
        return load_design(max(paths, key=_mtime_ns))

    def _slot_files(self) -> list[Path]:
        folder = self.directory / AUTOSAVE_SLOTS_DIR
        return [p for p in folder.glob("*.toml") if _SLOT_RE.match(p.stem)] if folder.is_dir() else []

    def _prune_slots(self) -> None:
        for old in sorted(self._slot_files(), key=_mtime_ns)[:-MAX_AUTOSAVE_SLOTS]:
            old.unlink(missing_ok=True)


def _mtime_ns(path: Path) -> int:
    try:
        return path.stat().st_mtime_ns
    except FileNotFoundError:
        return -1
