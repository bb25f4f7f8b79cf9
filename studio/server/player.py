"""Player: replays a Session's Replay in a tab's 3-D view (play, pause, scrub, speed) on its own thread."""

from __future__ import annotations

import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

import viser

from studio.server.scene import MM_TO_M, OBJECT_COLOR, StudioView, part_color
from studio.server.sensing_view import SensingView
from studio.session import Replay

SPEEDS = ("0.1x", "0.25x", "0.5x", "1x", "2x")
#: Replay frames drawn per second at most.
FPS = 30.0


class Player:
    """Frame slider + play/pause + speed over the replay group of a StudioView.

    The time slider is the one source of truth: the play thread moves it, the user drags it, and
    its callback poses the bodies (inside the client's atomic()) and moves the plot cursor.

    Args:
        client: the tab.
        view: the tab's 3-D view (its `replay` group gets the bodies).
        on_time: called with the replay time after every drawn frame (the plots' cursor).
    """

    def __init__(self, client: viser.ClientHandle, view: StudioView,
                 on_time: Callable[[float, bool], None] | None = None) -> None:
        self.client = client
        self.view = view
        self.on_time = on_time
        self.replay: Replay | None = None
        self.frames_shown = 0
        self._lock = threading.RLock()
        self._labels: list[viser.LabelHandle] = []
        gui = client.gui
        self.time: Any = gui.add_slider("Replay time [s]", min=0.0, max=1.0, step=0.01, initial_value=0.0,
                                   disabled=True)
        self.play_button = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY, disabled=True)
        self.pause_button = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE, visible=False)
        self.speed = gui.add_dropdown("Speed", SPEEDS, initial_value="0.25x")
        self.design_button = gui.add_button("Show the design", icon=viser.Icon.PENCIL, disabled=True)
        self.time.on_update(lambda _e: self._show_time(self.time.value))
        self.play_button.on_click(lambda _e: self.play())
        self.pause_button.on_click(lambda _e: self.pause())
        self.design_button.on_click(lambda _e: self.show_design())
        self.sensing = SensingView(client)  # the estimator's markers and readout
        self._playing = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name=f"player-{client.client_id}", daemon=True)
        self._thread.start()

    def load(self, replay: Replay, sensor_overlay: Any | None = None) -> None:
        """Show a new replay at t = 0 (replay mode), paused, with the estimator's view (`Session.sensor_overlay`)."""
        self.pause()
        with self._lock:
            self.replay = replay
            colors = {k: OBJECT_COLOR if p == "object" else part_color(p) for k, p in replay.parts.items()}
            with self.client.atomic():
                self.view.replay.set_meshes(replay.meshes, {k: k for k in replay.keys}, colors)
                for label in self._labels:
                    label.remove()
                self._labels = [self.client.scene.add_label(f"/replay_labels/{i}", text,
                                                            position=pos * MM_TO_M)
                                for i, (text, pos) in enumerate(replay.labels)]
                self.sensing.load(sensor_overlay)
            t_end = float(replay.t_s[-1])
            self.time.max = max(t_end, 0.01)
            self.time.disabled = False
            self.play_button.disabled = False
            self.design_button.disabled = False
            if self.time.value != 0.0:
                self.time.value = 0.0  # runs _show_time
            else:
                self._show_time(0.0)

    def _show_time(self, t: float) -> None:
        with self._lock:
            r = self.replay
            if r is None:
                return
            k = r.frame_at(t)
            with self.client.atomic():
                if self.view.design_visible:
                    self.view.show_design(False)
                    for label in self._labels:
                        label.visible = True
                self.view.replay.set_poses_wxyz(r.keys, r.positions_mm[k], r.wxyz[k])
                self.sensing.show(t)
            self.frames_shown += 1
        if self.on_time is not None:
            self.on_time(float(t), not self._playing.is_set())

    def play(self) -> None:
        if self.replay is None:
            return
        if self.time.value >= self.time.max - 1e-9:
            self.time.value = 0.0
        self._playing.set()
        self.play_button.visible = False
        self.pause_button.visible = True

    def pause(self) -> None:
        self._playing.clear()
        self.play_button.visible = True
        self.pause_button.visible = False

    @property
    def playing(self) -> bool:
        return self._playing.is_set()

    def show_design(self) -> None:
        """Back to the design view (the replay stays loaded)."""
        self.pause()
        with self._lock, self.client.atomic():
            self.view.show_design(True)
            for label in self._labels:
                label.visible = False
            self.sensing.hide()

    def _loop(self) -> None:
        last = time.monotonic()
        while not self._stop.is_set():
            time.sleep(1.0 / FPS)
            now = time.monotonic()
            dt, last = now - last, now
            if not self._playing.is_set() or self.replay is None:
                continue
            try:
                speed = float(self.speed.value.rstrip("x"))
                t = min(self.time.value + dt * speed, self.time.max)
                self.time.value = round(t, 4)  # runs _show_time in this thread
                if t >= self.time.max:
                    self.pause()
            except Exception:  # a failed frame pauses the replay; the thread lives on
                traceback.print_exc()
                self._playing.clear()

    def close(self) -> None:
        self._stop.set()
        self._playing.clear()
        self._thread.join(2)

