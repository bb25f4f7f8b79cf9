"""What every tab of one server shares: its settings (TabConfig), its counters (TabStats), the constants."""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Literal, Protocol

import viser

from studio.cad_pool import CadPool
from studio.design import GripperDesign
from studio.errors import StudioError
from studio.server.outbox import STUCK_S
from studio.server.player import Player
from studio.server.scene import StudioView
from studio.server.upload import UploadGuard
from studio.server.worker import FairGate
from studio.session import MAX_UPLOAD_BYTES, Change, DesignStore, Session

#: While a slider moves, meshes rebuild at draft (on a busy server, live) resolution; once no value
#: arrived for this long, they rebuild at print resolution (viser 1.1.1 sliders have no release event).
SETTLE_S = 0.3

NoteColor = Literal["blue", "green", "red", "yellow", "gray"]
NO_OBJECT = "(no object)"
#: A design file is a few KB of TOML or JSON.
MAX_DESIGN_FILE_BYTES = 1024 * 1024
PLOT_TITLES = ("Joint angles [deg]", "Tendon force [N]", "Contact force [N]", "Hall sensors [deg]")

#: The short jobs that take turns in the FairGate (edits, previews and the rebuilds after them).
INTERACTIVE_JOBS = ("edit", "settle", "preview", "history", "object", "grasp")


def help_text() -> str:
    """The Help tab's Markdown (studio/server/help.md, installed with the package)."""
    return resources.files("studio.server").joinpath("help.md").read_text(encoding="utf-8")


@dataclass
class TabConfig:
    """Settings shared by every tab of one server."""

    store: DesignStore
    settle_s: float = SETTLE_S
    max_upload_bytes: int = MAX_UPLOAD_BYTES
    #: The design a tab seen for the first time starts from; None: the most recent autosave of any tab.
    initial_design: GripperDesign | None = None
    #: Called when a tab takes its slot (the slot, the tab): any other tab holding it must take a new one.
    claim_slot: Callable[[str, object], None] = lambda _slot, _tab: None
    #: the turns of all tabs' interactive jobs (None: every tab's worker runs whenever it likes)
    gate: FairGate | None = None
    #: a client whose queued messages are not taken for this long is disconnected (studio.server.outbox)
    stuck_s: float = STUCK_S
    #: worker processes that build the tabs' parts (None: each tab builds on its own thread)
    cad_pool: CadPool | None = None
    #: a finished Fig. 13 study folder the Study tab loads at start (None: the tab's folder field decides)
    study_dir: Path | None = None

    def start_design(self) -> tuple[GripperDesign, str | None]:
        """The design a new tab starts from, and a notice when the autosave could not be read."""
        if self.initial_design is not None:
            return self.initial_design, None
        try:
            return self.store.load_latest_autosave() or GripperDesign(), None
        except StudioError as exc:
            return GripperDesign(), f"the autosaved design could not be restored: {exc}"


@dataclass
class TabStats:
    """Counters the tests and the benchmark read (server-side, per tab)."""

    #: Rebuilds while a slider moves (draft, or live while other tabs waited: `live_rebuilds` of them).
    drag_rebuilds: int = 0
    live_rebuilds: int = 0
    #: Rebuilds at print resolution (a settle, a whole-design change).
    print_rebuilds: int = 0
    edits_applied: int = 0
    edits_refused: int = 0
    #: Settles done (print rebuild, readout, autosave): what a test waits for instead of sleeping.
    settles: int = 0
    #: Settles given up part-way because a new edit arrived (it runs first; a new settle follows it).
    settles_yielded: int = 0
    #: The design as of the last settle.
    settled_design: GripperDesign | None = None
    #: (event received, mesh update queued) perf_counter pairs of the last edits.
    latencies: list[tuple[float, float]] = field(default_factory=list)


class TabHost(Protocol):
    """What a panel uses of its tab (studio.server.tab.StudioTab), so that no panel imports the tab."""

    session: Session
    client: viser.ClientHandle
    config: TabConfig
    view: StudioView
    uploads: UploadGuard
    player: Player
    cancel: threading.Event
    grasp_mode: bool

    def submit(self, key: str, fn: Callable[[], None]) -> None: ...

    def start_job(self, key: str, fn: Callable[[], None]) -> None: ...

    def notify(self, title: str, body: str, *, color: NoteColor = "blue") -> None: ...

    def show_layout(self) -> None: ...

    def after_design_change(self, change: Change | None, what: str) -> None: ...
