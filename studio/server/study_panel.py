"""The Study tab: load (or run) a Fig. 13 study, its ejection map per network, a cell's trial replayed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import viser

from studio.server.simulate_panel import SimulatePanel
from studio.server.study_map import StudyTiles, map_html
from studio.server.tab_config import TabHost
from studio.session.study import ALL_MASSES, MAP_CLASSES

DEFAULT_FOLDER = "study-fig13"


def panel_markdown(text: str) -> str:
    """A report's Markdown for the narrow panel: its headings as bold lines."""
    return "\n".join(f"**{line.lstrip('#').strip()}**" if line.startswith("#") else line for line in text.splitlines())


class StudyPanel:
    """The Study tab's controls; loading, running and replaying are Session calls on the tab's worker."""

    def __init__(self, tab: TabHost, gui: viser.GuiApi, sim: SimulatePanel) -> None:
        self.tab = tab
        self.sim = sim  # the Simulate tab: its progress bar, Cancel button, player and replay page
        folder = tab.config.study_dir
        self.folder: Any = gui.add_text("Study folder", initial_value=str(folder or DEFAULT_FOLDER),
                                        hint="the --out folder of `studio study fig13`")
        self.load_button = gui.add_button("Load the study", icon=viser.Icon.FOLDER_OPEN)
        self.load_button.on_click(lambda _e: tab.start_job("study", self._load))
        self.run_button = gui.add_button("Run the quick study into it", icon=viser.Icon.PLAYER_PLAY,
                                         hint="studio study fig13 --quick, in this server (a few minutes); "
                                         "a folder with finished trials resumes")
        self.run_button.on_click(lambda _e: tab.start_job("study", self._run_quick))
        self.progress: Any = gui.add_progress_bar(0.0, animated=True, visible=False)
        self.network: Any = gui.add_dropdown("Network", ("movable_pulley",), disabled=True)
        self.metric: Any = gui.add_dropdown("Map of", MAP_CLASSES, initial_value="ejected", disabled=True)
        self.mass: Any = gui.add_dropdown("Mass [g]", (ALL_MASSES,), disabled=True)
        for h in (self.network, self.metric, self.mass):
            h.on_update(lambda _e: tab.submit("study", self.show_map))
        self.map = gui.add_html("")
        self.cell_info = gui.add_markdown("")
        self.replay_info = gui.add_markdown("")
        self.info = gui.add_markdown("*Load a study folder (`studio study fig13 --out FOLDER`) or run the quick "
                                     "study to see where the networks differ.*")
        self.tiles = StudyTiles(tab.view.scene)
        if folder is not None and Path(folder).is_dir():
            tab.submit("study", self._load)

    def _load(self) -> None:
        self.tab.session.load_study(self.folder.value)
        self._after_study()

    def _run_quick(self) -> None:
        self.sim.run_with_progress(
            "running the quick study", lambda progress, cancel: self.tab.session.run_study(
                self.folder.value, progress=progress, cancel=cancel),
            buttons=(self.load_button, self.run_button), bar=self.progress, text=self.info)
        self._after_study()

    def _after_study(self) -> None:
        s = self.tab.session
        study = s.study
        assert study is not None
        nets, masses = s.study_networks(), s.study_masses()
        self.network.options = tuple(nets)
        self.network.value = "movable_pulley" if "movable_pulley" in nets else nets[0]
        self.mass.options = tuple(masses)
        self.mass.value = ALL_MASSES
        for h in (self.network, self.metric, self.mass):
            h.disabled = False
        self.info.content = panel_markdown(study.conclusion)
        self.show_map()
        self.tab.notify("Study loaded", f"{len(study.trials)} trials from {study.out_dir}", color="green")

    def show_map(self) -> None:
        """Draw the chosen network's map (HTML with hover, tiles to click) for the chosen class and mass."""
        s = self.tab.session
        if s.study is None:
            return
        net, mass = self.network.value, self.mass.value
        m = s.study_map(net, self.metric.value, mass)
        if not m.diameters_mm:
            self.map.content = "<i>This study has no cylinders, so it has no map.</i>"
            self.tiles.clear()
            return
        self.map.content = map_html(m, lambda d, g: s.study_cell_text(net, d, g, mass))
        self.tiles.show(m, lambda d, g: self.tab.start_job("simulate", lambda: self.replay_cell(d, g)))

    def replay_cell(self, diameter_mm: float, gap_mm: float) -> None:
        """Rerun the clicked cell's representative trial and replay it in the Simulate tab's player."""
        s = self.tab.session
        net, mass = self.network.value, self.mass.value
        self.cell_info.content = s.study_cell_text(net, diameter_mm, gap_mm, mass).replace("\n", "  \n")
        traj = self.sim.run_with_progress(
            f"replaying Ø{diameter_mm:g} mm at a {gap_mm:.1f} mm palm gap",
            lambda progress, cancel: s.simulate_study_cell(net, diameter_mm, gap_mm, mass, progress=progress,
                                                           cancel=cancel),
            buttons=(self.load_button, self.run_button), bar=self.progress, text=self.replay_info)
        self.replay_info.content = (f"**Replaying** {traj.metadata.get('mechanism')} on {traj.metadata.get('object')}, "
                             f"seed {traj.metadata.get('seed')}: **{traj.outcome}** — {traj.reason}")
        self.sim.show_replay(traj)
