"""Session: the headless API behind one studio tab (design, undo/redo, cached artefacts, jobs, exports).

Synchronous by contract: every method runs to completion in the caller's thread and the class is
not thread-safe. The browser server runs one Session per tab on one worker thread. Lengths are mm
and poses are 4x4 `gripper_T_instance` transforms in mm, as in `cad/`; the server converts to the
3-D view's metres in one place. Nothing here imports viser.

The Session is one typed state (`state.SessionState`) and a part per concern over it: design and
history (`history`), artefacts and exports (`artefacts`), the object and start layout (`scene`),
simulation and replays (`simulation`, `replay`), grasps (`grasps`) and optimisation
(`optimisation`); `views` formats their results, `store` is the designs folder, `jobs` the
progress and cancel callbacks.
"""

from __future__ import annotations

from cad.primitive import LIVE_RESOLUTION as LIVE_RESOLUTION
from studio.session.artefacts import ArtefactsPart
from studio.session.artefacts import printability_of as printability_of
from studio.session.grasps import GraspsPart
from studio.session.jobs import CancelFn as CancelFn
from studio.session.jobs import ProgressFn as ProgressFn
from studio.session.optimisation import OptimisationPart
from studio.session.replay import Replay as Replay
from studio.session.replay import Run as _Run
from studio.session.replay import build_replay as _build_replay
from studio.session.scene import MAX_UPLOAD_BYTES as MAX_UPLOAD_BYTES
from studio.session.simulation import SimulationPart
from studio.session.state import DEFAULT_OBJECT as DEFAULT_OBJECT
from studio.session.state import Change as Change
from studio.session.state import Layout as Layout
from studio.session.store import AUTOSAVE_NAME as AUTOSAVE_NAME
from studio.session.store import AUTOSAVE_SLOTS_DIR as AUTOSAVE_SLOTS_DIR
from studio.session.store import DESIGNS_DIR_ENV as DESIGNS_DIR_ENV
from studio.session.store import MAX_AUTOSAVE_SLOTS as MAX_AUTOSAVE_SLOTS
from studio.session.store import DesignStore as DesignStore
from studio.session.store import default_designs_dir as default_designs_dir
from studio.session.study import StudyPart
from studio.session.views import GraspView as GraspView
from studio.session.views import format_comparison as format_comparison
from studio.session.views import format_grasp as format_grasp
from studio.session.views import format_optimum as format_optimum
from studio.session.views import format_outcome as format_outcome
from studio.session.views import format_readout as format_readout
from studio.session.views import trajectory_series as trajectory_series
from studio.sim.trajectory import ENGINES as ENGINES
from studio.sim.trial import TRIALS as TRIALS


class Session(StudyPart, OptimisationPart, SimulationPart, GraspsPart, ArtefactsPart):
    """One studio tab's state and every action the tab can take, without a browser.

    Its arguments are SessionState's (design, store, autosave, slot, cad_pool); each part's methods
    are documented in its module (history, artefacts, scene, simulation, grasps, optimisation).
    """


__all__ = [
    "AUTOSAVE_NAME", "AUTOSAVE_SLOTS_DIR", "DEFAULT_OBJECT", "DESIGNS_DIR_ENV", "ENGINES", "MAX_AUTOSAVE_SLOTS",
    "MAX_UPLOAD_BYTES", "TRIALS", "CancelFn", "Change", "DesignStore", "GraspView", "Layout", "ProgressFn", "Replay",
    "Session", "_Run", "_build_replay", "default_designs_dir", "format_comparison", "format_grasp",
    "format_optimum", "format_outcome", "format_readout", "printability_of", "trajectory_series",
]
