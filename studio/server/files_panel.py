"""The Files tab: downloads of every export, and saving, loading and opening design files."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import viser

from studio.errors import StudioError
from studio.server.simulate_panel import SimulatePanel
from studio.server.tab_config import MAX_DESIGN_FILE_BYTES, TabHost
from studio.server.upload import UploadGuard

NONE_SAVED = "(none)"


class FilesPanel:
    """The Files tab's controls; every action is a Session call queued on the tab's worker."""

    def __init__(self, tab: TabHost, gui: viser.GuiApi, sim: SimulatePanel) -> None:
        self.tab = tab
        self.sim = sim  # the Simulate tab: its progress bar, Cancel button, player and replay page
        session = tab.session
        with gui.add_folder("Download"):
            for label, job in (
                ("Download STL (zip)", lambda: ("gripper_stl.zip", session.export_stl_zip())),
                ("Download 3MF plate", session.export_3mf),
                ("Download URDF package", lambda: ("gripper_urdf.zip", session.export_urdf_zip())),
                ("Download everything (zip)", lambda: ("gripper_bundle.zip", session.export_bundle())),
                ("Download design (TOML)", lambda: ("gripper_design.toml", session.export_design())),
                ("Download replay (HTML)", self.sim.replay_page),
                ("Download trajectory (npz)", lambda: ("trajectory.npz", session.export_trajectory())),
            ):
                b = gui.add_button(label, icon=viser.Icon.DOWNLOAD)
                b.on_click(self._download_handler(label, job))
        with gui.add_folder("Save and load"):
            self.save_name = gui.add_text("Design name", initial_value="my gripper")
            save = gui.add_button("Save design", icon=viser.Icon.DEVICE_FLOPPY)
            save.on_click(lambda _e: tab.submit("save", self._save_named))
            names = session.saved_names()
            self.saved: Any = gui.add_dropdown("Saved designs", tuple(names) or (NONE_SAVED,),
                                               initial_value=names[0] if names else NONE_SAVED)
            load = gui.add_button("Load design", icon=viser.Icon.FOLDER_OPEN)
            load.on_click(lambda _e: tab.submit("load", self._load_named))
            up = gui.add_upload_button("Open design file", icon=viser.Icon.UPLOAD, mime_type=".toml,.json")
            up.on_upload(self._on_design_upload)
            tab.uploads.limit(up, MAX_DESIGN_FILE_BYTES)

    def _save_named(self) -> None:
        path = self.tab.session.save_as(self.save_name.value)
        self.refresh_saved(select=path.stem)
        self.tab.notify("Design saved", f"saved as {path.stem!r} in {path.parent}", color="green")

    def refresh_saved(self, select: str | None = None) -> None:
        """Re-read the saved designs' names into the dropdown (and pick `select` if it is one)."""
        names = self.tab.session.saved_names()
        self.saved.options = tuple(names) or (NONE_SAVED,)
        if select is not None and select in names:
            self.saved.value = select

    def _load_named(self) -> None:
        self.refresh_saved()
        name = self.saved.value
        if name == NONE_SAVED:
            raise StudioError("no design has been saved yet; save one under a name first")
        self.tab.after_design_change(self.tab.session.load_named(name), "Load")
        self.tab.notify("Design loaded", f"loaded {name!r}", color="green")

    def _on_design_upload(self, event: Any) -> None:
        upload = UploadGuard.release(event.target)
        self.tab.submit("open", lambda: self._open_design_file(upload))

    def _open_design_file(self, upload: viser.UploadedFile) -> None:
        if len(upload.content) > MAX_DESIGN_FILE_BYTES:
            raise StudioError(f"{upload.name}: a design file over 1 MB is not a design file")
        fmt = "json" if Path(upload.name).suffix.lower() == ".json" else "toml"
        change = self.tab.session.load_design_text(upload.content.decode("utf-8", errors="replace"), fmt)
        self.tab.after_design_change(change, "Open")
        self.tab.notify("Design opened", upload.name, color="green")

    def _download_handler(self, label: str, make: Callable[[], tuple[str, bytes]]) -> Callable[[Any], None]:
        def on_click(_event: Any) -> None:
            def job() -> None:
                name, content = make()
                self.tab.client.send_file_download(name, content, save_immediately=True)

            self.tab.submit(f"download:{label}", job)

        return on_click
