"""StudioApp: the viser server of `studio serve`; one StudioTab (with its own Session) per client."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import viser

from studio.cad_pool import CadPool
from studio.design import GripperDesign
from studio.server import LIGHTING
from studio.server.access import AccessPolicy, start_viser
from studio.server.outbox import STUCK_S, disconnect
from studio.server.tab import SETTLE_S, StudioTab, TabConfig
from studio.server.worker import FairGate
from studio.session import DesignStore


class StudioApp:
    """The studio server: shared grid and camera, a client-scoped studio per browser tab.

    Args:
        host: interface to bind; loopback by default.
        port: TCP port; 0 picks a free one. viser moves to the next free port if it is taken,
            so read `port` afterwards.
        designs_dir: where designs autosave and are saved by name (None: the user's data folder).
        design: the design a tab seen for the first time starts from (the autosaves are left as they
            are, and a reloaded tab gets its own last design back); None: the most recent autosave.
        settle_s: quiet time after a slider's last value before the print-resolution rebuild.
        verbose: viser's connection log.
        token: the secret every page and websocket must show (see studio.server.access): True
            generates one (default), False serves without one (only allowed on a loopback host).
        allowed_hosts: host names the studio may be reached by besides IP addresses and localhost.
        parallel_jobs: interactive jobs (edits and their rebuilds) of all tabs that run at once; the tabs take
            turns, least recently served first (studio.server.worker.FairGate). Default: the cores, at most 2.
        stuck_s: a client that takes none of its queued messages for this long is disconnected.
        cad_processes: worker processes that build the tabs' parts (studio.cad_pool), so that many tabs'
            rebuilds use every core; 0: each tab builds on its own thread (one core at a time).
        lighting: "full" (viser's environment map and shadow-casting lights) or "simple" (default
            lights without shadows and a sky/ground hemisphere light, no environment map), for
            browsers without a GPU: in software WebGL (SwiftShader, 1280 x 800) the environment map
            costs one ~7 s freeze at page load and shadows raise a frame from ~0.2 s to ~0.6 s.
        study_dir: a finished `studio study fig13` folder the Study tab of every tab loads at start.
    """

    def __init__(self, *, host: str = "127.0.0.1", port: int = 8080, designs_dir: str | Path | None = None,
                 design: GripperDesign | None = None, settle_s: float = SETTLE_S,
                 verbose: bool = False, lighting: str = "full", token: str | bool = True,
                 allowed_hosts: tuple[str, ...] = (), parallel_jobs: int | None = None,
                 stuck_s: float = STUCK_S, cad_processes: int = 0, study_dir: str | Path | None = None) -> None:
        if lighting not in LIGHTING:
            raise ValueError(f"lighting = {lighting!r}: allowed are {', '.join(LIGHTING)}")
        self.access = AccessPolicy.for_bind(host, token, allowed_hosts)
        self.store = DesignStore(designs_dir)
        self.cad_pool = CadPool(cad_processes) if cad_processes else None
        self.config = TabConfig(cad_pool=self.cad_pool, store=self.store, settle_s=settle_s, initial_design=design,
                                claim_slot=self._claim_slot, stuck_s=stuck_s,
                                study_dir=None if study_dir is None else Path(study_dir),
                                gate=FairGate(parallel_jobs or min(2, os.cpu_count() or 1)))
        try:
            self.server = start_viser(self.access, host=host, port=port, label="Gripper Studio", verbose=verbose)
        except BaseException:
            if self.cad_pool is not None:
                self.cad_pool.close()
            raise
        self.server.gui.configure_theme(show_share_button=False, control_width="large", dark_mode=False,
                                        brand_color=(235, 140, 60))
        self.server.scene.set_up_direction("+z")
        if lighting == "simple":
            self.server.scene.configure_environment_map(hdri=None)
            self.server.scene.configure_default_lights(cast_shadow=False)
            # What the environment map gave: light from the sky above (+z) and a dimmer floor bounce.
            self.server.scene.add_light_hemisphere(
                "/lights/sky", sky_color=(255, 255, 255), ground_color=(140, 140, 150), intensity=2.2,
                wxyz=(0.70710678, 0.70710678, 0.0, 0.0))
        self.server.initial_camera.position = (0.17, -0.27, 0.21)
        self.server.initial_camera.look_at = (0.0, 0.0, 0.075)
        self.server.scene.add_grid("/table", width=1.4, height=0.6, cell_size=0.02, plane="xy")
        self.tabs: dict[int, StudioTab] = {}
        self._tabs_lock = threading.Lock()
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        self._stopped = threading.Event()
        threading.Thread(target=self._watch_outboxes, name="studio-outbox-watchdog", daemon=True).start()

    @property
    def host(self) -> str:
        return self.server.get_host()

    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def token(self) -> str | None:
        return self.access.token

    @property
    def url(self) -> str:
        """The address to open, with the token (the one URL `studio serve` prints)."""
        host = self.host
        shown = "127.0.0.1" if host in ("0.0.0.0", "::", "") else host
        if ":" in shown:
            shown = f"[{shown}]"
        query = f"?token={self.token}" if self.token else ""
        return f"http://{shown}:{self.port}/{query}"

    def _claim_slot(self, slot: str, claimant: object) -> None:
        with self._tabs_lock:
            holders = [t for t in self.tabs.values() if t is not claimant and t.session.slot == slot]
        for tab in holders:
            tab.take_new_slot()

    def _connect(self, client: viser.ClientHandle) -> None:
        tab = StudioTab(self.server, client, self.config)
        with self._tabs_lock:
            self.tabs[client.client_id] = tab

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._tabs_lock:
            tab = self.tabs.pop(client.client_id, None)
        if tab is not None:
            tab.close()

    def _watch_outboxes(self) -> None:
        """Disconnect a client that has not taken its queued messages for `stuck_s` (it does not read)."""
        period = min(1.0, self.config.stuck_s / 4)
        while not self._stopped.wait(period):
            with self._tabs_lock:
                tabs = list(self.tabs.values())
            for tab in tabs:
                if tab.outbox.stuck_s() > self.config.stuck_s:
                    disconnect(self.server, tab.client.client_id,
                               f"took none of its {tab.outbox.pending()} queued messages for {self.config.stuck_s:g} s")

    def wait_for_tabs(self, count: int = 1, timeout: float = 30.0) -> list[StudioTab]:
        """Block until `count` tabs are connected and built (tests and the benchmark)."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            with self._tabs_lock:
                tabs = list(self.tabs.values())
            if len(tabs) >= count:
                return tabs
            time.sleep(0.02)
        raise TimeoutError(f"{count} tab(s) did not connect within {timeout} s")

    def stop(self) -> None:
        self._stopped.set()
        with self._tabs_lock:
            tabs, self.tabs = list(self.tabs.values()), {}
        for tab in tabs:
            tab.close()
        self.server.stop()
        if self.cad_pool is not None:
            self.cad_pool.close()
