"""The one typed state every part of a Session reads and writes, and what an edit returns."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import trimesh

from objects.household import HouseholdObject
from studio.cache import BoundedCache
from studio.cad_pool import CadPool
from studio.design import FIELD_SPECS, GripperDesign, design_from_mapping
from studio.errors import StudioError
from studio.grasp.pool import GraspPool
from studio.mechanism import FingerMechanism, MotorModel
from studio.optimise import AnnealResult
from studio.planar import PlanarClosing
from studio.session.jobs import CancelFn, check_cancel
from studio.session.replay import Replay, Run
from studio.session.store import DesignStore
from studio.session.views import Printability
from studio.study.run import StudyResult

#: The object a new tab starts with: the paper's hard case, an empty PET bottle.
DEFAULT_OBJECT = "pet_bottle_500ml_empty"

#: A design field's value as the panels and scripts give it.
FieldValue = bool | int | float | str

#: The derived quantities of a design (studio.derived.derive): plain numbers, strings and tables.
Derived = Mapping[str, object]


@dataclass(frozen=True)
class Change:
    """What an edit did: the design before and after and the fields that differ."""

    before: GripperDesign
    after: GripperDesign
    fields: tuple[str, ...]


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


def changed_fields(a: GripperDesign, b: GripperDesign) -> tuple[str, ...]:
    return tuple(n for n in FIELD_SPECS if getattr(a, n) != getattr(b, n))


def design_of(data: object, fallback: GripperDesign) -> GripperDesign:
    """The design recorded in a pool's metadata, else `fallback`."""
    return design_from_mapping(data) if isinstance(data, dict) else fallback


class SessionState:
    """The state of one studio tab; the Session's parts (history, artefacts, scene, simulation,
    grasps, optimisation) are mixins over it.

    Args:
        design: the starting design; None restores the autosaved design (or the default).
        store: where designs are autosaved and saved by name; None uses `default_designs_dir()`.
        autosave: write the current design to the store after every accepted edit (the server
            turns this off and calls `autosave_now()` once a slider settles).
        slot: the autosave slot (one per browser tab); None is the slot-less autosave of scripts.
        cad_pool: where parts missing from the cache are built (None: on the calling thread).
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
        self._derived: BoundedCache[GripperDesign, Derived] = BoundedCache(8)
        self._printability: BoundedCache[tuple[GripperDesign, str], Printability] = BoundedCache(8)
        self.preview_fraction = 0.0
        self._object_name: str | None = DEFAULT_OBJECT
        self._uploaded: dict[str, HouseholdObject] = {}
        #: How the gripper meets the object in a trial: "top" (pointing down) or "side".
        self.approach = "top"
        self._engine = "pybullet"
        self._runs: list[Run] = []
        self._replay: Replay | None = None
        self._comparison: list[dict[str, str]] | None = None
        self._pool: GraspPool | None = None
        self._optimum: AnnealResult | None = None
        self._study: StudyResult | None = None
        self._pool_objects: dict[str, HouseholdObject] = {}
        self._layout: BoundedCache[tuple[GripperDesign, str | None, str], Layout] = BoundedCache(16)

    @property
    def design(self) -> GripperDesign:
        """The current, always valid design."""
        return self._design

    @staticmethod
    def check_cancel(cancel: CancelFn | None, what: str) -> None:
        """Raise JobCancelledError when the caller asked to stop."""
        check_cancel(cancel, what)
