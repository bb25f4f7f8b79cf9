"""The Simulate tab: the object, the physics trial and engine, the replay player and the plots."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import viser

from studio.errors import StudioError
from studio.server.player import Player
from studio.server.plots import TrajectoryPlots
from studio.server.replay import replay_html
from studio.server.tab_config import NO_OBJECT, PLOT_TITLES, TabHost
from studio.server.upload import UploadGuard
from studio.session import ENGINES, TRIALS, format_comparison, format_outcome, trajectory_series

T = TypeVar("T")
#: A long Session job: called with (progress(fraction), cancelled()) and returns its result.
Job = Callable[[Callable[[float], None], Callable[[], bool]], T]


class SimulatePanel:
    """The Simulate tab's controls; every action is a Session call queued on the tab's worker."""

    def __init__(self, tab: TabHost, gui: viser.GuiApi) -> None:
        self.tab = tab
        session = tab.session
        with gui.add_folder("Object"):
            current = session.object_name or NO_OBJECT
            self.object_choice: Any = gui.add_dropdown("Object", (NO_OBJECT, *session.object_names()),
                                                       initial_value=current)
            self.object_choice.on_update(lambda _e: tab.submit("object", self._select_object))
            self.object_upload = gui.add_upload_button(
                "Upload object mesh", icon=viser.Icon.UPLOAD, mime_type=".stl,.obj,.ply,.glb",
                hint=f"STL, OBJ, PLY or GLB up to {tab.config.max_upload_bytes // (1024 * 1024)} MB")
            self.object_upload.on_upload(self._on_object_upload)
            tab.uploads.limit(self.object_upload, tab.config.max_upload_bytes)
            self.approach: Any = gui.add_dropdown("Approach", ("top", "side"), initial_value=session.approach,
                                                  hint="top: pointing down (tall objects lie on their side); "
                                                  "side: horizontal, the object standing")
            self.approach.on_update(lambda _e: tab.submit("object", self._select_object))
        with gui.add_folder("Physics"):
            self.trial: Any = gui.add_dropdown("Trial", TRIALS, initial_value="close")
            self.engine: Any = gui.add_dropdown("Engine", ENGINES, initial_value=session.engine,
                                                hint="pybullet (default) or MuJoCo (native tendons, faster; "
                                                "close and lift)")
            self.engine.on_update(lambda _e: tab.submit("engine", self._select_engine))
            self.simulate_button = gui.add_button("Simulate", icon=viser.Icon.PLAYER_PLAY, color="orange")
            self.simulate_button.on_click(lambda _e: tab.start_job("simulate", self._simulate))
            self.compare_button = gui.add_button("Compare mechanisms", icon=viser.Icon.LAYOUT_COLUMNS,
                                                 hint="every mechanism on this object, side by side")
            self.compare_button.on_click(lambda _e: tab.start_job("compare", self._compare))
            self.cancel_button = gui.add_button("Cancel", icon=viser.Icon.X, disabled=True)
            self.cancel_button.on_click(lambda _e: tab.cancel.set())
            self.progress: Any = gui.add_progress_bar(0.0, animated=True, visible=False)
            self.outcome = gui.add_markdown("")
        with gui.add_folder("Replay"):
            self.player = Player(tab.client, tab.view, self._on_replay_time)
        self.plots = TrajectoryPlots(gui, PLOT_TITLES)

    # ------------------------------------------------------------ jobs (worker thread)

    def _select_object(self) -> None:
        name = self.object_choice.value
        self.tab.session.approach = self.approach.value
        self.tab.session.select_object(None if name == NO_OBJECT else name)
        self.tab.show_layout()

    def _on_object_upload(self, event: Any) -> None:
        upload = UploadGuard.release(event.target)
        limit = self.tab.config.max_upload_bytes
        if len(upload.content) > limit:
            self.tab.notify("Upload refused", f"{upload.name}: {len(upload.content) / 1e6:.1f} MB is over the "
                            f"{limit / 1e6:.0f} MB limit", color="red")
            return
        self.tab.submit("upload", lambda: self._import_object(upload.name, upload.content))

    def _import_object(self, filename: str, content: bytes) -> None:
        session = self.tab.session
        messages = session.upload_object(filename, content)
        self.object_choice.options = (NO_OBJECT, *session.object_names())
        self.object_choice.value = session.object_name  # queues an "object" job: shows the layout
        self.tab.notify(f"Imported {filename}", "; ".join(messages) or "the mesh imported as it was",
                        color="green")

    def _select_engine(self) -> None:
        self.tab.session.engine = self.engine.value

    def _simulate(self) -> None:
        trial = self.trial.value
        traj = self.run_with_progress(
            f"simulating the {trial} trial",
            lambda progress, cancel: self.tab.session.simulate(trial, progress=progress, cancel=cancel))
        self.outcome.content = format_outcome(traj)
        self.show_replay(traj)
        self.tab.notify("Simulation done", f"{traj.outcome}: {traj.reason}", color="green")

    def _compare(self) -> None:
        trial = self.trial.value
        rows = self.run_with_progress(
            f"running the {trial} trial with every mechanism",
            lambda progress, cancel: self.tab.session.compare(trial, progress=progress, cancel=cancel))
        self.outcome.content = format_comparison(rows)
        self.show_replay(self.tab.session.last_trajectory)
        self.tab.notify("Comparison done", ", ".join(f"{r['mechanism']}: {r['outcome']}" for r in rows),
                        color="green")

    def run_with_progress(self, what: str, job: Job[T], *, buttons: tuple[Any, ...] | None = None,
                          bar: Any = None, text: Any = None) -> T:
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
            return job(lambda f: setattr(bar, "value", round(100.0 * f, 1)), self.tab.cancel.is_set)
        except StudioError:
            text.content = ""
            raise
        finally:
            bar.visible = False
            for b in buttons:
                b.disabled = False
            self.cancel_button.disabled = True

    def show_replay(self, traj: Any) -> None:
        """Load the session's last replay into the player and its series into the plots."""
        replay = self.tab.session.replay
        assert replay is not None
        self.plots.set_series(traj.t_s, trajectory_series(traj))
        self.player.load(replay, self.tab.session.sensor_overlay())
        if replay.skipped:
            self.tab.notify("Not shown in the replay", f"no meshes for: {', '.join(replay.skipped)}",
                            color="yellow")

    def _on_replay_time(self, t: float, paused: bool) -> None:
        self.plots.set_cursor(t, force=paused)

    def replay_page(self) -> tuple[str, bytes]:
        """The last replay as a standalone HTML page (file name, content)."""
        replay = self.tab.session.replay
        if replay is None:
            raise StudioError("nothing to replay yet: run a simulation first")
        return "gripper_replay.html", replay_html(replay)
