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
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from cad.assembly import INSTANCES, assemble
from cad.part import PART_NAMES, Part, build_part, build_parts, part_is_built
from studio.cache import BoundedCache
from studio.cad_pool import CadPool
from studio.derived import derive
from studio.design import (
    FIELD_SPECS,
    GripperDesign,
    design_from_mapping,
    design_from_text,
    design_to_text,
    field_spec,
    load_design,
    write_atomic,
)
from studio.errors import DesignError, JobCancelledError, ObjectError, StudioError
from studio.files import remove_stale_temporaries, user_dir
from studio.mechanism import FingerMechanism, MotorModel
from studio.planar import PlanarClosing, close_against_outline
from studio.sim.trajectory import ENGINES as ENGINES  # light (numpy): the engines simulate may use

#: Environment variable that overrides where designs are autosaved and saved by name.
DESIGNS_DIR_ENV = "GRIPPER_STUDIO_DESIGNS_DIR"

#: File name (in the designs folder) of the autosaved last design of a session without a slot.
AUTOSAVE_NAME = "_autosave"

#: Folder (in the designs folder) of the per-tab autosave slots, one TOML file per slot.
AUTOSAVE_SLOTS_DIR = "_autosave_slots"

#: How many slot files the folder keeps; the oldest beyond this are removed.
MAX_AUTOSAVE_SLOTS = 64

_SLOT_RE = re.compile(r"^[A-Za-z0-9-]{1,64}$")

#: The physics trials (as in studio.sim.trial.TRIALS, which needs pybullet to import).
TRIALS: tuple[str, ...] = ("close", "lift", "pick_place")

#: Largest object mesh a user may upload.
MAX_UPLOAD_BYTES = 25 * 1024 * 1024

#: The object a new tab starts with: the paper's hard case, an empty PET bottle.
DEFAULT_OBJECT = "pet_bottle_500ml_empty"

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9 _.-]{0,63}$")

ProgressFn = Callable[[float, str], None]
CancelFn = Callable[[], bool]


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


# ---------------------------------------------------------------- replays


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
    trajectories: list[Any]
    skipped: tuple[str, ...] = ()

    def frame_at(self, t: float) -> int:
        """Index of the last frame at or before time t (clamped)."""
        return int(np.clip(np.searchsorted(self.t_s, t, side="right") - 1, 0, len(self.t_s) - 1))


@dataclass(frozen=True, eq=False)
class _Run:
    label: str
    design: GripperDesign
    object_mesh: trimesh.Trimesh
    trajectory: Any
    offset_mm: np.ndarray


def _arm_meshes_mm() -> dict[str, trimesh.Trimesh]:
    """The pick_place arm's link meshes (Trajectory body name -> mesh in mm, URDF link frame)."""
    from studio.sim.arm import arm_visual_meshes

    meshes = arm_visual_meshes()
    for mesh in meshes.values():
        mesh.apply_scale(1000.0)
    return meshes


def _build_replay(runs: list[_Run]) -> Replay:
    n = max(len(r.trajectory.t_s) for r in runs)
    keys: list[str] = []
    parts: dict[str, str] = {}
    meshes: dict[str, trimesh.Trimesh] = {}
    pos_cols: list[np.ndarray] = []
    rot_cols: list[np.ndarray] = []
    labels: list[tuple[str, np.ndarray]] = []
    skipped: list[str] = []
    arm: dict[str, trimesh.Trimesh] | None = None  # loaded on the first arm body (pick_place)
    t_s = max((r.trajectory.t_s for r in runs), key=len)
    for r in runs:
        tr = r.trajectory
        link_meshes = {name: part.link_mesh() for name, part in build_parts(r.design, "draft").items()}
        prefix = f"{r.label}/" if len(runs) > 1 else ""
        for b, body in enumerate(tr.body_names):
            if body == "object":
                mesh, part = r.object_mesh, "object"
            elif body in INSTANCES:
                part = INSTANCES[body]
                mesh = link_meshes[part]
            elif body.startswith("arm_") and body in (arm := arm if arm is not None else _arm_meshes_mm()):
                mesh, part = arm[body], "arm"
            else:
                skipped.append(body)
                continue
            key = prefix + body
            keys.append(key)
            parts[key] = part
            meshes[key] = mesh
            p = np.asarray(tr.positions_m[:, b], dtype=float) * 1000.0 + r.offset_mm
            q = np.asarray(tr.wxyz[:, b], dtype=float)
            pad = n - len(p)
            pos_cols.append(np.concatenate([p, np.repeat(p[-1:], pad, axis=0)]) if pad else p)
            rot_cols.append(np.concatenate([q, np.repeat(q[-1:], pad, axis=0)]) if pad else q)
        if len(runs) > 1:
            top = float(np.max(tr.positions_m[0, :, 2])) * 1000.0 + 40.0
            labels.append((r.label, r.offset_mm + np.array([0.0, 0.0, top])))
    return Replay(np.asarray(t_s, dtype=float), keys, parts, meshes, np.stack(pos_cols, axis=1),
                  np.stack(rot_cols, axis=1), labels, [r.trajectory for r in runs], tuple(dict.fromkeys(skipped)))


def trajectory_series(traj: Any) -> dict[str, tuple[list[str], np.ndarray]]:
    """The studio's plots of one trial: title -> (series labels, (T, S) values) against `traj.t_s`."""
    links = [f"finger {i} {j}" for i in (0, 1) for j in ("proximal", "distal")]
    T = len(traj.t_s)
    return {
        "Joint angles [deg]": (links, np.degrees(np.asarray(traj.q_rad).reshape(T, 4))),
        "Tendon force [N]": (["finger 0", "finger 1"], np.asarray(traj.tendon_force_n).reshape(T, 2)),
        "Contact force [N]": (links, np.asarray(traj.contact_force_n).reshape(T, 4)),
        "Hall sensors [deg]": (links, np.degrees(np.asarray(traj.sensor_q_rad).reshape(T, 4))),
    } | _sensor_contact_series(traj, links)


def _sensor_contact_series(traj: Any, links: list[str]) -> dict[str, tuple[list[str], np.ndarray]]:
    """Per link, 1 while it touches: the simulator's truth and the grasp estimator's belief."""
    from studio.detection import sensor_view, true_contacts

    view = sensor_view(traj)
    if view is None:
        return {}
    T = len(traj.t_s)
    truth, belief = true_contacts(traj).reshape(T, 4), view[1].reshape(T, 4)
    labels = [f"{n} {who}" for n in links for who in ("simulator", "sensors")]
    return {"Contacts: simulator vs sensors": (labels, np.stack([truth, belief], axis=2).reshape(T, 8) * 1.0)}


def format_outcome(traj: Any) -> str:
    """Markdown: the outcome of one trial, its reason and its scalar results."""
    meta = traj.metadata
    head = (f"**{traj.outcome}** — {meta.get('trial', '?')} trial, {meta.get('mechanism', '?')}, "
            f"{meta.get('object', '?')}")
    numbers = (meta.get("verdict") or {}).get("numbers") or {}
    shown = [f"{_NUMBER_LABELS[k]} {v:.3g}" for k, v in numbers.items() if v is not None and k in _NUMBER_LABELS]
    decided = ("\n\n*decided by:* " + ", ".join(shown)) if shown else ""
    check = meta.get("verify")
    if check:
        decided += "\n\n*checked at half the time step:* " + " / ".join(check.get("outcomes", []))
    grasp = meta.get("grasp")
    start = (f"\n\n*from planned grasp {grasp['index']}* (planner: {', '.join(grasp['planned_links'])})"
             if grasp else "")
    metrics = ", ".join(f"{k} {v:.3g}" for k, v in traj.metrics.items()
                        if isinstance(v, int | float) and k not in numbers)
    return (f"{head}\n\n{traj.reason}{decided}{start}" + (f"\n\n<small>{metrics}</small>" if metrics else "")
            + _sensor_verdict(traj))


#: The verdict's deciding numbers as the readout names them (studio.sim.outcome.Evidence).
_NUMBER_LABELS = {"squeeze_n_finger_0": "squeeze finger 0 [N]", "squeeze_n_finger_1": "squeeze finger 1 [N]",
                  "approach_displacement_mm": "moved along the approach (+ away from the palm) [mm]",
                  "displacement_mm": "moved [mm]", "contact_lost_s": "contact lost at [s]",
                  "lifted_mm": "lifted [mm]", "slip_mm": "slip in the palm [mm]"}


def _sensor_verdict(traj: Any) -> str:
    """Markdown: what the gripper's own sensors (the grasp estimator) make of the trial."""
    from studio.detection import sensor_view

    view = sensor_view(traj)
    if view is None:
        return ""
    v = view[0]
    agree = {True: "agrees with the simulator", False: "**disagrees** with the simulator", None: "not scored"}
    width = f", width {v['width_mm']:.0f} mm" if v["width_mm"] is not None else ""
    return f"\n\nSensors say **{v['outcome']}** ({agree[v['agrees']]}{width}): {v['reason']}"


@dataclass(frozen=True, eq=False)
class GraspView:
    """One planned grasp as the view shows it: the object at the origin, the gripper posed on it."""

    index: int
    object_name: str
    object_mesh: trimesh.Trimesh
    world_T_gripper: np.ndarray  # object frame (mm)
    poses: dict[str, np.ndarray]  # gripper_T_instance at the grasp's final joint angles
    contact_points_mm: np.ndarray  # (k, 3) object frame
    contact_normals: np.ndarray  # (k, 3) inward
    volume: float
    epsilon: float
    force_closure: bool


def format_grasp(view: GraspView, pool: Any) -> str:
    """Markdown: one grasp's quality and the pool's Q with its per-object summary."""
    fc = "force closure" if view.force_closure else "not force-closed"
    lines = [f"**Grasp {view.index + 1} of {len(pool)}** on {view.object_name}: {len(view.contact_points_mm)} "
             f"contacts, {fc}; volume **{view.volume:.4g}**, epsilon **{view.epsilon:.4g}**", "",
             f"Pool Q = Σ force-closed volumes = **{pool.total_quality():.4g}**", "",
             "| object | grasps | force-closed | mean volume | mean ε | Q |", "|---|---|---|---|---|---|"]
    # names with spaces, so that a long one wraps and the table fits the panel
    lines += [f"| {r.name.replace('_', ' ')} | {r.num_grasps} | {100 * r.force_closed_ratio:.0f}% | "
              f"{r.volume_mean:.3g} | {r.epsilon_mean:.3g} | {r.quality:.3g} |" for r in pool.summary()]
    return "\n".join(lines)


def format_optimum(result: Any) -> str:
    """Markdown: the best link lengths and Q of an annealing run, beside the seed's."""
    rows = ["| field | seed | best |", "|---|---|---|"]
    for name in result.fields:
        seed, best = getattr(result.seed_design, name), getattr(result.best_design, name)
        rows.append(f"| {name} | {seed:.1f} | **{best:.1f}** |")
    return (f"Best Q **{result.best_quality:.4g}** (seed {result.seed_quality:.4g}) after {result.iterations} "
            f"iterations, {result.num_evaluations} evaluations in {result.seconds:.1f} s.\n\n" + "\n".join(rows))


def _design_of(data: Any, fallback: GripperDesign) -> GripperDesign:
    return design_from_mapping(data) if isinstance(data, dict) else fallback


def format_comparison(rows: list[dict[str, str]]) -> str:
    """Markdown table of a comparison (mechanism, outcome, reason)."""
    lines = ["| mechanism | outcome | reason |", "|---|---|---|"]
    lines += [f"| {r['mechanism']} | **{r['outcome']}** | {r['reason']} |" for r in rows]
    return "\n".join(lines)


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
        slot: the autosave slot (one per browser tab); None is the slot-less autosave of scripts.
    """

    def __init__(self, design: GripperDesign | None = None, *, store: DesignStore | None = None,
                 autosave: bool = True, slot: str | None = None, cad_pool: CadPool | None = None) -> None:
        self.store = store if store is not None else DesignStore()
        #: where parts missing from the cache are built (None: on the calling thread)
        self.cad_pool = cad_pool
        self.autosave_enabled = autosave
        self.slot = None if slot is None else DesignStore.check_slot(slot)
        #: Messages for the user that arose outside a call (e.g. an unreadable autosave).
        self.notices: list[str] = []
        if design is None:
            try:
                design = self.store.load_autosave(self.slot)
            except StudioError as exc:
                self.notices.append(f"the autosaved design could not be restored: {exc}")
                design = None
        self._design = design if design is not None else GripperDesign()
        self._undo: list[GripperDesign] = []
        self._redo: list[GripperDesign] = []
        self._merge_key: str | None = None
        self._dirty = False
        self._closing: BoundedCache[tuple[FingerMechanism, MotorModel], PlanarClosing] = BoundedCache(8)
        self._derived: BoundedCache[GripperDesign, dict[str, Any]] = BoundedCache(8)
        self._printability: BoundedCache[tuple[GripperDesign, str], dict[str, Any]] = BoundedCache(8)
        self.preview_fraction = 0.0
        self._object_name: str | None = DEFAULT_OBJECT
        self._uploaded: dict[str, Any] = {}
        #: How the gripper meets the object in a trial: "top" (pointing down) or "side".
        self.approach = "top"
        self._engine = "pybullet"
        self._runs: list[_Run] = []
        self._replay: Replay | None = None
        self._comparison: list[dict[str, str]] | None = None
        self._pool: Any | None = None
        self._optimum: Any | None = None
        self._pool_objects: dict[str, Any] = {}
        self._layout: BoundedCache[tuple[GripperDesign, str | None, str], Layout] = BoundedCache(16)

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

    def attach_slot(self, slot: str, *, restore: bool) -> Change | None:
        """Autosave to `slot` from now on; with `restore`, start again from the design that slot holds.

        The restored design starts the history afresh (it is where the tab left off, not an edit).
        Returns the change when a design was restored, else None.
        """
        self.slot = DesignStore.check_slot(slot)
        if not restore:
            return None
        try:
            saved = self.store.load_autosave(self.slot)
        except StudioError as exc:
            self.notices.append(f"the autosaved design could not be restored: {exc}")
            return None
        if saved is None or saved == self._design:
            return None
        before, self._design = self._design, saved
        self._undo.clear()
        self._redo.clear()
        self._merge_key = None
        return Change(before, saved, _changed_fields(before, saved))

    def end_merge(self) -> None:
        """End the current run of merged edits: the next edit is its own undo step (a slider release)."""
        self._merge_key = None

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

    def mark_for_autosave(self) -> None:
        """The next `autosave_now()` writes the design even if it did not change (a new slot)."""
        self._dirty = True

    def autosave_now(self) -> bool:
        """Write the current design to the store's autosave if it changed; True when written."""
        if not self._dirty:
            return False
        self.store.autosave(self._design, self.slot)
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

    def load_design_text(self, text: str | bytes, fmt: str = "toml") -> Change:
        """Load a design from file contents (TOML or JSON), e.g. an uploaded design file.

        Raises:
            DesignError: whatever the contents (bad syntax, nesting, size, values), as `load_design`.
        """
        return self.set_design(design_from_text(text, fmt, source="uploaded design"))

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
        if self.cad_pool is not None:
            return self.cad_pool.build_parts(self._design, resolution)
        return build_parts(self._design, resolution)

    def build_next_part(self, resolution: str) -> str | None:
        """Build one part of the current design not built yet at `resolution`; its name, or None when all are.

        The server's settle calls it once per turn, so that an edit never waits for a whole print rebuild.
        """
        if self.cad_pool is not None:
            return self.cad_pool.build_next_part(self._design, resolution)
        for name in PART_NAMES:
            if not part_is_built(self._design, name, resolution):
                build_part(self._design, name, resolution)
                return name
        return None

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
        return self._closing.get_or_make(key, lambda: close_against_outline(d, None))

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
        """The library's objects, the user's imported ones, then the meshes uploaded in this session."""
        from objects.library import all_object_names

        known = all_object_names()
        return known + [n for n in self._uploaded if n not in known]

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
        return self._layout.latest()

    def layout(self) -> Layout:
        """Gripper and object poses at the start of a trial, for the current design and object; cached.

        Placing the object (its collision model) takes a few hundred ms, so the server calls this
        once a slider settles and shows `last_layout` while it moves.
        """
        from studio.sim.layout import start_layout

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
        from objects.importer import import_mesh, object_name
        from objects.library import all_object_names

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

    # ------------------------------------------------------------ simulation

    @property
    def engine(self) -> str:
        """The physics engine of simulate and compare: "pybullet" (default) or "mujoco"."""
        return self._engine

    @engine.setter
    def engine(self, name: str) -> None:
        if name not in ENGINES:
            raise StudioError(f"engine {name!r} is unknown; choose one of: {', '.join(ENGINES)}")
        self._engine = name

    def simulate(self, trial: str = "close", *, mechanism: str | None = None, seed: int = 0,
                 progress: Callable[[float], None] | None = None, cancel: CancelFn | None = None,
                 grasp: int | None = None, verify: bool = False) -> Any:
        """Run one physics trial of the current design on the current object; it becomes the replay.

        Args:
            trial: "close", "lift" or "pick_place" (see studio.sim.trial.run_trial).
            mechanism: tendon network to simulate (default: the design's).
            seed: placement jitter and sensor noise seed.
            progress: called with the fraction done (0..1).
            cancel: polled during the run; True raises JobCancelledError.
            grasp: start from grasp `grasp` of the planned pool (`pool`), on its object as planned,
                with the design the pool was planned with, instead of the approach preset.
            verify: rerun at half the time step; a changed outcome is `marginal`.

        Returns:
            The Trajectory.
        """
        from studio.sim.trial import run_trial

        design, obj, mesh, start = self._trial_setup("simulate", grasp)
        traj = run_trial(design, obj, trial, mechanism=mechanism, seed=seed, progress=progress,
                         cancel=cancel, approach=self.approach, start=start, verify=verify, engine=self._engine)
        self._runs = [_Run(traj.metadata.get("mechanism", ""), design, mesh, traj, np.zeros(3))]
        self._replay = _build_replay(self._runs)
        self._comparison = None
        return traj

    def _trial_setup(self, what: str, grasp: int | None) -> tuple[GripperDesign, Any, trimesh.Trimesh, Any]:
        """(design, object, object mesh in the replay's object frame, GraspStart or None) for a trial."""
        if grasp is None:
            obj = self._require_object(what)
            layout = self.layout()
            assert layout.object_mesh is not None
            return self._design, obj, layout.object_mesh, None
        from studio.sim.grasp_start import GraspStart

        pool = self._pool
        if pool is None or len(pool) == 0:
            raise StudioError(f"no planned grasp to {what}: plan grasps first")
        start = GraspStart.from_pool(pool, grasp, source="the planned pool")
        obj = self._pool_objects[start.object_name]
        return _design_of(pool.metadata.get("design"), self._design), obj, obj.mesh, start

    def compare(self, trial: str = "close", *, seed: int = 0, progress: Callable[[float], None] | None = None,
                cancel: CancelFn | None = None, grasp: int | None = None) -> list[dict[str, str]]:
        """Every mechanism on the current object (or from planned grasp `grasp`, see `simulate`), side by
        side along world x; rows of the outcome table."""
        from studio.design import MECHANISMS
        from studio.sim.trial import run_trial

        d, obj, mesh, start = self._trial_setup("compare", grasp)
        spacing = d.palm_width_mm + d.link_thickness_mm + 2 * d.distal_length_mm + 60.0
        runs, rows = [], []
        for i, mech in enumerate(MECHANISMS):
            self.check_cancel(cancel, "the comparison")

            def part_progress(f: float, i: int = i) -> None:
                if progress is not None:
                    progress((i + f) / len(MECHANISMS))

            traj = run_trial(d, obj, trial, mechanism=mech, seed=seed, progress=part_progress, cancel=cancel,
                             approach=self.approach, start=start, engine=self._engine)
            offset = np.array([(i - (len(MECHANISMS) - 1) / 2) * spacing, 0.0, 0.0])
            runs.append(_Run(mech, d, mesh, traj, offset))
            rows.append({"mechanism": mech, "outcome": traj.outcome, "reason": traj.reason})
        self._runs = runs
        self._replay = _build_replay(runs)
        self._comparison = rows
        return rows

    def _require_object(self, what: str) -> Any:
        obj = self.current_object
        if obj is None:
            raise ObjectError(f"choose an object to {what} on first; objects: {', '.join(self.object_names())}")
        return obj

    @property
    def replay(self) -> Replay | None:
        """The last simulation or comparison, ready to replay (None before the first)."""
        return self._replay

    def sensor_overlay(self) -> Any | None:
        """The grasp estimator's view of the replay beside the simulator's, frame by frame
        (`studio.sensing_replay.SensorOverlay`; None before a replay or for trials it does not read)."""
        from studio.sensing_replay import sensor_overlay

        return None if self._replay is None else sensor_overlay(self._replay)

    @staticmethod
    def arm_meshes() -> dict[str, trimesh.Trimesh]:
        """The pick_place arm's link meshes: Trajectory body name ("arm_link1", …) -> mesh in mm
        in that link's URDF frame (the frame the Trajectory poses)."""
        return _arm_meshes_mm()

    @property
    def last_trajectory(self) -> Any | None:
        """The Trajectory of the last simulation (the first mechanism's after a comparison)."""
        return self._runs[0].trajectory if self._runs else None

    @property
    def comparison(self) -> list[dict[str, str]] | None:
        return self._comparison

    def export_trajectory(self) -> bytes:
        """The last trajectory as .npz (studio.sim.trajectory format)."""
        import tempfile

        traj = self.last_trajectory
        if traj is None:
            raise StudioError("nothing to download yet: run a simulation first")
        with tempfile.TemporaryDirectory() as tmp:
            return traj.save(Path(tmp) / "trajectory.npz").read_bytes()

    # ------------------------------------------------------------ grasp quality

    def plan_grasps(self, num_grasps: int = 42, *, library: bool = False, seed: int = 0,
                    progress: Callable[[float], None] | None = None, cancel: CancelFn | None = None) -> Any:
        """Plan grasps with the object-slicing planner and score them (volume, epsilon, Q).

        Args:
            num_grasps: grasps per object (the paper: 760 over 18 objects, about 42 each).
            library: plan over every library object (the paper's pool) instead of the current one.
            seed: the planner's seed.
            progress: called with the fraction done; cancel: polled between objects.

        Returns:
            The GraspPool (studio.grasp.pool), also kept as `pool` for browsing.
        """
        from studio.grasp.planner import plan_grasps
        from studio.grasp.pool import GraspPool

        objs = self._library_objects() if library else [self._require_object("plan grasps")]
        grasps, names = [], []
        for i, obj in enumerate(objs):
            self.check_cancel(cancel, "grasp planning")
            grasps.extend(plan_grasps(self._design, obj, num_grasps=num_grasps, seed=seed))
            names.append(obj.name)
            if progress is not None:
                progress((i + 1) / len(objs))
        self._pool_objects = {o.name: o for o in objs}
        self._pool = GraspPool.from_grasps(grasps, names, {"design": self._design.to_dict(), "seed": seed})
        return self._pool

    def _library_objects(self) -> list[Any]:
        from objects.library import list_objects

        return list_objects()

    @property
    def pool(self) -> Any | None:
        """The last planned GraspPool (None before planning)."""
        return self._pool

    def grasp_view(self, index: int) -> GraspView:
        """What the 3-D view shows for grasp `index` of the pool (object frame = world, mm)."""
        pool = self._pool
        if pool is None or len(pool) == 0:
            raise StudioError("no grasps to show: plan grasps first")
        if not 0 <= index < len(pool):
            raise StudioError(f"grasp {index} does not exist; allowed: 0 to {len(pool) - 1}")
        design = _design_of(pool.metadata.get("design"), self._design)
        name = pool.object_names[pool.object_index[index]]
        k = int(pool.num_contacts[index])
        return GraspView(
            index=index, object_name=name, object_mesh=self._pool_objects[name].mesh,
            world_T_gripper=np.asarray(pool.object_T_gripper[index]),
            poses=assemble(design, pool.q_final_rad[index]),
            contact_points_mm=np.asarray(pool.contact_points_mm[index, :k]),
            contact_normals=np.asarray(pool.contact_normals[index, :k]),
            volume=float(pool.volume[index]), epsilon=float(pool.epsilon[index]),
            force_closure=bool(pool.force_closure[index]))

    # ------------------------------------------------------------ optimisation

    def optimise(self, iterations: int = 20, *, library: bool = False, per_object: int = 10, seed: int = 0,
                 progress: Callable[[Any], None] | None = None, cancel: CancelFn | None = None) -> Any:
        """Simulated annealing of the link lengths (studio.optimise.anneal), maximising the pool's Q.

        Args:
            iterations: proposals after the seed (the paper: 200).
            library: optimise over every library object (the paper) instead of the current one.
            per_object: grasps planned per object and candidate.
            seed: proposals, acceptance draws and the planner.
            progress: called with each AnnealStep as it completes.
            cancel: polled before each candidate; True raises JobCancelledError.

        Returns:
            The AnnealResult (kept as `optimum`; `use_optimum()` applies its best design).
        """
        from studio.optimise import anneal

        if library:
            objects: Any = "all"
        else:
            obj = self._require_object("optimise")
            if obj.name in self._uploaded:
                raise StudioError("the optimiser plans on library objects; choose one of the library's objects")
            objects = [obj.name]
        self._optimum = anneal(self._design, objects, iterations, seed, per_object=per_object, progress=progress,
                               cancel=cancel)
        return self._optimum

    @property
    def optimum(self) -> Any | None:
        return self._optimum

    def use_optimum(self) -> Change:
        """Apply the last optimisation's best design (an undo step)."""
        if self._optimum is None:
            raise StudioError("nothing to apply: run the optimiser first")
        return self.set_design(self._optimum.best_design)

    # ------------------------------------------------------------ readouts

    def derived(self) -> dict[str, Any]:
        """Pulley ratio, free-closing ratio, stall forces, ejection verdict (studio.derived); cached."""
        d = self._design
        return self._derived.get_or_make(d, lambda: derive(d))

    def printability(self, resolution: str = "draft") -> dict[str, Any]:
        """Print checks per part (cad.check): PLA mass, bed fit, watertightness; and the warnings; cached."""
        d = self._design
        return self._printability.get_or_make((d, resolution), lambda: printability_of(d, resolution))

    def check_collisions(self) -> str:
        """Whether fingers, palm and links collide anywhere over the joint range (cad.assembly)."""
        from cad.assembly import check_collisions

        return check_collisions(self._design).message()

    # ------------------------------------------------------------ exports (bytes)

    def export_design(self, fmt: str = "toml") -> bytes:
        """The design file (TOML or JSON)."""
        return design_to_text(self._design, fmt).encode("utf-8")

    def export_stl_zip(self, resolution: str = "print") -> bytes:
        """A zip of one binary STL per printed part (mm, print frame, flat face down)."""
        from cad.export import export_stl_bytes
        from cad.part import PART_NAMES

        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
            for name in PART_NAMES:
                zf.writestr(f"{name}.stl", export_stl_bytes(self._design, name, resolution))
        return buf.getvalue()

    def export_3mf(self, resolution: str = "print") -> tuple[str, bytes]:
        """(file name, bytes) of the 3MF plate with every printed part of one gripper (mm), or a zip of
        the plates when the parts need several beds."""
        from cad.export import export_3mf_download

        return export_3mf_download(self._design, resolution)

    def export_urdf_zip(self, resolution: str = "draft") -> bytes:
        """The URDF package (gripper.urdf, meshes/*.stl) as a zip."""
        from cad.export import export_urdf_files

        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
            for rel, data in export_urdf_files(self._design, resolution).items():
                zf.writestr(f"gripper_urdf/{rel}", data)
        return buf.getvalue()

    def export_bundle(self, resolution: str = "print") -> bytes:
        """Everything in one zip: STLs, 3MF, URDF package, BOM, print checks, design file."""
        from cad.export import export_zip_bytes

        return export_zip_bytes(self._design, resolution)

    # ------------------------------------------------------------ jobs

    @staticmethod
    def check_cancel(cancel: CancelFn | None, what: str) -> None:
        """Raise JobCancelledError when the caller asked to stop."""
        if cancel is not None and cancel():
            raise JobCancelledError(f"{what} was cancelled")

    def readout_text(self) -> str:
        """A Markdown readout of the derived quantities and printability of the current design."""
        return format_readout(self.derived(), self.printability())


def printability_of(design: GripperDesign, resolution: str = "draft") -> dict[str, Any]:
    """Print checks per part (cad.check): PLA mass, bed fit, watertightness; and the warnings."""
    from cad.check import PART_COUNTS, check_parts, total_printed_mass_g
    from cad.export import plate_layouts

    checks = check_parts(design, resolution)
    warnings = []
    for name, c in checks.items():
        if not c.fits_bed:
            warnings.append(f"{name} ({c.footprint_mm[1]:.0f} x {c.footprint_mm[0]:.0f} x {c.size_mm[2]:.0f} mm) "
                            "does not fit the print bed")
        if not (c.watertight and c.stl_watertight):
            warnings.append(f"{name} is not watertight")
        if c.status != "NoError":
            warnings.append(f"{name}: manifold status {c.status}")
    rows = [{"part": n, "count": PART_COUNTS[n], "mass_g": c.mass_g, "fits_bed": c.fits_bed,
             "size_mm": c.size_mm, "ok": c.ok} for n, c in checks.items()]
    fits = all(c.fits_bed for c in checks.values())
    plates = len(plate_layouts(design, resolution)) if fits else 0
    return {"parts": rows, "total_mass_g": total_printed_mass_g(checks), "fits_bed": fits,
            "plates": plates, "warnings": warnings}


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
        f"| ejection risk ({e.get('object', 'reference object')}) | **{e.get('verdict', '-')}** |",
        f"| PLA mass | {printability['total_mass_g']:.0f} g |",
        f"| fits the bed | {_plates_text(printability)} |",
    ]
    if e.get("reason"):
        lines.append(f"\nEjection check: {e['reason']}.")
    for w in printability.get("warnings", []):
        lines.append(f"\n⚠ {w}")
    return "\n".join(lines)


def _plates_text(printability: Mapping[str, Any]) -> str:
    if not printability["fits_bed"]:
        return "**no**"
    n = printability.get("plates", 1)
    return "yes" if n == 1 else f"yes, on {n} plates"


def _changed_fields(a: GripperDesign, b: GripperDesign) -> tuple[str, ...]:
    return tuple(n for n in FIELD_SPECS if getattr(a, n) != getattr(b, n))

