"""StudioTab: one browser tab's GUI and 3-D view, wired to its own Session through one worker.

Thin by rule: every callback turns a GUI event into a Session call queued on the tab's worker;
the results are shown (meshes, poses, Markdown, notifications, downloads). Nothing is computed
here. GUI and scene are client-scoped, so tabs never see each other's changes.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
import viser

from studio.design import GripperDesign
from studio.errors import DesignError, JobCancelledError, StudioError
from studio.server.identity import give_new_tab_id, new_tab_id, read_tab_id
from studio.server.outbox import STUCK_S, Outbox
from studio.server.panels import build_design_panels, sync_panels
from studio.server.player import Player
from studio.server.plots import TrajectoryPlots
from studio.server.replay import replay_html
from studio.server.scene import StudioView
from studio.server.upload import UploadGuard
from studio.server.worker import FairGate, SessionWorker
from studio.session import (
    ENGINES,
    MAX_UPLOAD_BYTES,
    TRIALS,
    Change,
    DesignStore,
    Session,
    format_comparison,
    format_grasp,
    format_optimum,
    format_outcome,
    trajectory_series,
)

#: While a slider moves, meshes rebuild at draft resolution; once no value arrived for this long,
#: they rebuild at print resolution (viser 1.1.1 sliders have no release event).
SETTLE_S = 0.3

NoteColor = Literal["blue", "green", "red", "yellow", "gray"]
NO_OBJECT = "(no object)"
#: A design file is a few KB of TOML or JSON.
MAX_DESIGN_FILE_BYTES = 1024 * 1024


def help_text() -> str:
    """The Help tab's Markdown (studio/server/help.md, installed with the package)."""
    return resources.files("studio.server").joinpath("help.md").read_text(encoding="utf-8")
PLOT_TITLES = ("Joint angles [deg]", "Tendon force [N]", "Contact force [N]", "Hall sensors [deg]")


@dataclass
class TabConfig:
    """Settings shared by every tab of one server."""

    store: DesignStore
    settle_s: float = SETTLE_S
    max_upload_bytes: int = MAX_UPLOAD_BYTES
    #: The design a tab seen for the first time starts from; None: the most recent autosave of any tab.
    initial_design: GripperDesign | None = None
    #: Called when a tab takes its slot: any other tab holding that slot must take a new one.
    claim_slot: Callable[[str, StudioTab], None] = lambda _slot, _tab: None
    #: the turns of all tabs' interactive jobs (None: every tab's worker runs whenever it likes)
    gate: FairGate | None = None
    #: a client whose queued messages are not taken for this long is disconnected (studio.server.outbox)
    stuck_s: float = STUCK_S

    def start_design(self) -> tuple[GripperDesign, str | None]:
        """The design a new tab starts from, and a notice when the autosave could not be read."""
        if self.initial_design is not None:
            return self.initial_design, None
        try:
            return self.store.load_latest_autosave() or GripperDesign(), None
        except StudioError as exc:
            return GripperDesign(), f"the autosaved design could not be restored: {exc}"


#: The short jobs that take turns in the FairGate (edits, previews and the rebuilds after them).
INTERACTIVE_JOBS = ("edit", "settle", "preview", "rebuild", "readout", "history", "object", "grasp")


@dataclass
class TabStats:
    """Counters the tests and the benchmark read (server-side, per tab)."""

    draft_rebuilds: int = 0
    print_rebuilds: int = 0
    edits_applied: int = 0
    edits_refused: int = 0
    #: Settles done (print rebuild, readout, autosave): what a test waits for instead of sleeping.
    settles: int = 0
    #: The design as of the last settle.
    settled_design: GripperDesign | None = None
    #: (event received, mesh update queued) perf_counter pairs of the last edits.
    latencies: list[tuple[float, float]] = field(default_factory=list)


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
        self.session = Session(start, store=config.store, autosave=False, slot=new_tab_id())
        if notice:
            self.session.notices.append(notice)
        self.outbox = Outbox(client)
        self.worker = SessionWorker(f"studio-tab-{client.client_id}", self._on_job_error, config.gate,
                                    INTERACTIVE_JOBS, pace=lambda: self.outbox.wait_sent(config.stuck_s))
        self._lock = threading.Lock()
        self._pending: dict[str, Any] = {}
        self._pending_since: float | None = None
        self._closed = False
        self._cancel = threading.Event()
        self._grasp_mode = False
        self.view = StudioView(client.scene)
        self.uploads = UploadGuard(client, lambda name, why: self.notify("Upload refused", f"{name}: {why}",
                                                                         color="red"))
        self._build_gui()
        #: Set once the browser tab's id (its autosave slot) is known and its design restored.
        self.identified = threading.Event()
        threading.Thread(target=self._identify, name=f"identify-{client.client_id}", daemon=True).start()
        self.worker.submit("rebuild", lambda: self._rebuild("print"))
        self.worker.submit("readout", self._update_readout)

    # ------------------------------------------------------------ GUI

    def _build_gui(self) -> None:
        gui = self.client.gui
        tabs = gui.add_tab_group()
        with tabs.add_tab("Design", viser.Icon.ADJUSTMENTS):
            self.readout = gui.add_markdown("*computing the readout…*")
            self.preview = gui.add_slider("Closing preview", min=0.0, max=1.0, step=0.01, initial_value=0.0,
                                          hint="close the fingers with the quasi-static closing law "
                                          "(no physics): 0 = open, 1 = end of the free closing")
            self.preview.on_update(lambda _e: self._submit("preview", self._show_preview))
            undo_redo = gui.add_button_group("History", ("Undo", "Redo", "Reset"))
            undo_redo.on_click(lambda e: self._submit("history", lambda: self._history(e.target.value)))
            self.fields = build_design_panels(gui, self.session.design, self._on_field)
            collide = gui.add_button("Check finger collisions", icon=viser.Icon.ALERT_TRIANGLE,
                                     hint="pose palm, knuckles and links over the joint range (takes a few s)")
            collide.on_click(lambda _e: self._submit("collisions", self._check_collisions))
            self.collisions = gui.add_markdown("")
        with tabs.add_tab("Simulate", viser.Icon.PLAYER_PLAY):
            self._build_simulate(gui)
        with tabs.add_tab("Grasps", viser.Icon.HAND_GRAB):
            self._build_grasps(gui)
        with tabs.add_tab("Optimise", viser.Icon.CHART_LINE):
            self._build_optimise(gui)
        with tabs.add_tab("Files", viser.Icon.DOWNLOAD):
            self._build_files(gui)
        with tabs.add_tab("Help", viser.Icon.HELP):
            gui.add_markdown(help_text())

    def _build_optimise(self, gui: viser.GuiApi) -> None:
        self.opt_iterations: Any = gui.add_slider("Iterations", min=1, max=200, step=1, initial_value=20,
                                                  hint="proposals after the seed (the paper: 200)")
        self.opt_scope: Any = gui.add_dropdown("Objects", ("this object", "the library"), initial_value="this object")
        self.opt_grasps: Any = gui.add_slider("Grasps per object and candidate", min=1, max=42, step=1,
                                              initial_value=10)
        self.opt_button = gui.add_button("Optimise link lengths", icon=viser.Icon.CHART_LINE, color="orange")
        self.opt_button.on_click(lambda _e: self._start_job("optimise", self._optimise))
        self.opt_progress: Any = gui.add_progress_bar(0.0, animated=True, visible=False)
        self.opt_plot: Any = gui.add_uplot(
            (np.zeros(1), np.zeros(1), np.zeros(1)),
            series=({"label": "iteration"}, {"label": "best Q", "stroke": "#e8743b", "width": 2},
                    {"label": "candidate Q", "stroke": "#3b7dd8", "width": 1}),
            scales={"x": {"time": False}}, axes=({"label": "iteration"}, {}), title="Convergence", height=180,
            visible=False)
        self.opt_info = gui.add_markdown("*Simulated annealing of knuckle, proximal and distal length "
                                         "(paper §III-B), maximising Q over the grasp pool.*")
        self.opt_use = gui.add_button("Use the best design", icon=viser.Icon.CHECK, disabled=True)
        self.opt_use.on_click(lambda _e: self._submit(
            "history", lambda: self._after_design_change(self.session.use_optimum(), "Use the best design")))

    def _build_grasps(self, gui: viser.GuiApi) -> None:
        self.grasps_per_object: Any = gui.add_slider("Grasps per object", min=1, max=100, step=1, initial_value=42)
        self.plan_button = gui.add_button("Plan grasps on this object", icon=viser.Icon.HAND_GRAB)
        self.plan_button.on_click(lambda _e: self._start_job("plan", lambda: self._plan(False)))
        self.pool_button = gui.add_button("Plan the library pool", icon=viser.Icon.DATABASE,
                                          hint="every library object (the paper's pool: 760 grasps over 18)")
        self.pool_button.on_click(lambda _e: self._start_job("plan", lambda: self._plan(True)))
        self.grasp_progress: Any = gui.add_progress_bar(0.0, animated=True, visible=False)
        self.grasp_index: Any = gui.add_slider("Grasp", min=1, max=2, step=1, initial_value=1, disabled=True)
        self.grasp_index.on_update(lambda _e: self._submit("grasp", self._show_grasp))
        self.grasp_trial: Any = gui.add_dropdown("Grasp trial", ("lift", "close"), initial_value="lift",
                                                 hint="close: motor to stall; lift: then lift 100 mm and shake")
        self.grasp_sim_button = gui.add_button("Simulate this grasp", icon=viser.Icon.PLAYER_PLAY, color="orange",
                                               disabled=True, hint="start the physics at this planned pose; "
                                               "the replay plays in the Simulate tab's player")
        self.grasp_sim_button.on_click(lambda _e: self._start_job("simulate", lambda: self._simulate_grasp(False)))
        self.grasp_compare_button = gui.add_button("Compare mechanisms from this grasp",
                                                   icon=viser.Icon.LAYOUT_COLUMNS, disabled=True)
        self.grasp_compare_button.on_click(lambda _e: self._start_job("compare", lambda: self._simulate_grasp(True)))
        self.grasp_outcome = gui.add_markdown("")
        back = gui.add_button("Show the design", icon=viser.Icon.PENCIL)
        back.on_click(lambda _e: self._submit("object", self._show_layout))
        self.grasp_info = gui.add_markdown("*Plan grasps to see each grasp's volume and epsilon and the pool's Q.*")

    def _build_simulate(self, gui: viser.GuiApi) -> None:
        with gui.add_folder("Object"):
            names = self.session.object_names()
            current = self.session.object_name or NO_OBJECT
            self.object_choice: Any = gui.add_dropdown("Object", (NO_OBJECT, *names), initial_value=current)
            self.object_choice.on_update(lambda _e: self._submit("object", self._select_object))
            self.object_upload = gui.add_upload_button(
                "Upload object mesh", icon=viser.Icon.UPLOAD, mime_type=".stl,.obj,.ply,.glb",
                hint=f"STL, OBJ, PLY or GLB up to {self.config.max_upload_bytes // (1024 * 1024)} MB")
            self.object_upload.on_upload(self._on_object_upload)
            self.uploads.limit(self.object_upload, self.config.max_upload_bytes)
            self.approach: Any = gui.add_dropdown("Approach", ("top", "side"), initial_value=self.session.approach,
                                                  hint="top: pointing down (tall objects lie on their side); "
                                                  "side: horizontal, the object standing")
            self.approach.on_update(lambda _e: self._submit("object", self._select_object))
        with gui.add_folder("Physics"):
            self.trial: Any = gui.add_dropdown("Trial", TRIALS, initial_value="close")
            self.engine: Any = gui.add_dropdown("Engine", ENGINES, initial_value=self.session.engine,
                                                hint="pybullet (default) or MuJoCo (native tendons, faster; "
                                                "close and lift)")
            self.engine.on_update(lambda _e: self._submit("engine", self._select_engine))
            self.simulate_button = gui.add_button("Simulate", icon=viser.Icon.PLAYER_PLAY, color="orange")
            self.simulate_button.on_click(lambda _e: self._start_job("simulate", self._simulate))
            self.compare_button = gui.add_button("Compare mechanisms", icon=viser.Icon.LAYOUT_COLUMNS,
                                                 hint="every mechanism on this object, side by side")
            self.compare_button.on_click(lambda _e: self._start_job("compare", self._compare))
            self.cancel_button = gui.add_button("Cancel", icon=viser.Icon.X, disabled=True)
            self.cancel_button.on_click(lambda _e: self._cancel.set())
            self.progress: Any = gui.add_progress_bar(0.0, animated=True, visible=False)
            self.outcome = gui.add_markdown("")
        with gui.add_folder("Replay"):
            self.player = Player(self.client, self.view, self._on_replay_time)
        self.plots = TrajectoryPlots(gui, PLOT_TITLES)

    def _build_files(self, gui: viser.GuiApi) -> None:
        with gui.add_folder("Download"):
            for label, job in (
                ("Download STL (zip)", lambda: ("gripper_stl.zip", self.session.export_stl_zip())),
                ("Download 3MF plate", self.session.export_3mf),
                ("Download URDF package", lambda: ("gripper_urdf.zip", self.session.export_urdf_zip())),
                ("Download everything (zip)", lambda: ("gripper_bundle.zip", self.session.export_bundle())),
                ("Download design (TOML)", lambda: ("gripper_design.toml", self.session.export_design())),
                ("Download replay (HTML)", self._replay_page),
                ("Download trajectory (npz)", lambda: ("trajectory.npz", self.session.export_trajectory())),
            ):
                b = gui.add_button(label, icon=viser.Icon.DOWNLOAD)
                b.on_click(self._download_handler(label, job))
        with gui.add_folder("Save and load"):
            self.save_name = gui.add_text("Design name", initial_value="my gripper")
            save = gui.add_button("Save design", icon=viser.Icon.DEVICE_FLOPPY)
            save.on_click(lambda _e: self._submit("save", self._save_named))
            names = self.session.saved_names()
            self.saved: Any = gui.add_dropdown("Saved designs", tuple(names) or ("(none)",),
                                          initial_value=names[0] if names else "(none)")
            load = gui.add_button("Load design", icon=viser.Icon.FOLDER_OPEN)
            load.on_click(lambda _e: self._submit("load", self._load_named))
            up = gui.add_upload_button("Open design file", icon=viser.Icon.UPLOAD, mime_type=".toml,.json")
            up.on_upload(self._on_design_upload)
            self.uploads.limit(up, MAX_DESIGN_FILE_BYTES)

    # ------------------------------------------------------------ events (viser threads)

    def _submit(self, key: str, fn: Callable[[], None]) -> None:
        if not self._closed:
            self.worker.submit(key, fn)

    def _on_field(self, name: str, handle: Any) -> None:
        with self._lock:  # read under the lock: the last reader sees the latest value
            self._pending[name] = handle.value
            if self._pending_since is None:
                self._pending_since = time.perf_counter()
        self._submit("edit", self._apply_pending)
        self._arm_settle()

    def _arm_settle(self) -> None:
        if not self._closed:
            self.worker.submit_after("settle", self._settle, self.config.settle_s)

    # ------------------------------------------------------------ jobs (worker thread)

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
        if self._grasp_mode:
            self._show_layout()
        self._rebuild("draft")
        if since is not None:
            self.stats.latencies.append((since, time.perf_counter()))
            del self.stats.latencies[:-500]

    def _rebuild(self, resolution: str) -> None:
        if self._closed:
            return
        parts = self.session.parts(resolution)
        poses = self.session.preview_poses(self.preview.value)
        layout = self.session.last_layout if resolution == "draft" else None
        layout = layout or self.session.layout()
        with self.client.atomic():
            self.view.gripper.set_meshes(parts, self.session.instances)
            self.view.gripper.set_poses(poses)
            self.view.set_layout(layout.world_T_gripper, layout.object_mesh, layout.world_T_object)
        self.client.flush()
        if resolution == "draft":
            self.stats.draft_rebuilds += 1
        else:
            self.stats.print_rebuilds += 1

    def _settle(self) -> None:
        if self.worker.is_busy("edit"):
            self._arm_settle()
            return
        self.session.end_merge()
        self._rebuild("print")
        self._update_readout()
        self.session.autosave_now()
        self._refresh_saved()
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

    # ------------------------------------------------------------ objects and simulation

    def _select_object(self) -> None:
        name = self.object_choice.value
        self.session.approach = self.approach.value
        self.session.select_object(None if name == NO_OBJECT else name)
        self._show_layout()

    def _show_layout(self) -> None:
        layout = self.session.layout()
        poses = self.session.preview_poses(self.preview.value)
        self.player.show_design()
        with self.client.atomic():
            self.view.clear_grasp()
            self.view.set_layout(layout.world_T_gripper, layout.object_mesh, layout.world_T_object)
            self.view.gripper.set_poses(poses)
        self._grasp_mode = False

    def _on_object_upload(self, event: Any) -> None:
        upload = UploadGuard.release(event.target)
        if len(upload.content) > self.config.max_upload_bytes:
            self.notify("Upload refused", f"{upload.name}: {len(upload.content) / 1e6:.1f} MB is over the "
                        f"{self.config.max_upload_bytes / 1e6:.0f} MB limit", color="red")
            return
        self._submit("upload", lambda: self._import_object(upload.name, upload.content))

    def _import_object(self, filename: str, content: bytes) -> None:
        messages = self.session.upload_object(filename, content)
        self.object_choice.options = (NO_OBJECT, *self.session.object_names())
        self.object_choice.value = self.session.object_name  # queues an "object" job: shows the layout
        self.notify(f"Imported {filename}", "; ".join(messages) or "the mesh imported as it was",
                    color="green")

    def _optimise(self) -> None:
        history: list[Any] = []

        def step(st: Any) -> None:
            history.append(st)
            self.opt_progress.value = round(100.0 * (st.iteration + 1) / (st.iterations + 1), 1)
            it = np.array([h.iteration for h in history], dtype=float)
            self.opt_plot.data = (it, np.array([h.best_quality for h in history]),
                                  np.array([h.quality for h in history]))
            self.opt_plot.visible = True

        library = self.opt_scope.value == "the library"
        result = self._run_with_progress(
            "optimising", lambda _p, cancel: self.session.optimise(
                int(self.opt_iterations.value), library=library, per_object=int(self.opt_grasps.value),
                progress=step, cancel=cancel),
            buttons=(self.opt_button,), bar=self.opt_progress, text=self.opt_info)
        self.opt_info.content = format_optimum(result)
        self.opt_use.disabled = False
        self.notify("Optimisation done", f"best Q {result.best_quality:.4g}", color="green")

    def _plan(self, library: bool) -> None:
        n = int(self.grasps_per_object.value)
        pool = self._run_with_progress(
            "planning grasps", lambda progress, cancel: self.session.plan_grasps(
                n, library=library, progress=progress, cancel=cancel),
            buttons=(self.plan_button, self.pool_button), bar=self.grasp_progress, text=self.grasp_info)
        if len(pool) == 0:
            self.grasp_info.content = "No feasible grasp: the object does not fit this gripper's aperture."
            self.grasp_index.disabled = True
            self.grasp_sim_button.disabled = self.grasp_compare_button.disabled = True
            return
        self.grasp_index.max = max(len(pool), 2)
        self.grasp_index.disabled = False
        self.grasp_sim_button.disabled = self.grasp_compare_button.disabled = False
        if self.grasp_index.value != 1:
            self.grasp_index.value = 1  # queues a "grasp" job
        else:
            self._show_grasp()
        self.notify("Grasps planned", f"{len(pool)} grasps, Q = {pool.total_quality():.4g}", color="green")

    def _show_grasp(self) -> None:
        pool = self.session.pool
        if pool is None or len(pool) == 0:
            return
        index = min(int(self.grasp_index.value), len(pool)) - 1
        g = self.session.grasp_view(index)
        self.player.show_design()
        with self.client.atomic():
            self.view.show_grasp(g.world_T_gripper, g.poses, g.object_mesh, g.contact_points_mm, g.contact_normals)
        self._grasp_mode = True
        self.grasp_info.content = format_grasp(g, pool)

    def _simulate_grasp(self, every_mechanism: bool) -> None:
        """Run the shown planned grasp as a trial (Session.simulate / compare with grasp=...) and replay it."""
        pool = self.session.pool
        if pool is None or len(pool) == 0:
            raise StudioError("no planned grasp to simulate: plan grasps first")
        index = min(int(self.grasp_index.value), len(pool)) - 1
        trial = self.grasp_trial.value
        buttons = (self.grasp_sim_button, self.grasp_compare_button, self.simulate_button, self.compare_button)
        if every_mechanism:
            rows = self._run_with_progress(
                f"running grasp {index + 1} ({trial}) with every mechanism",
                lambda progress, cancel: self.session.compare(trial, progress=progress, cancel=cancel, grasp=index),
                buttons=buttons, bar=self.grasp_progress, text=self.grasp_outcome)
            self.grasp_outcome.content = format_comparison(rows)
            traj = self.session.last_trajectory
            assert traj is not None
        else:
            traj = self._run_with_progress(
                f"simulating grasp {index + 1} ({trial})",
                lambda progress, cancel: self.session.simulate(trial, progress=progress, cancel=cancel, grasp=index),
                buttons=buttons, bar=self.grasp_progress, text=self.grasp_outcome)
            self.grasp_outcome.content = format_outcome(traj)
        self.outcome.content = self.grasp_outcome.content
        with self.client.atomic():
            self.view.clear_grasp()
        self._grasp_mode = False
        self._show_replay(traj)
        self.notify("Grasp simulated", f"grasp {index + 1}: {traj.outcome}", color="green")

    def _start_job(self, key: str, fn: Callable[[], None]) -> None:
        self._cancel.clear()
        self._submit(key, fn)

    def _run_with_progress(self, what: str, job: Callable[[Callable[[float], None], Callable[[], bool]], Any],
                           *, buttons: tuple[Any, ...] | None = None, bar: Any = None, text: Any = None) -> Any:
        """Run a long Session job with its buttons disabled, a progress bar and the Cancel button."""
        buttons = buttons if buttons is not None else (self.simulate_button, self.compare_button)
        bar = bar if bar is not None else self.progress
        text = text if text is not None else self.outcome
        for b in buttons:
            b.disabled = True
        self.cancel_button.disabled = False
        bar.value = 0.0
        bar.visible = True
        text.content = f"*{what}…*"
        try:
            return job(lambda f: setattr(bar, "value", round(100.0 * f, 1)), self._cancel.is_set)
        except StudioError:
            text.content = ""
            raise
        finally:
            bar.visible = False
            for b in buttons:
                b.disabled = False
            self.cancel_button.disabled = True

    def _select_engine(self) -> None:
        self.session.engine = self.engine.value

    def _simulate(self) -> None:
        trial = self.trial.value
        traj = self._run_with_progress(
            f"simulating the {trial} trial",
            lambda progress, cancel: self.session.simulate(trial, progress=progress, cancel=cancel))
        self.outcome.content = format_outcome(traj)
        self._show_replay(traj)
        self.notify("Simulation done", f"{traj.outcome}: {traj.reason}", color="green")

    def _compare(self) -> None:
        trial = self.trial.value
        rows = self._run_with_progress(
            f"running the {trial} trial with every mechanism",
            lambda progress, cancel: self.session.compare(trial, progress=progress, cancel=cancel))
        self.outcome.content = format_comparison(rows)
        traj = self.session.last_trajectory
        self._show_replay(traj)
        self.notify("Comparison done", ", ".join(f"{r['mechanism']}: {r['outcome']}" for r in rows), color="green")

    def _show_replay(self, traj: Any) -> None:
        replay = self.session.replay
        assert replay is not None
        self.plots.set_series(traj.t_s, trajectory_series(traj))
        self.player.load(replay, self.session.sensor_overlay())
        if replay.skipped:
            self.notify("Not shown in the replay", f"no meshes for: {', '.join(replay.skipped)}", color="yellow")

    def _on_replay_time(self, t: float, paused: bool) -> None:
        self.plots.set_cursor(t, force=paused)

    def _replay_page(self) -> tuple[str, bytes]:
        replay = self.session.replay
        if replay is None:
            raise StudioError("nothing to replay yet: run a simulation first")
        return "gripper_replay.html", replay_html(replay)

    def _identify(self) -> None:
        """(own thread) Ask the browser for the tab's id without holding up the first meshes."""
        try:
            slot, remembered = read_tab_id(self.client)
        except Exception:  # a tab that left meanwhile, or a broken client: it keeps the slot it started with
            self.identified.set()
            return
        self._submit("identify", lambda: self._adopt_slot(slot, remembered))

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
        self._submit("new-slot", move)

    def _after_design_change(self, change: Change | None, what: str) -> None:
        if change is None:
            self.notify(what, "nothing to do", color="gray")
            return
        sync_panels(self.fields, self.session.design)
        self._rebuild("print")
        self._update_readout()
        self.session.autosave_now()

    def _history(self, action: str) -> None:
        if action == "Undo":
            self._after_design_change(self.session.undo(), "Undo")
        elif action == "Redo":
            self._after_design_change(self.session.redo(), "Redo")
        else:
            self._after_design_change(self.session.reset(), "Reset")

    def _save_named(self) -> None:
        path = self.session.save_as(self.save_name.value)
        self._refresh_saved(select=path.stem)
        self.notify("Design saved", f"saved as {path.stem!r} in {path.parent}", color="green")

    def _refresh_saved(self, select: str | None = None) -> None:
        names = self.session.saved_names()
        self.saved.options = tuple(names) or ("(none)",)
        if select is not None and select in names:
            self.saved.value = select

    def _load_named(self) -> None:
        self._refresh_saved()
        name = self.saved.value
        if name == "(none)":
            raise StudioError("no design has been saved yet; save one under a name first")
        self._after_design_change(self.session.load_named(name), "Load")
        self.notify("Design loaded", f"loaded {name!r}", color="green")

    def _on_design_upload(self, event: Any) -> None:
        upload = UploadGuard.release(event.target)
        self._submit("open", lambda: self._open_design_file(upload))

    def _open_design_file(self, upload: viser.UploadedFile) -> None:
        if len(upload.content) > MAX_DESIGN_FILE_BYTES:
            raise StudioError(f"{upload.name}: a design file over 1 MB is not a design file")
        fmt = "json" if Path(upload.name).suffix.lower() == ".json" else "toml"
        change = self.session.load_design_text(upload.content.decode("utf-8", errors="replace"), fmt)
        self._after_design_change(change, "Open")
        self.notify("Design opened", upload.name, color="green")

    def _download_handler(self, label: str, make: Callable[[], tuple[str, bytes]]) -> Callable[[Any], None]:
        def on_click(_event: Any) -> None:
            def job() -> None:
                name, content = make()
                self.client.send_file_download(name, content, save_immediately=True)

            self._submit(f"download:{label}", job)

        return on_click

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
        self._cancel.set()
        self.player.close()
        self.worker.close()
        try:
            self.session.autosave_now()
        except StudioError:
            traceback.print_exc()
