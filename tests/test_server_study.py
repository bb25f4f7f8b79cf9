"""The Study tab: a finished study loads at start, its map shows every cell's rates on hover, and a click on
a cell's tile replays that cell's representative trial."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from studio.server.app import StudioApp
from studio.session import Session
from studio.session.study import DIFFERENCE
from studio.sim.outcome import OUTCOME_CLASSES
from studio.study.config import StudyConfig, cylinder_name
from studio.study.run import run_study

TINY = StudyConfig.quick().replace(networks=("movable_pulley", "sequential"), objects=(),
                                   cylinders_mm=(50.0, 80.0), masses_g=(10.0,), gaps=2, seeds=1)


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    run_study(TINY, out, workers=0)
    return out


def test_the_session_map_has_a_cell_per_diameter_and_gap_with_its_rates(study_dir, tmp_path):
    s = Session(store=None, autosave=False)
    study = s.load_study(study_dir)
    assert s.study_networks() == ["movable_pulley", "sequential", DIFFERENCE]
    m = s.study_map("sequential", "held")
    assert m.diameters_mm == [50.0, 80.0] and len(m.gaps_mm) == 2 and m.value.shape == (2, 2)
    for (d, g), cell in m.cells.items():
        rows = [r for r in study.trials if r["network"] == "sequential" and r["object"] == cylinder_name(d)
                and abs(r["gap_mm"] - g) < 1e-3 and r["outcome"] in OUTCOME_CLASSES]
        assert cell.n == len(rows)
        if cell.n:
            assert math.isclose(cell.rates["held"], sum(r["outcome"] == "held" for r in rows) / len(rows))
    diff = s.study_map(DIFFERENCE, "ejected")
    a, b = s.study_map("sequential", "ejected").value, s.study_map("movable_pulley", "ejected").value
    assert np.allclose(diff.value, a - b, equal_nan=True)
    with pytest.raises(Exception, match="network 'nope' is not in this study"):
        s.study_map("nope")


def test_the_study_tab_loads_hovers_and_replays_a_clicked_cell(study_dir, tmp_path):
    from viser_client import HeadlessClient

    app = StudioApp(port=0, designs_dir=tmp_path / "designs", settle_s=0.15, study_dir=study_dir)
    client = HeadlessClient(app.port, token=app.token)
    try:
        tab = app.wait_for_tabs(1)[0]
        client.wait_for(lambda: tab.session.study is not None and "<table" in tab.study.map.content, timeout=120)
        tab.worker.wait_idle()
        html = tab.study.map.content
        assert html.count("<td title=") == 4  # 2 diameters x 2 gaps, each with its hover text
        assert re.search(r"title=\"ejected: \d+%&#10;movable_pulley: Ø50 mm, palm gap", html) or "no trial" in html
        client.set_value("Network", "sequential")
        client.wait_for(lambda: "sequential" in tab.study.map.content, timeout=60)
        tab.worker.wait_idle()
        d, g = tab.study.tiles.cells[0]
        name = "/study/tile_0_0"
        client.send({"type": "SceneNodeClickMessage", "name": name, "instance_index": None,
                     "ray_origin": (0.0, 0.0, 1.0), "ray_direction": (0.0, 0.0, -1.0), "screen_pos": (0.5, 0.5),
                     "modifier": None, "owner": str(tab.client.client_id)})
        client.wait_for(lambda: tab.session.last_trajectory is not None, timeout=300)
        tab.worker.wait_idle()
        traj = tab.session.last_trajectory
        assert traj.metadata["mechanism"] == "sequential" and traj.metadata["object"] == cylinder_name(d)
        assert traj.outcome in OUTCOME_CLASSES and traj.outcome in tab.study.replay_info.content
        assert tab.session.replay is not None
    finally:
        client.close()
        app.stop()
