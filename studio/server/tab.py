"""StudioTab: one browser tab's GUI and 3-D view, wired to its own Session through one worker.

Thin by rule: every callback turns a GUI event into a Session call queued on the tab's worker;
the results are shown (meshes, poses, Markdown, notifications, downloads). Nothing is computed
here. GUI and scene are client-scoped, so tabs never see each other's changes. The Design tab and
the edit/settle cycle live here; the other tabs are panels (simulate_panel, grasps_panel,
optimise_panel, files_panel).

A slider edit rebuilds at draft resolution at once (latest wins); while other tabs wait for a turn
of the FairGate it rebuilds at the view-only "live" resolution instead (coarser circles, about 0.7
of the CPU), so that on a busy server every tab's drag is shown sooner. Once the slider rests for
`settle_s`, the settle builds the print-resolution parts one part per turn of the FairGate, then the
layout and the readout in turns of their own; an edit that arrives meanwhile goes first and the
settle starts over after it, so a settle holds up a drag by one step at most. A new tab's first
meshes and readout are such a settle too.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections.abc import Callable, Iterator
from typing import Any

import viser

from studio.errors import DesignError, JobCancelledError, StudioError
from studio.server.files_panel import FilesPanel
from studio.server.grasps_panel import GraspsPanel
from studio.server.identity import give_new_tab_id, new_tab_id, read_tab_id
from studio.server.optimise_panel import OptimisePanel
from studio.server.outbox import Outbox
from studio.server.panels import build_design_panels, sync_panels
from studio.server.scene import StudioView
from studio.server.simulate_panel import SimulatePanel
from studio.server.study_panel import StudyPanel
from studio.server.tab_config import (
    INTERACTIVE_JOBS,
    MAX_DESIGN_FILE_BYTES,
    NO_OBJECT,
    PLOT_TITLES,
    SETTLE_S,
    NoteColor,
    TabConfig,
    TabStats,
    help_text,
)
from studio.server.upload import UploadGuard
from studio.server.worker import SessionWorker
from studio.session import LIVE_RESOLUTION, Change, Session

__all__ = ["INTERACTIVE_JOBS", "MAX_DESIGN_FILE_BYTES", "NO_OBJECT", "PLOT_TITLES", "SETTLE_S", "StudioTab",
           "TabConfig", "TabStats", "help_text"]


class StudioTab:
    """The studio for one connected client.

    Args:
        server: the app's ViserServer (shared scene: grid and lights).
        client: this tab's handle; every GUI element and scene node of the tab hangs off it.
        config: the designs folder and timing settings.
    """

    def __init__(self, server: viser.ViserServer, client: viser.ClientHandle, config: TabConfig) -> None:
        self.server = server
        self.client = client
        self.config = config
        self.stats = TabStats()
        start, notice = config.start_design()
        self.session = Session(start, store=config.store, autosave=False, slot=new_tab_id(),
                               cad_pool=config.cad_pool)
        if notice:
            self.session.notices.append(notice)
        self.outbox = Outbox(client)
        self.worker = SessionWorker(f"studio-tab-{client.client_id}", self._on_job_error, config.gate,
                                    INTERACTIVE_JOBS, pace=lambda: self.outbox.wait_sent(config.stuck_s))
        self._lock = threading.Lock()
        self._pending: dict[str, Any] = {}
        self._pending_since: float | None = None
        self._steps: Iterator[str] = iter(())
        self._events = 0  # field events received (the settle gives way when it changes)
        self._settle_from = 0  # `_events` when the running settle started
        self._closed = False
        #: set by the Cancel button; long jobs poll it
        self.cancel = threading.Event()
        #: the view shows a planned grasp (an edit then re-poses the object layout)
        self.grasp_mode = False
        self.view = StudioView(client.scene)
        self.uploads = UploadGuard(client, lambda name, why: self.notify("Upload refused", f"{name}: {why}",
                                                                         color="red"))
        self._build_gui()
        #: Set once the browser tab's id (its autosave slot) is known and its design restored.
        self.identified = threading.Event()
        threading.Thread(target=self._identify, name=f"identify-{client.client_id}", daemon=True).start()
        # the first meshes and readout are a settle: one FairGate turn per step, so a tab that connects
        # holds up the others' drags one step at a time, not for its six print parts and placement at once
        self._steps = self._settle_steps()
        self.worker.submit("settle", self._settle_next)

    # ------------------------------------------------------------ GUI

    def _build_gui(self) -> None:
        gui = self.client.gui
        tabs = gui.add_tab_group()
        with tabs.add_tab("Design", viser.Icon.ADJUSTMENTS):
            self.readout = gui.add_markdown("*computing the readout…*")
            self.preview = gui.add_slider("Closing preview", min=0.0, max=1.0, step=0.01, initial_value=0.0,
                                          hint="close the fingers with the quasi-static closing law "
                                          "(no physics): 0 = open, 1 = end of the free closing")
            self.preview.on_update(lambda _e: self.submit("preview", self._show_preview))
            undo_redo = gui.add_button_group("History", ("Undo", "Redo", "Reset"))
            undo_redo.on_click(lambda e: self.submit("history", lambda: self._history(e.target.value)))
            self.fields = build_design_panels(gui, self.session.design, self._on_field)
            collide = gui.add_button("Check finger collisions", icon=viser.Icon.ALERT_TRIANGLE,
                                     hint="pose palm, knuckles and links over the joint range (takes a few s)")
            collide.on_click(lambda _e: self.submit("collisions", self._check_collisions))
            self.collisions = gui.add_markdown("")
        with tabs.add_tab("Simulate", viser.Icon.PLAYER_PLAY):
            self.sim = SimulatePanel(self, gui)
        self.player = self.sim.player
        with tabs.add_tab("Grasps", viser.Icon.HAND_GRAB):
            self.grasps = GraspsPanel(self, gui, self.sim)
        with tabs.add_tab("Optimise", viser.Icon.CHART_LINE):
            self.optimise = OptimisePanel(self, gui, self.sim)
        with tabs.add_tab("Study", viser.Icon.CHART_DOTS):
            self.study = StudyPanel(self, gui, self.sim)
        with tabs.add_tab("Files", viser.Icon.DOWNLOAD):
            self.files = FilesPanel(self, gui, self.sim)
        with tabs.add_tab("Help", viser.Icon.HELP):
            gui.add_markdown(help_text())

    # ------------------------------------------------------------ events (viser threads)

    def submit(self, key: str, fn: Callable[[], None]) -> None:
        """Queue a job on this tab's worker (latest wins per key); nothing once the tab closed."""
        if not self._closed:
            self.worker.submit(key, fn)

    def start_job(self, key: str, fn: Callable[[], None]) -> None:
        """Queue a long, cancellable job (the Cancel button's event is cleared first)."""
        self.cancel.clear()
        self.submit(key, fn)

    def _on_field(self, name: str, handle: Any) -> None:
        with self._lock:  # read under the lock: the last reader sees the latest value
            self._pending[name] = handle.value
            self._events += 1
            if self._pending_since is None:
                self._pending_since = time.perf_counter()
        self.submit("edit", self._apply_pending)
        self._arm_settle()

    def _arm_settle(self) -> None:
        if not self._closed:
            self.worker.submit_after("settle", self._settle, self.config.settle_s)

    # ------------------------------------------------------------ jobs (worker thread)

    def _edit_waiting(self) -> bool:
        with self._lock:
            return bool(self._pending)

    def _edits_since(self, count: int) -> bool:
        """Whether a field event arrived since `count` was read from `_events`."""
        with self._lock:
            return self._events != count

    def _apply_pending(self) -> None:
        with self._lock:
            changes, self._pending = self._pending, {}
            since, self._pending_since = self._pending_since, None
        if not changes:
            return
        key = next(iter(changes)) if len(changes) == 1 else None
        try:
            change = self.session.apply(changes, merge_key=key)
        except DesignError as exc:
            self.stats.edits_refused += 1
            sync_panels(self.fields, self.session.design, tuple(changes))
            self.notify("Change refused", str(exc), color="red")
            return
        if not change.fields:
            return
        self.stats.edits_applied += 1
        if not self.view.design_visible:
            self.player.show_design()
        if self.grasp_mode:
            self.show_layout()
        gate = self.config.gate
        self._rebuild(LIVE_RESOLUTION if gate is not None and gate.contended() else "draft")
        if since is not None:
            self.stats.latencies.append((since, time.perf_counter()))
            del self.stats.latencies[:-500]

    def _rebuild(self, resolution: str) -> None:
        if self._closed:
            return
        parts = self.session.parts(resolution)
        poses = self.session.preview_poses(self.preview.value)
        layout = self.session.last_layout if resolution != "print" else None
        layout = layout or self.session.layout()
        with self.client.atomic():
            self.view.gripper.set_meshes(parts, self.session.instances)
            self.view.gripper.set_poses(poses)
            self.view.set_layout(layout.world_T_gripper, layout.object_mesh, layout.world_T_object)
        self.client.flush()
        if resolution == "print":
            self.stats.print_rebuilds += 1
        else:
            self.stats.drag_rebuilds += 1
            self.stats.live_rebuilds += resolution == LIVE_RESOLUTION

    def _settle(self) -> None:
        if self.worker.is_busy("edit") or self._edit_waiting():
            self._arm_settle()
            return
        with self._lock:
            self._settle_from = self._events
        self._steps = self._settle_steps()
        self._settle_next()

    def _settle_next(self) -> None:
        """Run one step of the settle, and queue the next behind any edit that arrived meanwhile."""
        if self._edits_since(self._settle_from):  # the edit goes first and arms a new settle: drop this one
            self.stats.settles_yielded += 1
            return
        if next(self._steps, None) is not None:
            self.submit("settle", self._settle_next)

    def _settle_steps(self) -> Iterator[str]:
        """The settle, one FairGate turn per step: print parts one by one, the layout, the meshes, the readout."""
        while (name := self.session.build_next_part("print")) is not None:
            yield name
        self.session.layout()  # placing the object: a few hundred ms, then cached
        yield "layout"
        self.session.end_merge()
        self._rebuild("print")
        yield "meshes"
        self.session.derived()  # cached by design, as is printability: the readout below only formats
        yield "derived"
        self.session.printability()
        yield "printability"
        self._update_readout()
        self.session.autosave_now()
        self.files.refresh_saved()
        self.stats.settled_design = self.session.design
        self.stats.settles += 1

    def _show_preview(self) -> None:
        poses = self.session.preview_poses(self.preview.value)
        with self.client.atomic():
            self.view.gripper.set_poses(poses)

    def _update_readout(self) -> None:
        self.readout.content = self.session.readout_text()

    def _check_collisions(self) -> None:
        self.collisions.content = "*checking…*"
        self.collisions.content = self.session.check_collisions()

    def show_layout(self) -> None:
        """Show the design's own layout (gripper over the table, the chosen object), leaving a planned grasp."""
        layout = self.session.layout()
        poses = self.session.preview_poses(self.preview.value)
        self.player.show_design()
        with self.client.atomic():
            self.view.clear_grasp()
            self.view.set_layout(layout.world_T_gripper, layout.object_mesh, layout.world_T_object)
            self.view.gripper.set_poses(poses)
        self.grasp_mode = False

    def _identify(self) -> None:
        """(own thread) Ask the browser for the tab's id without holding up the first meshes."""
        try:
            slot, remembered = read_tab_id(self.client)
        except Exception:  # a tab that left meanwhile, or a broken client: it keeps the slot it started with
            self.identified.set()
            return
        self.submit("identify", lambda: self._adopt_slot(slot, remembered))

    def _adopt_slot(self, slot: str, remembered: bool) -> None:
        """Take the browser tab's own autosave slot; a tab seen before gets its last design back, unless
        the user has already edited in this tab (then the edits stay and go to that slot)."""
        try:
            # the newest connection holding an id keeps it: a reload connects before the old one is seen to
            # close (that can take the websocket's ping timeout); a duplicated browser tab's original moves
            self.config.claim_slot(slot, self)
            untouched = not self.session.can_undo
            change = self.session.attach_slot(slot, restore=remembered and untouched)
            if not untouched:
                self.session.mark_for_autosave()
                self.session.autosave_now()
            if change is not None:
                sync_panels(self.fields, self.session.design)
                self._rebuild("print")
                self._update_readout()
            for notice in self.session.notices:
                self.notify("Design not restored", notice, color="yellow")
            self.session.notices.clear()
        finally:
            self.identified.set()

    def take_new_slot(self) -> None:
        """Move to a slot of its own (another connection claimed this one), keeping the design there."""
        def move() -> None:
            self.session.attach_slot(give_new_tab_id(self.client), restore=False)
            self.session.mark_for_autosave()
            self.session.autosave_now()
        self.submit("new-slot", move)

    def after_design_change(self, change: Change | None, what: str) -> None:
        """Show a whole-design change (undo, load, open, the optimum): panels, print meshes, readout, autosave."""
        if change is None:
            self.notify(what, "nothing to do", color="gray")
            return
        sync_panels(self.fields, self.session.design)
        self._rebuild("print")
        self._update_readout()
        self.session.autosave_now()

    def _history(self, action: str) -> None:
        if action == "Undo":
            self.after_design_change(self.session.undo(), "Undo")
        elif action == "Redo":
            self.after_design_change(self.session.redo(), "Redo")
        else:
            self.after_design_change(self.session.reset(), "Reset")

    # ------------------------------------------------------------ feedback

    def notify(self, title: str, body: str, *, color: NoteColor = "blue") -> None:
        """A notification in this tab only; closes by itself."""
        if self._closed:
            return
        try:
            self.client.add_notification(title, body, auto_close_seconds=8.0, color=color)
        except Exception:  # the tab may have gone away mid-job
            traceback.print_exc()

    def _on_job_error(self, key: str, exc: BaseException) -> None:
        if isinstance(exc, JobCancelledError):
            self.notify("Cancelled", str(exc), color="gray")
        elif isinstance(exc, StudioError):
            self.notify("Could not do that", str(exc), color="red")
        else:
            traceback.print_exception(exc)
            self.notify(f"Internal error in {key.split(':')[0]}", f"{type(exc).__name__}: {exc}", color="red")

    def close(self) -> None:
        """Stop the worker, the player and timers (the tab's client handle is already gone)."""
        with self._lock:
            self._closed = True
        self.cancel.set()
        self.player.close()
        self.worker.close()
        try:
            self.session.autosave_now()
        except StudioError:
            traceback.print_exc()
