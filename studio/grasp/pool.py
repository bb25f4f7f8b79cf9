"""The grasp pool: planned grasps over many objects as arrays, with save/load and a summary (mm, object frames).

The pool is what the link-length optimisation maximises (paper eq. 17, Q = Σ volumes; only
force-closed grasps count, see `studio.grasp.quality`) and what the pulley-ratio regression reads
(the joint-angle history of every grasp and the mask of its free-motion samples).

Array layout (G grasps, C = 4 contact slots, H history samples):

* `object_index` (G,) into `object_names`; `object_T_gripper` (G, 4, 4);
* `contact_points_mm`, `contact_normals` (G, C, 3), padded with zeros after `num_contacts` (G,);
  `contact_finger`, `contact_link` (G, C) with 0/1 (link 0 = proximal) and -1 in the padding;
* `volume`, `epsilon`, `force_closure`, `friction_ratio` (G,);
* `q_final_rad` (G, 2 fingers, 2 joints); `q_history_rad` (G, H, 2, 2); `free_mask` (G, H, 2).
"""

from __future__ import annotations

import io
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from objects.library import get_object
from studio.design import GripperDesign, write_atomic
from studio.errors import GraspError
from studio.grasp.planner import Grasp, object_name, plan_grasps
from studio.grasp.quality import pool_quality
from studio.mechanisms import mechanism_name

#: Contact slots per grasp: proximal and distal on each finger.
MAX_CONTACTS = 4
#: Grasps per object in the paper's pool: 760 over 18 objects.
PAPER_GRASPS_PER_OBJECT = 42
#: The paper's pool size (§IV): `studio plan` asks each object for its share, rounded up.
PAPER_POOL_SIZE = 760
POOL_FORMAT_VERSION = 1

_ARRAYS = ("object_index", "object_T_gripper", "contact_points_mm", "contact_normals", "contact_finger",
           "contact_link", "num_contacts", "volume", "epsilon", "force_closure", "friction_ratio", "q_final_rad",
           "q_history_rad", "free_mask", "slice_axis", "approach_rad", "palm_gap_mm")


@dataclass(frozen=True)
class ObjectSummary:
    """Per-object statistics of a pool (volumes and epsilons over all that object's grasps)."""

    name: str
    num_grasps: int
    force_closed_ratio: float
    volume_mean: float
    volume_max: float
    epsilon_mean: float
    epsilon_max: float
    quality: float  # Q of this object's grasps (force-closed volumes summed)

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass(frozen=True, eq=False)
class GraspPool:
    """Planned grasps over objects, as arrays (layout in the module docstring)."""

    object_names: tuple[str, ...]
    object_index: np.ndarray
    object_T_gripper: np.ndarray
    contact_points_mm: np.ndarray
    contact_normals: np.ndarray
    contact_finger: np.ndarray
    contact_link: np.ndarray
    num_contacts: np.ndarray
    volume: np.ndarray
    epsilon: np.ndarray
    force_closure: np.ndarray
    friction_ratio: np.ndarray
    q_final_rad: np.ndarray
    q_history_rad: np.ndarray
    free_mask: np.ndarray
    slice_axis: np.ndarray
    approach_rad: np.ndarray
    palm_gap_mm: np.ndarray
    metadata: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.object_index)

    @classmethod
    def from_grasps(cls, grasps: Sequence[Grasp], object_names: Sequence[str] | None = None,
                    metadata: dict[str, Any] | None = None) -> GraspPool:
        """Pack grasps (from `plan_grasps`) into arrays; `object_names` fixes the name order."""
        names = list(object_names) if object_names is not None else list(dict.fromkeys(g.object_name
                                                                                      for g in grasps))
        lookup = {n: i for i, n in enumerate(names)}
        missing = sorted({g.object_name for g in grasps} - set(lookup))
        if missing:
            raise GraspError(f"grasps of objects not in object_names: {', '.join(missing)}")
        n = len(grasps)
        h = grasps[0].q_history_rad.shape[0] if grasps else 0
        pts = np.zeros((n, MAX_CONTACTS, 3))
        nrm = np.zeros((n, MAX_CONTACTS, 3))
        finger = np.full((n, MAX_CONTACTS), -1, dtype=np.int8)
        link = np.full((n, MAX_CONTACTS), -1, dtype=np.int8)
        count = np.zeros(n, dtype=np.int64)
        hist = np.zeros((n, h, 2, 2))
        free = np.zeros((n, h, 2), dtype=bool)
        for i, g in enumerate(grasps):
            k = g.num_contacts
            if k > MAX_CONTACTS:
                raise GraspError(f"grasp {i} has {k} contacts; a pool holds at most {MAX_CONTACTS}")
            pts[i, :k], nrm[i, :k] = g.contact_points_mm, g.contact_normals
            finger[i, :k], link[i, :k], count[i] = g.contact_finger, g.contact_link, k
            hist[i], free[i] = g.q_history_rad, g.free_mask

        def col(fn, dtype=float):
            return np.array([fn(g) for g in grasps], dtype=dtype)

        return cls(
            object_names=tuple(names), object_index=col(lambda g: lookup[g.object_name], np.int64),
            object_T_gripper=np.array([g.object_T_gripper for g in grasps]).reshape(n, 4, 4),
            contact_points_mm=pts, contact_normals=nrm, contact_finger=finger, contact_link=link,
            num_contacts=count, volume=col(lambda g: g.quality.volume),
            epsilon=col(lambda g: g.quality.epsilon), force_closure=col(lambda g: g.quality.force_closure, bool),
            friction_ratio=col(lambda g: g.friction_ratio),
            q_final_rad=np.array([g.q_final_rad for g in grasps]).reshape(n, 2, 2),
            q_history_rad=hist, free_mask=free, slice_axis=col(lambda g: g.slice_axis, np.int64),
            approach_rad=col(lambda g: g.approach_rad), palm_gap_mm=col(lambda g: g.palm_gap_mm),
            metadata=dict(metadata or {}),
        )

    # ------------------------------------------------------------------ queries

    def grasp_object_names(self) -> list[str]:
        """The object name of every grasp, in pool order."""
        return [self.object_names[i] for i in self.object_index]

    def total_quality(self) -> float:
        """Q = Σ volumes of the force-closed grasps (paper eq. 17)."""
        return pool_quality(self.volume, self.force_closure)

    def summary(self) -> list[ObjectSummary]:
        """One row per object in `object_names` (objects without grasps get zeros)."""
        rows = []
        for i, name in enumerate(self.object_names):
            sel = self.object_index == i
            k = int(sel.sum())
            v, e, fc = self.volume[sel], self.epsilon[sel], self.force_closure[sel]
            rows.append(ObjectSummary(
                name=name, num_grasps=k, force_closed_ratio=float(fc.mean()) if k else 0.0,
                volume_mean=float(v.mean()) if k else 0.0, volume_max=float(v.max()) if k else 0.0,
                epsilon_mean=float(e.mean()) if k else 0.0, epsilon_max=float(e.max()) if k else 0.0,
                quality=pool_quality(v, fc),
            ))
        return rows

    def free_motion_q_rad(self, *, exclude_stops: bool = True) -> np.ndarray:
        """Joint angles (M, 2) (proximal, distal) of every free-motion sample of every finger.

        Free motion is before any link of that finger touched the object. With `exclude_stops`,
        samples where a joint already sits at its flexion stop (from the pool's design) are left
        out too, since there the other joint moves alone and the pair says nothing about the
        pulley ratio.
        """
        q = self.q_history_rad.transpose(0, 2, 1, 3)  # (G, 2 fingers, H, 2 joints)
        mask = self.free_mask.transpose(0, 2, 1)
        samples = q[mask]
        design = self.metadata.get("design")
        if exclude_stops and design:
            limits = np.radians([design["proximal_joint_limit_deg"], design["distal_joint_limit_deg"]])
            samples = samples[np.all(samples < limits - 1e-9, axis=1)]
        return samples

    def contact_link_counts(self) -> dict[str, int]:
        """How many grasps touch with 2, 3 or 4 links, and how many use all four."""
        return {f"{k}_contacts": int((self.num_contacts == k).sum()) for k in range(1, MAX_CONTACTS + 1)}

    # ------------------------------------------------------------------ files

    def save(self, path: str | Path) -> Path:
        """Write an .npz (atomically: a reader sees the old file or the whole new one)."""
        buf = io.BytesIO()
        arrays = {name: getattr(self, name) for name in _ARRAYS}
        header = {"format_version": POOL_FORMAT_VERSION, "object_names": list(self.object_names),
                  "metadata": self.metadata}
        np.savez_compressed(buf, header=np.array(json.dumps(header)), **arrays)
        return write_atomic(path, buf.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> GraspPool:
        """Read a pool written by `save`."""
        p = Path(path)
        if not p.is_file():
            raise GraspError(f"grasp pool file {str(p)!r} does not exist")
        try:
            with np.load(p, allow_pickle=False) as data:
                header = json.loads(str(data["header"]))
                arrays = {name: data[name] for name in _ARRAYS}
        except (OSError, ValueError, KeyError) as exc:
            raise GraspError(f"{str(p)!r} is not a grasp pool file: {exc}") from None
        if header.get("format_version") != POOL_FORMAT_VERSION:
            raise GraspError(f"{str(p)!r}: pool format {header.get('format_version')!r} is not supported; "
                             f"expected {POOL_FORMAT_VERSION}")
        return cls(object_names=tuple(header["object_names"]), metadata=header.get("metadata", {}), **arrays)


def build_pool(design: GripperDesign, objects: Sequence[Any], per_object: int = PAPER_GRASPS_PER_OBJECT,
               seed: int = 0, progress: Callable[[int, int], None] | None = None, *,
               mechanism: str | None = None) -> GraspPool:
    """Plan `per_object` grasps on each object and pack them into a pool.

    Args:
        design: the gripper design.
        objects: `HouseholdObject`s, library names, or bare meshes (see `plan_grasps`).
        per_object: grasps wanted per object (an object that allows fewer gives fewer).
        seed: planner seed (each object draws from its own stream of this seed).
        progress: called as `progress(done, total)` after each object; may raise to cancel.
        mechanism: override the design's mechanism.
    """
    mechanism = mechanism_name(design, mechanism)
    targets = [_resolve(o) for o in objects]
    seen = [object_name(t) for t in targets]
    repeated = sorted({n for n in seen if seen.count(n) > 1})
    if repeated:
        raise GraspError(f"object names must be unique in a pool; repeated: {', '.join(repeated)} "
                         "(name bare meshes through mesh.metadata['name'])")
    grasps: list[Grasp] = []
    names: list[str] = []
    for i, obj in enumerate(targets):
        planned = plan_grasps(design, obj, num_grasps=per_object, seed=seed, mechanism=mechanism)
        names.append(object_name(obj))
        grasps.extend(planned)
        if progress is not None:
            progress(i + 1, len(targets))
    meta = {"design": design.to_dict(), "seed": int(seed), "per_object": int(per_object),
            "mechanism": mechanism or design.mechanism,
            # how each object was posed when planned ("upright" as the library gives it, "on_side")
            "object_poses": {object_name(t): str(getattr(t, "pose", "upright")) for t in targets}}
    return GraspPool.from_grasps(grasps, names, meta)


def _resolve(obj: Any) -> Any:
    if isinstance(obj, str):
        return get_object(obj)
    return obj
