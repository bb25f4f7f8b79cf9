"""Session: the headless API behind one studio tab (design, undo/redo, cached artefacts, jobs, exports).

Synchronous by contract: every method runs to completion in the caller's thread and the class is
not thread-safe. The browser server runs one Session per tab on one worker thread. Lengths are mm
and poses are 4x4 `gripper_T_instance` transforms in mm, as in `cad/`; the server converts to the
3-D view's metres in one place. Nothing here imports viser.
"""

from __future__ import annotations

import io
import os
import re
import zipfile
from collections import OrderedDict
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from cad.assembly import INSTANCES, assemble
from cad.part import Part, build_parts
from studio.derived import derive
from studio.design import (
    FIELD_SPECS,
    GripperDesign,
    design_from_mapping,
    design_to_text,
    field_spec,
    load_design,
    write_atomic,
)
from studio.errors import DesignError, JobCancelled, ObjectError, StudioError
from studio.mechanism import FingerMechanism, MotorModel
from studio.planar import PlanarClosing, close_against_outline

#: Environment variable that overrides where designs are autosaved and saved by name.
DESIGNS_DIR_ENV = "GRIPPER_STUDIO_DESIGNS_DIR"

#: File name (in the designs folder) of the autosaved last design.
AUTOSAVE_NAME = "_autosave"

#: Largest object mesh a user may upload.
MAX_UPLOAD_BYTES = 25 * 1024 * 1024

#: The object a new tab starts with: the paper's hard case, an empty PET bottle.
DEFAULT_OBJECT = "pet_bottle_500ml_empty"

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9 _.-]{0,63}$")

ProgressFn = Callable[[float, str], None]
CancelFn = Callable[[], bool]


def default_designs_dir() -> Path:
    """The designs folder: $GRIPPER_STUDIO_DESIGNS_DIR, else $XDG_DATA_HOME (or ~/.local/share)/gripper-studio."""
    env = os.environ.get(DESIGNS_DIR_ENV)
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "gripper-studio" / "designs"


class DesignStore:
    """A folder of TOML designs: the autosaved last design and designs saved by name."""

    def __init__(self, directory: str | os.PathLike[str] | None = None) -> None:
        self.directory = Path(directory).expanduser() if directory is not None else default_designs_dir()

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

    def autosave(self, design: GripperDesign) -> Path:
        return write_atomic(self._path(AUTOSAVE_NAME), design_to_text(design))

    def load_autosave(self) -> GripperDesign | None:
        """The autosaved design, None when there is none; DesignError when the file is invalid."""
        path = self._path(AUTOSAVE_NAME)
        return load_design(path) if path.exists() else None


# ---------------------------------------------------------------- scene layout


@dataclass(frozen=True, eq=False)
class Layout:
    """Where the simulation puts the gripper and the object at the start of a trial (mm, world).

    From `studio.sim.layout.start_layout` (no physics, no jitter). World z is up and the table is
    z = 0. The object mesh is in the frame of the object as placed (a tall bottle is laid on its
    side for a top-down grasp), the frame the replay poses refer to.
    """

    world_T_gripper: np.ndarray
    object_name: str | None
    object_mesh: trimesh.Trimesh | None
    world_T_object: np.ndarray | None


def _pose_mm(position_m: Any, wxyz: Any) -> np.ndarray:
    T = trimesh.transformations.quaternion_matrix(wxyz)
    T[:3, 3] = np.asarray(position_m, dtype=float) * 1000.0
    return T


# ---------------------------------------------------------------- session


@dataclass(frozen=True)
class Change:
    """What an edit did: the design before and after and the fields that differ."""

    before: GripperDesign
    after: GripperDesign
    fields: tuple[str, ...]


class Session:
    """One studio tab's state and every action the tab can take, without a browser.

    Args:
        design: the starting design; None restores the autosaved design (or the default).
        store: where designs are autosaved and saved by name; None uses `default_designs_dir()`.
        autosave: write the current design to the store after every accepted edit (the server
            turns this off and calls `autosave_now()` once a slider settles).
    """

    def __init__(self, design: GripperDesign | None = None, *, store: DesignStore | None = None,
                 autosave: bool = True) -> None:
        self.store = store if store is not None else DesignStore()
        self.autosave_enabled = autosave
        #: Messages for the user that arose outside a call (e.g. an unreadable autosave).
        self.notices: list[str] = []
        if design is None:
            try:
                design = self.store.load_autosave()
            except StudioError as exc:
                self.notices.append(f"the autosaved design could not be restored: {exc}")
                design = None
        self._design = design if design is not None else GripperDesign()
        self._undo: list[GripperDesign] = []
        self._redo: list[GripperDesign] = []
        self._merge_key: str | None = None
        self._dirty = False
        self._closing: OrderedDict[tuple[FingerMechanism, MotorModel], PlanarClosing] = OrderedDict()
        self._derived: OrderedDict[GripperDesign, dict[str, Any]] = OrderedDict()
        self.preview_fraction = 0.0
        self._object_name: str | None = DEFAULT_OBJECT
        self._uploaded: dict[str, Any] = {}
        #: How the gripper meets the object in a trial: "top" (pointing down) or "side".
        self.approach = "top"
        self._layout: OrderedDict[tuple[GripperDesign, str | None, str], Layout] = OrderedDict()

    # ------------------------------------------------------------ design and history

    @property
    def design(self) -> GripperDesign:
        """The current, always valid design."""
        return self._design

    def set_field(self, name: str, value: Any, *, merge_key: str | None = None) -> Change:
        """Set one field; see `apply`."""
        return self.apply({name: value}, merge_key=merge_key)

    def apply(self, changes: Mapping[str, Any] | None = None, /, *, merge_key: str | None = None,
              **kwargs: Any) -> Change:
        """Change fields at once; a bad value raises DesignError and keeps the previous design.

        Args:
            changes: field -> new value (merged with keyword arguments).
            merge_key: successive edits with the same key (one slider drag) make one undo step.

        Returns:
            The change; `fields` is empty when nothing changed.
        """
        updates = {**(changes or {}), **kwargs}
        for name in updates:
            field_spec(name)
        before = self._design
        after = before.replace(**updates)  # raises DesignError naming the field
        return self._commit(after, merge_key)

    def set_design(self, design: GripperDesign) -> Change:
        """Replace the whole design (loading a file); an undo step."""
        return self._commit(design, None)

    def _commit(self, after: GripperDesign, merge_key: str | None) -> Change:
        before = self._design
        fields = _changed_fields(before, after)
        if not fields:
            return Change(before, after, ())
        if merge_key is None or merge_key != self._merge_key:
            self._undo.append(before)
        self._merge_key = merge_key
        self._redo.clear()
        self._design = after
        self._mark_dirty()
        return Change(before, after, fields)

    def undo(self) -> Change | None:
        """Go back one edit (None when there is nothing to undo)."""
        if not self._undo:
            return None
        before = self._design
        self._redo.append(before)
        self._design = self._undo.pop()
        self._merge_key = None
        self._mark_dirty()
        return Change(before, self._design, _changed_fields(before, self._design))

    def redo(self) -> Change | None:
        """Re-apply an undone edit (None when there is nothing to redo)."""
        if not self._redo:
            return None
        before = self._design
        self._undo.append(before)
        self._design = self._redo.pop()
        self._merge_key = None
        self._mark_dirty()
        return Change(before, self._design, _changed_fields(before, self._design))

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)

    def reset(self) -> Change:
        """Back to the default design (an undo step)."""
        return self.set_design(GripperDesign())

    # ------------------------------------------------------------ saving

    def _mark_dirty(self) -> None:
        self._dirty = True
        if self.autosave_enabled:
            self.autosave_now()

    def autosave_now(self) -> bool:
        """Write the current design to the store's autosave if it changed; True when written."""
        if not self._dirty:
            return False
        self.store.autosave(self._design)
        self._dirty = False
        return True

    def save_as(self, name: str) -> Path:
        """Save the current design under a name in the store."""
        return self.store.save(name, self._design)

    def load_named(self, name: str) -> Change:
        """Load a design saved by name (an undo step)."""
        return self.set_design(self.store.load(name))

    def saved_names(self) -> list[str]:
        return self.store.names()

    def load_design_text(self, text: str, fmt: str = "toml") -> Change:
        """Load a design from file contents (TOML or JSON), e.g. an uploaded design file."""
        import json
        import tomllib

        try:
            data = json.loads(text) if fmt == "json" else tomllib.loads(text)
        except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
            raise DesignError(f"design file is not valid {fmt.upper()}: {exc}") from None
        if not isinstance(data, dict):
            raise DesignError("a design file must hold a table of fields")
        return self.set_design(design_from_mapping(data, source="uploaded design"))

    # ------------------------------------------------------------ geometry and preview

    @property
    def instances(self) -> dict[str, str]:
        """Scene instance name -> part name (two fingers share their parts)."""
        return dict(INSTANCES)

    def cad_parts(self, resolution: str = "draft") -> dict[str, Part]:
        """Every printed part (cad.part.Part) at 'draft' or 'print' resolution.

        cad caches each part by the design fields it reads, so a one-slider change rebuilds only
        the parts that field touches and an unchanged part comes back as the same object.
        """
        if resolution not in ("draft", "print"):
            raise StudioError(f"resolution {resolution!r} is not known; allowed: draft, print")
        return build_parts(self._design, resolution)

    def parts(self, resolution: str = "draft") -> dict[str, trimesh.Trimesh]:
        """Meshes (mm, print frame) of every printed part; `preview_poses` poses them."""
        return {name: part.mesh for name, part in self.cad_parts(resolution).items()}

    def closing(self) -> PlanarClosing:
        """The free closing (no object) of the current design under the quasi-static law.

        In free air the joint-angle history depends only on the tendon network and the motor, so
        it is cached by those: dragging a length slider does not recompute it.
        """
        d = self._design
        key = (FingerMechanism.from_design(d), MotorModel.from_design(d))
        if key not in self._closing:
            self._closing[key] = close_against_outline(d, None)
            _trim(self._closing, 8)
        return self._closing[key]

    def preview_state(self, fraction: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint angles (2, 2) rad, carriage travel (2,) mm and spool angle (2,) rad at a closing fraction.

        Args:
            fraction: 0 = open, 1 = the end of the free closing; None uses `preview_fraction`.
        """
        f = self.preview_fraction if fraction is None else float(fraction)
        if not 0.0 <= f <= 1.0:
            raise StudioError(f"closing fraction {f!r} is out of range; allowed: 0 to 1")
        c = self.closing()
        n = len(c.q_rad)
        s = np.concatenate([[0.0], np.arange(1, n + 1) / n])
        q_hist = np.concatenate([np.zeros((1, 2, 2)), c.q_rad])
        u_hist = np.concatenate([[0.0], c.travel_mm[:n]])
        q = np.stack([[np.interp(f, s, q_hist[:, i, j]) for j in (0, 1)] for i in (0, 1)])
        u = float(np.interp(f, s, u_hist))
        carriage = np.array([u, u])
        spool = carriage / self._design.spool_radius_mm
        return q, carriage, spool

    def preview_poses(self, fraction: float | None = None) -> dict[str, np.ndarray]:
        """gripper_T_instance (4x4, mm) of every instance at a closing fraction (see `preview_state`)."""
        q, carriage, spool = self.preview_state(fraction)
        return assemble(self._design, q, carriage, spool)

    # ------------------------------------------------------------ objects

    def object_names(self) -> list[str]:
        """The library's objects, then the meshes uploaded in this session."""
        from objects.library import object_names

        return object_names() + [n for n in self._uploaded if n not in object_names()]

    @property
    def object_name(self) -> str | None:
        return self._object_name

    @property
    def current_object(self) -> Any | None:
        """The selected HouseholdObject (library or uploaded), or None for free air."""
        if self._object_name is None:
            return None
        if self._object_name in self._uploaded:
            return self._uploaded[self._object_name]
        from objects.library import get_object

        return get_object(self._object_name)

    def select_object(self, name: str | None) -> Any | None:
        """Select a library or uploaded object by name (None: no object); ObjectError lists the names."""
        if name is not None and name not in self._uploaded:
            from objects.library import get_object

            try:
                get_object(name)
            except ObjectError as exc:
                uploaded = f" Uploaded: {', '.join(self._uploaded)}" if self._uploaded else ""
                raise ObjectError(f"{exc}{uploaded}") from None
        self._object_name = name
        return self.current_object

    @property
    def last_layout(self) -> Layout | None:
        """The most recently computed layout, perhaps of an earlier design (cheap, for slider drags)."""
        return next(reversed(self._layout.values()), None)

    def layout(self) -> Layout:
        """Gripper and object poses at the start of a trial, for the current design and object; cached.

        Placing the object (its collision model) takes a few hundred ms, so the server calls this
        once a slider settles and shows `last_layout` while it moves.
        """
        from studio.sim.layout import start_layout

        key = (self._design, self._object_name, self.approach)
        if key not in self._layout:
            start = start_layout(self._design, self.current_object, approach=self.approach)
            mesh = None if start.placed is None else start.placed.mesh
            self._layout[key] = Layout(
                _pose_mm(start.palm_position_m, start.palm_wxyz), self._object_name, mesh,
                None if mesh is None else _pose_mm(start.object_position_m, start.object_wxyz))
            _trim(self._layout, 16)
        return self._layout[key]

    # ------------------------------------------------------------ readouts

    def derived(self) -> dict[str, Any]:
        """Pulley ratio, free-closing ratio, stall forces, ejection verdict (studio.derived); cached."""
        d = self._design
        if d not in self._derived:
            self._derived[d] = derive(d)
            _trim(self._derived, 8)
        return self._derived[d]

    def printability(self, resolution: str = "print") -> dict[str, Any]:
        """Mass in PLA, bed fit and warnings per part (from the meshes, until cad.check lands)."""
        d = self._design
        parts = self.parts(resolution)
        count = {p: list(INSTANCES.values()).count(p) for p in parts}
        rows, warnings = [], []
        total_g = 0.0
        bed = np.array([d.bed_x_mm, d.bed_y_mm, d.bed_z_mm])
        for name, mesh in parts.items():
            vol_cm3 = float(mesh.volume) / 1000.0
            area_cm2 = float(mesh.area) / 100.0
            shell_cm3 = min(vol_cm3, area_cm2 * d.shell_thickness_mm / 10.0)
            mass_g = d.pla_density_g_per_cm3 * (shell_cm3 + d.infill_ratio * (vol_cm3 - shell_cm3))
            ext = np.sort(mesh.extents)
            fits = bool(np.all(ext <= np.sort(bed)))
            if not fits:
                warnings.append(f"{name} ({ext[2]:.0f} mm) does not fit the bed")
            if not mesh.is_watertight:
                warnings.append(f"{name} is not watertight")
            rows.append({"part": name, "count": count[name], "mass_g": mass_g, "fits_bed": fits,
                         "extents_mm": mesh.extents.tolist()})
            total_g += mass_g * count[name]
        return {"parts": rows, "total_mass_g": total_g, "fits_bed": all(r["fits_bed"] for r in rows),
                "warnings": warnings}

    # ------------------------------------------------------------ exports (bytes)

    def export_design(self, fmt: str = "toml") -> bytes:
        """The design file (TOML or JSON)."""
        return design_to_text(self._design, fmt).encode("utf-8")

    def export_stl_zip(self, resolution: str = "print") -> bytes:
        """A zip of one binary STL per printed part (mm)."""
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
            for name, mesh in self.parts(resolution).items():
                zf.writestr(f"{name}.stl", _stl_bytes(mesh))
        return buf.getvalue()

    # ------------------------------------------------------------ jobs

    @staticmethod
    def check_cancel(cancel: CancelFn | None, what: str) -> None:
        """Raise JobCancelled when the caller asked to stop."""
        if cancel is not None and cancel():
            raise JobCancelled(f"{what} was cancelled")

    def readout_text(self) -> str:
        """A Markdown readout of the derived quantities and printability of the current design."""
        return format_readout(self.derived(), self.printability())


def format_readout(derived: Mapping[str, Any], printability: Mapping[str, Any]) -> str:
    """Markdown for the readout panel (derived quantities, then printability)."""
    e = derived.get("ejection", {})
    lines = [
        "| quantity | value |",
        "|---|---|",
        f"| pulley ratio r₁/r₂ | {derived['pulley_ratio']:.3f} (paper 1.35) |",
        f"| free-closing dq₂/dq₁ | {derived['free_closing_ratio']:.3f} |",
        f"| stall tendon force | {derived['stall_tendon_force_n']:.1f} N ({derived['force_limited_by']}) |",
        f"| stall torque prox / dist | {derived['stall_torque_proximal_nmm']:.0f} / "
        f"{derived['stall_torque_distal_nmm']:.0f} N·mm |",
        f"| free closing time | {derived['free_closing_time_s']:.2f} s |",
        f"| ejection risk | **{e.get('verdict', '-')}** |",
        f"| PLA mass | {printability['total_mass_g']:.0f} g |",
        f"| fits the bed | {'yes' if printability['fits_bed'] else '**no**'} |",
    ]
    if e.get("reason"):
        lines.append(f"\n{e['reason']}")
    for w in printability.get("warnings", []):
        lines.append(f"\n⚠ {w}")
    return "\n".join(lines)


def _stl_bytes(mesh: trimesh.Trimesh) -> bytes:
    data = mesh.export(file_type="stl")
    if not isinstance(data, bytes):
        raise StudioError("trimesh did not return binary STL bytes")
    return data


def _changed_fields(a: GripperDesign, b: GripperDesign) -> tuple[str, ...]:
    return tuple(n for n in FIELD_SPECS if getattr(a, n) != getattr(b, n))


def _trim(cache: OrderedDict, size: int) -> None:
    while len(cache) > size:
        cache.popitem(last=False)
