"""The studio server (a real ViserServer): driven by assigning handle values and by a websocket client."""

from __future__ import annotations

import io
import subprocess
import sys
import urllib.request
import zipfile

import numpy as np
import pytest
import trimesh
import viser.transforms as vtf
from studio_tabs import plan_in_tab
from viser_client import HeadlessClient

from studio.design import FIELD_SPECS, GripperDesign
from studio.server.app import StudioApp
from studio.server.panels import panel_label
from studio.server.tab import StudioTab

SLIDER = panel_label(FIELD_SPECS["proximal_length_mm"])


def _tab(app: StudioApp, index: int = 0, count: int = 1) -> StudioTab:
    tab = sorted(app.wait_for_tabs(count), key=lambda t: t.client.client_id)[index]
    tab.worker.wait_idle()
    return tab


def _set_and_settle(c: HeadlessClient, tab: StudioTab, value: float, field: str = "proximal_length_mm") -> int:
    """Move a slider and wait until a settle (print rebuild, readout, autosave) has run on that value.

    Returns how many settles ran meanwhile: a slow machine may settle more than once (that ends a drag).
    """
    before = tab.stats.settles
    c.set_value(tab.fields[field].label, value)
    c.wait_for(lambda: tab.stats.settled_design is not None
               and getattr(tab.stats.settled_design, field) == value, timeout=60)
    tab.worker.wait_idle()
    return tab.stats.settles - before


def _vertex_updates(c: HeadlessClient, node: str) -> list[np.ndarray]:
    out = []
    for m in c.snapshot():
        if m["type"] == "MeshMessage" and m["name"] == node:
            out.append(np.asarray(m["props"]["vertices"]).reshape(-1, 3))
        if m["type"] == "SceneNodeUpdateMessage" and m["name"] == node and "vertices" in m["updates"]:
            out.append(np.asarray(m["updates"]["vertices"]).reshape(-1, 3))
    return out


def test_assigning_a_slider_value_changes_the_session_and_the_mesh_node(app, client):
    tab = _tab(app)
    node = tab.view.gripper.nodes["finger_0_proximal"]
    before = np.ptp(node.vertices, axis=0).max()
    tab.fields["proximal_length_mm"].value = 70.0  # its callback runs on viser's event loop, soon after
    client.wait_for(lambda: tab.session.design.proximal_length_mm == 70.0)
    tab.worker.wait_idle()
    node = tab.view.gripper.nodes["finger_0_proximal"]
    assert np.ptp(node.vertices, axis=0).max() == pytest.approx(before + (70.0 - 58.4) / 1000, abs=1e-4)


def test_a_slider_moved_by_the_client_sends_the_new_mesh_at_once(app, client):
    tab = _tab(app)
    client.wait_for(lambda: _vertex_updates(client, "/gripper/finger_1_proximal"))  # the first mesh arrived
    n0 = len(_vertex_updates(client, "/gripper/finger_1_proximal"))
    before = np.ptp(_vertex_updates(client, "/gripper/finger_1_proximal")[-1], axis=0).max()
    client.set_value(SLIDER, 72.0)
    client.wait_for(lambda: len(_vertex_updates(client, "/gripper/finger_1_proximal")) > n0)
    v = _vertex_updates(client, "/gripper/finger_1_proximal")[-1]
    assert (np.ptp(v, axis=0).max() - before) * 1000 == pytest.approx(72.0 - 58.4, abs=0.1)
    # on a loaded machine the settle timer can overtake the draft request (latest wins): one of the two ran
    assert tab.stats.drag_rebuilds + tab.stats.print_rebuilds >= 1


def test_once_the_slider_settles_the_parts_rebuild_at_print_resolution_and_autosave(app, client):
    tab = _tab(app)
    prints = tab.stats.print_rebuilds
    settles = _set_and_settle(client, tab, 66.0)
    assert tab.stats.print_rebuilds == prints + settles
    assert app.store.load_autosave(tab.session.slot).proximal_length_mm == 66.0


def test_while_other_tabs_wait_a_drag_shows_live_parts_and_the_settle_replaces_them_with_print_parts(
        app, client, monkeypatch):
    tab = _tab(app)
    node = "/gripper/finger_1_proximal"
    uncontended = tab.stats.live_rebuilds
    client.set_value(SLIDER, 64.0)  # no other tab: the drag rebuilds at draft
    client.wait_for(lambda: getattr(tab.stats.settled_design, "proximal_length_mm", None) == 64.0)
    assert tab.stats.live_rebuilds == uncontended
    monkeypatch.setattr(tab.config.gate, "contended", lambda: True)  # as if ten other tabs waited for a turn
    settles = tab.stats.settles
    n0 = len(_vertex_updates(client, node))
    client.set_value(SLIDER, 68.0)
    client.wait_for(lambda: tab.stats.live_rebuilds > uncontended)
    live = tab.session.cad_parts("live")["proximal"].mesh
    assert live.is_watertight and np.isclose(np.ptp(live.vertices[:, 2]), np.ptp(
        tab.session.cad_parts("print")["proximal"].mesh.vertices[:, 2]), atol=0.05)
    client.wait_for(lambda: any(len(v) == len(live.vertices) for v in _vertex_updates(client, node)[n0:]))
    client.wait_for(lambda: tab.stats.settles > settles)
    fine = tab.session.cad_parts("print")["proximal"].mesh
    assert len(fine.faces) > 2 * len(live.faces)
    client.wait_for(lambda: len(_vertex_updates(client, node)[-1]) == len(fine.vertices))  # the settle's print mesh


def test_a_fast_drag_coalesces_and_ends_on_the_last_value(app, client):
    tab = _tab(app)
    values = np.round(np.linspace(46.0, 74.0, 40), 1)
    before = tab.stats.settles
    for v in values[:-1]:
        client.set_value(SLIDER, float(v))
    settles = tab.stats.settles - before + _set_and_settle(client, tab, float(values[-1]))
    assert tab.stats.edits_applied <= len(values)
    assert tab.session.design.proximal_length_mm == values[-1]
    # a settle ends a drag in the history: one undo step per settle (one, unless the machine stalled mid-drag)
    for _ in range(settles):
        tab.session.undo()
    assert tab.session.design.proximal_length_mm == GripperDesign().proximal_length_mm


def test_a_refused_value_shows_a_notification_and_resets_the_slider(app, client):
    tab = _tab(app)
    client.set_value(panel_label(FIELD_SPECS["palm_width_mm"]), 30.0)  # leaves < 20 mm between the open fingers
    client.wait_for(lambda: client.find("NotificationShowMessage"))
    note = client.find("NotificationShowMessage")[-1]["props"]
    assert note["title"] == "Change refused" and "palm_width_mm" in note["body"]
    tab.worker.wait_idle()
    assert tab.session.design.palm_width_mm == GripperDesign().palm_width_mm
    assert tab.fields["palm_width_mm"].value == GripperDesign().palm_width_mm


def test_the_preview_slider_turns_the_distal_links(app, client):
    tab = _tab(app)
    open_wxyz = tab.view.gripper.nodes["finger_0_distal"].wxyz.copy()
    tab.preview.value = 1.0
    tab.worker.wait_idle()
    wxyz = tab.view.gripper.nodes["finger_0_distal"].wxyz
    closed = tab.session.preview_poses(1.0)["finger_0_distal"]
    assert np.allclose(vtf.SO3(wxyz).as_matrix(), closed[:3, :3], atol=1e-5)
    turned = vtf.SO3(open_wxyz).inverse() @ vtf.SO3(wxyz)
    assert np.degrees(np.linalg.norm(turned.log())) == pytest.approx(
        np.degrees(tab.session.closing().final_q_rad[0].sum()), abs=0.5)


def test_the_stl_download_arrives_as_a_zip_of_watertight_parts(app, client):
    _tab(app)
    client.click("Download STL (zip)")
    files = client.wait_for(client.downloads)
    with zipfile.ZipFile(io.BytesIO(files["gripper_stl.zip"])) as zf:
        assert "proximal.stl" in zf.namelist()
        for name in zf.namelist():
            assert trimesh.load(io.BytesIO(zf.read(name)), file_type="stl").is_watertight


def test_the_design_download_is_the_current_design(app, client):
    tab = _tab(app)
    client.set_value(SLIDER, 61.0)
    client.wait_for(lambda: tab.session.design.proximal_length_mm == 61.0)
    client.click("Download design (TOML)")
    text = client.wait_for(client.downloads)["gripper_design.toml"].decode()
    assert "proximal_length_mm = 61.0" in text


def test_two_tabs_keep_independent_designs_and_views(app, client):
    other = HeadlessClient(app.port, token=app.token)
    try:
        a, b = _tab(app, 0, 2), _tab(app, 1, 2)
        client.set_value(SLIDER, 74.0)
        client.wait_for(lambda: a.session.design.proximal_length_mm == 74.0)
        b.worker.wait_idle()
        assert b.session.design.proximal_length_mm == GripperDesign().proximal_length_mm
        assert not [m for m in other.snapshot()
                    if m["type"] == "SceneNodeUpdateMessage" and "vertices" in m["updates"]]
        assert other.gui(SLIDER)["value"] == GripperDesign().proximal_length_mm
    finally:
        other.close()


def test_a_new_tab_opens_the_last_autosaved_design(app, client):
    tab = _tab(app)
    _set_and_settle(client, tab, 52.0)
    later = HeadlessClient(app.port, token=app.token)
    try:
        later_tab = _tab(app, index=1, count=2)
        assert later_tab.session.slot != tab.session.slot
        assert later.gui(SLIDER)["value"] == 52.0
    finally:
        later.close()


def _reload(app: StudioApp, tab_id: str) -> tuple[HeadlessClient, StudioTab]:
    """Connect as the browser tab `tab_id` (a reload of it) and wait until its design is in place."""
    before = set(app.tabs)
    c = HeadlessClient(app.port, tab_id=tab_id, token=app.token)
    c.wait_for(lambda: set(app.tabs) - before)
    tab = app.tabs[(set(app.tabs) - before).pop()]
    assert tab.identified.wait(60)
    tab.worker.wait_idle()
    assert tab.session.slot == tab_id
    return c, tab


def test_each_browser_tab_autosaves_to_its_own_slot_and_a_reload_brings_its_design_back(tmp_path):
    app = StudioApp(port=0, designs_dir=tmp_path, settle_s=0.1)
    try:
        a, tab_a = _reload(app, "tab-a")
        b, tab_b = _reload(app, "tab-b")
        _set_and_settle(a, tab_a, 52.0)
        _set_and_settle(b, tab_b, 66.0)
        a.close()
        b.close()
        a, tab_a = _reload(app, "tab-a")
        b, tab_b = _reload(app, "tab-b")
        assert tab_a.session.design.proximal_length_mm == 52.0
        assert tab_a.fields["proximal_length_mm"].value == 52.0
        assert tab_b.session.design.proximal_length_mm == 66.0
        assert app.store.load_autosave("tab-a").proximal_length_mm == 52.0
        a.close()
        b.close()
    finally:
        app.stop()


def test_a_second_connection_with_a_tabs_id_takes_its_slot_and_the_first_gets_a_new_one(app):
    """A reload connects before the old connection is seen to close; a duplicated browser tab shares its
    original's sessionStorage. Either way the newest connection keeps the id, the other moves."""
    a, tab_a = _reload(app, "tab-dup")
    _set_and_settle(a, tab_a, 47.0)
    try:
        b, tab_b = _reload(app, "tab-dup")
        try:
            assert tab_b.session.design.proximal_length_mm == 47.0
            a.wait_for(lambda: a.tab_id != "tab-dup")  # the studio wrote a new id into the first tab
            a.wait_for(lambda: tab_a.session.slot == a.tab_id)
            tab_a.worker.wait_idle()
            assert app.store.load_autosave(a.tab_id).proximal_length_mm == 47.0
        finally:
            b.close()
    finally:
        a.close()


def test_serve_with_a_design_starts_new_tabs_from_it_and_leaves_every_autosave_alone(tmp_path):
    first = StudioApp(port=0, designs_dir=tmp_path, settle_s=0.1)
    try:
        c, tab = _reload(first, "tab-a")
        _set_and_settle(c, tab, 52.0)
        c.close()
    finally:
        first.stop()
    saved = {p: p.read_bytes() for p in tmp_path.rglob("*.toml")}
    second = StudioApp(port=0, designs_dir=tmp_path, design=GripperDesign(distal_length_mm=30.0))
    try:
        c, tab = _reload(second, "tab-new")
        assert tab.session.design.distal_length_mm == 30.0
        c.close()
        c, tab = _reload(second, "tab-a")
        assert tab.session.design.proximal_length_mm == 52.0
        c.close()
    finally:
        second.stop()
    assert {p: p.read_bytes() for p in tmp_path.rglob("*.toml")} == saved


def test_a_design_saved_by_name_loads_back_from_the_files_tab(app, client):
    tab = _tab(app)
    client.set_value(SLIDER, 68.0)
    client.set_value("Design name", "wide grip")
    client.wait_for(lambda: tab.files.save_name.value == "wide grip")
    client.click("Save design")
    client.wait_for(lambda: "wide grip" in tab.session.saved_names())
    client.set_value("History", "Undo")
    client.wait_for(lambda: tab.session.design.proximal_length_mm == 58.4)
    client.click("Load design")
    client.wait_for(lambda: tab.session.design.proximal_length_mm == 68.0)
    tab.worker.wait_idle()
    assert tab.fields["proximal_length_mm"].value == 68.0


def test_undo_puts_the_previous_value_back_in_the_panel(app, client):
    tab = _tab(app)
    client.set_value(panel_label(FIELD_SPECS["distal_length_mm"]), 30.0)
    client.wait_for(lambda: tab.session.design.distal_length_mm == 30.0)
    client.set_value("History", "Undo")
    client.wait_for(lambda: tab.fields["distal_length_mm"].value == 44.4)
    tab.worker.wait_idle()
    assert tab.session.design.distal_length_mm == 44.4


def test_an_uploaded_design_file_replaces_the_design(app, client):
    tab = _tab(app)
    text = GripperDesign(distal_length_mm=27.0).replace()
    from studio.design import design_to_text

    client.upload("Open design file", "mine.toml", design_to_text(text).encode())
    client.wait_for(lambda: tab.session.design.distal_length_mm == 27.0)


def test_an_error_inside_a_job_becomes_a_notification_and_the_tab_keeps_working(app, client):
    tab = _tab(app)

    def broken() -> None:
        raise RuntimeError("boom")

    tab.worker.submit("broken", broken)
    client.wait_for(lambda: [m for m in client.find("NotificationShowMessage") if "boom" in m["props"]["body"]])
    client.set_value(SLIDER, 63.0)
    client.wait_for(lambda: tab.session.design.proximal_length_mm == 63.0)


def test_studio_serve_prints_a_loopback_url_that_serves_the_offline_client(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "studio.cli", "serve", "--port", "0", "--designs-dir",
                             str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = ""
        while not line.startswith("Gripper Studio:"):
            line = proc.stdout.readline()
            assert line, proc.stderr.read()
        url = line.split()[2]
        assert url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(url, timeout=10) as r:
            page = r.read()
        assert r.status == 200 and b"<html" in page.lower()
    finally:
        proc.terminate()
        proc.wait(10)


def _positions(c: HeadlessClient, node: str) -> list[np.ndarray]:
    return [np.asarray(m["position"]) for m in c.snapshot() if m["type"] == "SetPositionMessage" and m["name"] == node]


def _simulated(app: StudioApp, client: HeadlessClient) -> StudioTab:
    tab = _tab(app)
    client.click("Simulate")
    client.wait_for(lambda: tab.session.replay is not None, timeout=120)
    tab.worker.wait_idle()
    return tab


def test_simulate_shows_the_outcome_then_play_sends_the_replay_frames_in_order_to_the_last(app, client):
    tab = _simulated(app, client)
    traj = tab.session.last_trajectory
    assert traj.outcome in tab.sim.outcome.content
    client.wait_for(lambda: [m for m in client.find("NotificationShowMessage")
                             if m["props"]["title"] == "Simulation done"])
    node = "/replay/finger_0_distal"
    before = len(_positions(client, node))
    client.set_value("Speed", "2x")
    client.click("Play")
    # how many frames a replay sends depends on the machine's speed; what it sends does not
    client.wait_for(lambda: tab.player.time.value == pytest.approx(tab.player.time.max) and not tab.player.playing,
                    timeout=120)
    replay = tab.session.replay
    b = replay.keys.index("finger_0_distal")
    frames = replay.positions_mm[:, b] / 1000
    last = frames[-1]
    client.wait_for(lambda: np.allclose(_positions(client, node)[-1], last, atol=1e-6))
    sent = _positions(client, node)[before:]
    assert sent, "Play sent no pose of the distal link"
    k = 0
    for p in sent:  # each pose sent is a frame at or after the one sent before it
        matches = np.flatnonzero(np.all(np.abs(frames[k:] - p) < 1e-6, axis=1))
        assert matches.size, f"a pose sent after Play is not a later frame of the replay: {p}"
        k += int(matches[0])
    assert np.allclose(sent[-1], last, atol=1e-6)  # playback ends on the last frame
    assert np.abs(np.asarray(sent) - frames[0]).max() > 1e-6  # and the distal link moved


def test_choosing_mujoco_in_the_simulate_tab_runs_the_trial_in_mujoco_and_replays_it(app, client):
    tab = _tab(app)
    client.set_value("Engine", "mujoco")
    client.wait_for(lambda: tab.session.engine == "mujoco")
    client.click("Simulate")
    client.wait_for(lambda: tab.session.replay is not None, timeout=120)
    tab.worker.wait_idle()
    traj = tab.session.last_trajectory
    assert traj.metadata["engine"] == "mujoco" and traj.outcome in tab.sim.outcome.content
    client.wait_for(lambda: _positions(client, "/replay/finger_0_distal"), timeout=60)


def test_scrubbing_the_replay_time_poses_every_body_at_that_frame(app, client):
    tab = _simulated(app, client)
    replay = tab.session.replay
    t = float(replay.t_s[len(replay.t_s) // 2])
    tab.player.time.value = t
    k = replay.frame_at(t)
    for b, key in enumerate(replay.keys):
        assert np.allclose(tab.view.replay.nodes[key].position, replay.positions_mm[k, b] / 1000, atol=1e-6)
    assert not tab.view.design_visible


def test_the_plots_show_the_trajectory_and_a_cursor_at_the_replay_time(app, client):
    tab = _simulated(app, client)
    traj = tab.session.last_trajectory
    plot = tab.sim.plots.handles["Joint angles [deg]"]
    x, *series = plot.data
    assert len(series) == 5  # four joints and the cursor
    t = float(traj.t_s[len(traj.t_s) // 3])
    tab.player.time.value = t
    x, *series = tab.sim.plots.handles["Joint angles [deg]"].data
    cursor = series[-1]
    assert np.count_nonzero(np.isfinite(cursor)) == 2 and np.allclose(x[np.isfinite(cursor)], t)


def test_editing_the_design_after_a_simulation_shows_the_design_again(app, client):
    tab = _simulated(app, client)
    assert not tab.view.design_visible
    client.set_value(SLIDER, 60.0)
    client.wait_for(lambda: tab.session.design.proximal_length_mm == 60.0)
    tab.worker.wait_idle()
    assert tab.view.design_visible


def test_an_uploaded_object_mesh_is_selected_and_its_import_messages_shown(app, client):
    tab = _tab(app)
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    client.upload("Upload object mesh", "ball.stl", ball.export(file_type="stl"))
    client.wait_for(lambda: tab.session.object_name == "ball", timeout=60)
    client.wait_for(lambda: [m for m in client.find("NotificationShowMessage")
                             if m["props"]["title"] == "Imported ball.stl"])
    tab.worker.wait_idle()
    assert tab.sim.object_choice.value == "ball"
    assert tab.view.object_node is not None


def test_a_broken_upload_becomes_a_notification_and_keeps_the_object(app, client):
    tab = _tab(app)
    client.upload("Upload object mesh", "junk.stl", b"solid nothing here")
    client.wait_for(lambda: [m for m in client.find("NotificationShowMessage") if "junk.stl" in m["props"]["body"]],
                    timeout=60)
    assert tab.session.object_name == "pet_bottle_500ml_empty"


def test_an_upload_over_the_cap_is_refused(app, client):
    tab = _tab(app)
    tab.config.max_upload_bytes = 10_000
    try:
        client.upload("Upload object mesh", "huge.stl", b"\0" * 20_000)
        client.wait_for(lambda: [m for m in client.find("NotificationShowMessage")
                                 if m["props"]["title"] == "Upload refused"], timeout=60)
    finally:
        tab.config.max_upload_bytes = 25 * 1024 * 1024


def test_choosing_no_object_removes_it_from_the_view(app, client):
    tab = _tab(app)
    client.set_value("Object", "(no object)")
    client.wait_for(lambda: tab.session.object_name is None, timeout=60)
    tab.worker.wait_idle()
    assert tab.view.object_node is None


def test_the_replay_downloads_as_one_self_contained_html_page(app, client):
    _simulated(app, client)
    client.click("Download replay (HTML)")
    page = client.wait_for(client.downloads, timeout=60)["gripper_replay.html"].decode()
    assert "__VISER_EMBED_DATA__" in page and "<html" in page.lower()


def test_the_3mf_urdf_and_bundle_downloads_arrive(app, client):
    _tab(app)
    for label in ("Download 3MF plate", "Download URDF package", "Download everything (zip)"):
        client.click(label)
    files = client.wait_for(lambda: len(client.downloads()) == 3 and client.downloads(), timeout=60)
    assert set(files) == {"gripper_plate.3mf", "gripper_urdf.zip", "gripper_bundle.zip"}
    with zipfile.ZipFile(io.BytesIO(files["gripper_bundle.zip"])) as zf:
        assert "design.toml" in zf.namelist()


def test_compare_replays_every_mechanism_side_by_side_with_the_outcome_table(app, client):
    tab = _tab(app)
    client.click("Compare mechanisms")
    client.wait_for(lambda: tab.session.comparison is not None, timeout=180)
    tab.worker.wait_idle()
    for mech in GripperDesign.__dataclass_fields__["mechanism"].metadata["spec"]["choices"]:
        assert f"| {mech} |" in tab.sim.outcome.content
        assert f"{mech}/object" in tab.view.replay.nodes
    xs = sorted(float(tab.view.replay.nodes[f"{m}/palm"].position[0]) for m in ("movable_pulley", "coupled"))
    assert xs[1] - xs[0] > 0.1  # side by side, not on top of each other


def test_planning_grasps_shows_each_grasp_with_its_volume_epsilon_and_the_pool_q(app, client):
    tab = _tab(app)
    pool = plan_in_tab(client, tab, "tennis_ball", 8, timeout=60)
    assert 0 < len(pool) <= 8
    assert f"{pool.total_quality():.4g}" in tab.grasps.grasp_info.content
    assert f"{pool.volume[0]:.4g}" in tab.grasps.grasp_info.content
    client.wait_for(lambda: client.find("PointCloudMessage", name="/grasp/contacts"))
    if len(pool) > 1:
        client.set_value("Grasp", 2)
        client.wait_for(lambda: f"Grasp 2 of {len(pool)}" in tab.grasps.grasp_info.content, timeout=60)
        frame = tab.view.gripper_frame
        assert np.allclose(frame.position, pool.object_T_gripper[1][:3, 3] / 1000, atol=1e-6)
    client.set_value(SLIDER, 62.0)  # editing goes back to the design layout
    client.wait_for(lambda: tab.session.design.proximal_length_mm == 62.0)
    tab.worker.wait_idle()
    assert not tab.grasp_mode


def test_the_optimiser_runs_with_a_convergence_plot_and_its_best_design_can_be_applied(app, client):
    tab = _tab(app)
    client.set_value("Object", "tennis_ball")
    client.wait_for(lambda: tab.session.object_name == "tennis_ball", timeout=60)
    client.set_value("Iterations", 3)
    client.set_value("Grasps per object and candidate", 4)
    client.wait_for(lambda: tab.optimise.opt_iterations.value == 3 and tab.optimise.opt_grasps.value == 4)
    client.click("Optimise link lengths")
    client.wait_for(lambda: tab.session.optimum is not None, timeout=120)
    tab.worker.wait_idle()
    result = tab.session.optimum
    x, best, _candidate = tab.optimise.opt_plot.data
    assert len(x) == result.iterations + 1 and best[-1] == pytest.approx(result.best_quality)
    assert f"{result.best_quality:.4g}" in tab.optimise.opt_info.content
    client.click("Use the best design")
    client.wait_for(lambda: tab.session.design == result.best_design, timeout=60)
    tab.worker.wait_idle()
    assert tab.fields["proximal_length_mm"].value == result.best_design.proximal_length_mm


def test_a_server_restart_brings_the_last_design_back(tmp_path):
    first = StudioApp(port=0, designs_dir=tmp_path, settle_s=0.1)
    c = HeadlessClient(first.port, token=first.token)
    try:
        tab = _tab(first)
        _set_and_settle(c, tab, 49.5)
        tab_id = c.tab_id
    finally:
        c.close()
        first.stop()
    second = StudioApp(port=0, designs_dir=tmp_path)
    c = HeadlessClient(second.port, tab_id=tab_id, token=second.token)
    try:
        tab = _tab(second)
        c.wait_for(lambda: tab.session.slot == tab_id)
        tab.worker.wait_idle()
        assert tab.fields["proximal_length_mm"].value == 49.5
    finally:
        c.close()
        second.stop()


def test_the_help_tab_explains_every_tab(app, client):
    _tab(app)
    helps = [m for m in client.find("GuiMarkdownMessage") if "Each browser tab is its own session" in
             m["props"].get("_markdown", "")]
    assert helps
    for name in ("Design", "Simulate", "Grasps", "Optimise", "Files"):
        assert f"**{name}**" in helps[0]["props"]["_markdown"]


def test_cancel_stops_a_running_simulation_and_the_tab_keeps_working(app, client):
    tab = _tab(app)
    client.set_value("Trial", "lift")
    client.wait_for(lambda: tab.sim.trial.value == "lift")
    client.click("Simulate")
    client.wait_for(lambda: not tab.sim.cancel_button.disabled, timeout=60)
    client.click("Cancel")
    client.wait_for(lambda: [m for m in client.find("NotificationShowMessage") if m["props"]["title"] == "Cancelled"],
                    timeout=60)
    tab.worker.wait_idle()
    assert tab.session.replay is None and tab.sim.cancel_button.disabled and not tab.sim.simulate_button.disabled
    client.set_value(SLIDER, 64.0)
    client.wait_for(lambda: tab.session.design.proximal_length_mm == 64.0)


def test_two_separate_drags_of_one_slider_undo_one_at_a_time(app, client):
    tab = _tab(app)
    _set_and_settle(client, tab, 60.0)
    _set_and_settle(client, tab, 70.0)
    client.set_value("History", "Undo")
    client.wait_for(lambda: tab.session.design.proximal_length_mm == 60.0)


def test_a_replay_with_the_pick_place_arm_draws_every_arm_link_in_grey_and_poses_it(app, client):
    from test_session import ARM_BODIES, _arm_trajectory

    from studio.server.scene import PART_COLORS
    from studio.session import _build_replay, _Run

    tab = _tab(app)
    traj = _arm_trajectory()
    replay = _build_replay([_Run("pick_place", tab.session.design, trimesh.creation.box((50, 50, 50)), traj,
                                 np.zeros(3))])
    tab.player.load(replay)
    client.wait_for(lambda: {f"/replay/{n}" for n in ARM_BODIES} <= {
        m["name"] for m in client.find("MeshMessage")})
    sent = {m["name"]: m["props"] for m in client.find("MeshMessage")}
    for n in ARM_BODIES:
        assert len(sent[f"/replay/{n}"]["vertices"]) > 0
        assert tuple(sent[f"/replay/{n}"]["color"]) == PART_COLORS["arm"]
    tab.player.time.value = float(replay.t_s[-1])
    b = replay.keys.index("arm_link6")
    assert np.allclose(tab.view.replay.nodes["arm_link6"].position, replay.positions_mm[-1, b] / 1000, atol=1e-6)


@pytest.mark.parametrize("lighting", ["full", "simple"])
def test_simple_lighting_drops_the_environment_map_and_shadows_and_adds_a_sky_light(tmp_path, lighting):
    a = StudioApp(port=0, designs_dir=tmp_path, lighting=lighting)
    c = HeadlessClient(a.port, token=a.token)
    try:
        _tab(a)
        env = c.find("EnvironmentMapMessage")
        lights = c.find("EnableLightsMessage")
        sky = [m for m in c.find("HemisphereLightMessage") if m["name"] == "/lights/sky"]
        if lighting == "simple":
            assert env and env[-1]["hdri_data"] is None
            assert lights and lights[-1]["cast_shadow"] is False
            assert len(sky) == 1
        else:
            assert not env or env[-1]["hdri_data"] is not None
            assert not lights or lights[-1]["cast_shadow"] is True
            assert not sky
    finally:
        c.close()
        a.stop()


def test_an_unknown_lighting_is_refused_naming_the_allowed_ones(tmp_path):
    with pytest.raises(ValueError, match=r"lighting = 'dark': allowed are full, simple"):
        StudioApp(port=0, designs_dir=tmp_path, lighting="dark")
