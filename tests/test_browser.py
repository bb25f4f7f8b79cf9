"""The studio in real Chromium (Debian's, driven by Playwright): connect, edit, download, two tabs.

Marked `browser`; skipped locally without /usr/bin/chromium, but a failure when CI is set.
One browser and one studio server are shared by the module; each test opens its own tab(s).
"""

from __future__ import annotations

import io
import os
import shutil
import tempfile
import time
import zipfile
from collections.abc import Iterator

import pytest
import trimesh

from studio.design import GripperDesign
from studio.server.app import StudioApp
from studio.server.tab import StudioTab

pytestmark = pytest.mark.browser

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run", "--disable-quic"]
# Every action may wait this long: on a loaded 2-core CI machine software WebGL starves the renderer, and
# Playwright's 30 s default was seen to run out while one visible number box was being resolved.
ACTION_TIMEOUT_MS = 120_000
MESH_LENGTH_JS = """(name) => {
  const node = window.__viserMutable && window.__viserMutable.nodeRefFromName[name];
  if (!node) return null;
  let size = null;
  node.traverse((o) => {
    if (!o.isMesh) return;
    o.geometry.computeBoundingBox();
    const b = o.geometry.boundingBox;
    size = Math.max(b.max.x - b.min.x, b.max.y - b.min.y, b.max.z - b.min.z) * 1000;
  });
  return size;
}"""


@pytest.fixture(scope="module")
def browser() -> Iterator:
    if not (os.path.exists(CHROMIUM) and shutil.which("chromium")):
        if os.environ.get("CI"):
            pytest.fail(f"{CHROMIUM} is missing; .ci/run installs Debian's chromium")
        pytest.skip("Debian's chromium is not installed")
    sync_api = pytest.importorskip("playwright.sync_api")
    with tempfile.TemporaryDirectory() as udd, sync_api.sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            udd, executable_path=CHROMIUM, headless=True, args=ARGS, viewport={"width": 1280, "height": 800},
            accept_downloads=True)
        yield ctx
        ctx.close()


@pytest.fixture(scope="module")
def app(tmp_path_factory) -> Iterator[StudioApp]:
    # Simple lighting: Chromium here renders WebGL in software, where the environment map alone freezes the
    # page for ~7 s after load; what these tests check (panels, meshes, downloads, replay) does not need it.
    a = StudioApp(port=0, designs_dir=tmp_path_factory.mktemp("designs"), settle_s=0.2, lighting="simple")
    yield a
    a.stop()


def _open(browser, app: StudioApp, page=None):
    """Open the studio in a new page, or reload `page`; returns the page and its (new) server tab."""
    before = set(app.tabs)
    if page is None:
        page = browser.new_page()
        page.set_default_timeout(ACTION_TIMEOUT_MS)
        page.goto(f"{app.url}&fixedDpr=1")
    else:
        page.reload()
    page.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=120_000)
    page.get_by_text("Proximal length [mm]").first.wait_for(timeout=120_000)
    _until(lambda: set(app.tabs) - before, "the tab did not register on the server")
    tab = app.tabs[(set(app.tabs) - before).pop()]
    assert tab.identified.wait(120), "the browser did not tell the tab's id"
    tab.worker.wait_idle(120)
    page.wait_for_function(f"() => ({MESH_LENGTH_JS})('/gripper/finger_0_proximal') !== null", timeout=120_000)
    return page, tab


def _until(pred, what: str, timeout_s: float = 120.0):
    """Wait for a server-side condition; the wait ends as soon as it holds."""
    t0 = time.monotonic()
    while not (r := pred()):
        assert time.monotonic() - t0 < timeout_s, what
        time.sleep(0.02)
    return r


def _slider_row(page, label: str):
    return page.locator("label", has_text=label).locator("xpath=ancestor::div[contains(@class,'Flex-root')][1]")


def _type_number(box, text: str) -> None:
    """Type into a number box. Focus, not click: under a loaded software-WebGL page a click can hang in
    Playwright's wait for navigations after the click itself was done."""
    box.wait_for(state="visible")
    box.focus()
    box.select_text()
    box.fill(text)
    box.press("Enter")


def _mesh_length_mm(page, node: str) -> float:
    return page.evaluate(MESH_LENGTH_JS, node)


def _wait_mesh_length(page, node: str, length_mm: float) -> None:
    page.wait_for_function(
        f"() => Math.abs(({MESH_LENGTH_JS})('{node}') - {length_mm}) < 0.2", timeout=120_000)


def test_the_page_connects_and_shows_the_generated_panels_and_the_readout(browser, app):
    page, _tab = _open(browser, app)
    try:
        for group in ("Links", "Pulleys & springs", "Motor & tendon", "Mechanism", "Print"):
            assert page.get_by_text(group, exact=True).count() >= 1
        page.get_by_text("pulley ratio").first.wait_for(timeout=120_000)
        scene_environment = page.evaluate("""() => {
          let o = window.__viserMutable.nodeRefFromName['/gripper/finger_0_proximal'];
          while (o.parent) o = o.parent;
          return o.isScene ? (o.environment === null ? 'none' : 'map') : 'no scene';
        }""")
        assert scene_environment == "none"  # the fixture's lighting="simple" reached the browser
        part = _tab.session.parts()["proximal"]
        assert _mesh_length_mm(page, "/gripper/finger_0_proximal") == pytest.approx(part.extents.max(), abs=0.2)
    finally:
        page.close()


def test_a_slider_moved_in_the_browser_changes_the_rendered_mesh(browser, app):
    page, tab = _open(browser, app)
    try:
        start = tab.session.design.proximal_length_mm
        rendered = _mesh_length_mm(page, "/gripper/finger_0_proximal")
        box = _slider_row(page, "Proximal length").locator("input:not([type='hidden'])")
        _type_number(box, "71")
        _wait_mesh_length(page, "/gripper/finger_0_proximal", rendered + 71.0 - start)
        thumb = _slider_row(page, "Proximal length").get_by_role("slider")
        thumb.focus()
        thumb.press("ArrowRight")
        _wait_mesh_length(page, "/gripper/finger_0_proximal", rendered + 71.1 - start)
        assert tab.session.design.proximal_length_mm == pytest.approx(71.1)
    finally:
        page.close()


def test_an_stl_download_arrives_and_every_part_is_watertight(browser, app, tmp_path):
    page, _tab = _open(browser, app)
    try:
        page.get_by_role("tab", name="Files").click(timeout=90_000)
        with page.expect_download(timeout=120_000) as dl:
            page.get_by_role("button", name="Download STL (zip)").click()
        path = tmp_path / dl.value.suggested_filename
        dl.value.save_as(path)
        with zipfile.ZipFile(path) as zf:
            assert "proximal.stl" in zf.namelist()
            for name in zf.namelist():
                mesh = trimesh.load(io.BytesIO(zf.read(name)), file_type="stl")
                assert mesh.is_watertight, name
    finally:
        page.close()


def test_two_tabs_stay_independent(browser, app):
    page_a, tab_a = _open(browser, app)
    page_b, tab_b = _open(browser, app)
    try:
        start = tab_b.session.design.distal_length_mm
        rendered_a = _mesh_length_mm(page_a, "/gripper/finger_0_distal")
        rendered_b = _mesh_length_mm(page_b, "/gripper/finger_0_distal")
        box = _slider_row(page_a, "Distal length").locator("input:not([type='hidden'])")
        _type_number(box, "28")
        _wait_mesh_length(page_a, "/gripper/finger_0_distal", rendered_a + 28.0 - start)
        _until(lambda: tab_a.stats.settled_design is not None and tab_a.stats.settled_design.distal_length_mm == 28.0,
               "tab A did not settle")
        tab_b.worker.wait_idle(120)
        assert _mesh_length_mm(page_b, "/gripper/finger_0_distal") == pytest.approx(rendered_b, abs=0.2)
        other = _slider_row(page_b, "Distal length").locator("input:not([type='hidden'])")
        assert float(other.input_value()) == pytest.approx(start)
        assert tab_b.session.design.distal_length_mm == start
        assert isinstance(tab_a, StudioTab) and tab_a.session.design.distal_length_mm == 28.0
        assert GripperDesign().distal_length_mm != 28.0
    finally:
        page_a.close()
        page_b.close()


def test_a_reloaded_tab_gets_its_own_design_back_and_the_other_tab_keeps_its_own(browser, app):
    page_a, tab_a = _open(browser, app)
    page_b, tab_b = _open(browser, app)
    try:
        assert tab_a.session.slot != tab_b.session.slot
        for page, tab, value in ((page_a, tab_a, 29.0), (page_b, tab_b, 33.0)):
            _type_number(_slider_row(page, "Distal length").locator("input:not([type='hidden'])"), f"{value:g}")
            _until(lambda tab=tab, value=value: tab.stats.settled_design is not None
                   and tab.stats.settled_design.distal_length_mm == value, "the edit did not settle")
        slot_a = tab_a.session.slot
        page_a, again = _open(browser, app, page_a)
        assert again is not tab_a and again.session.slot == slot_a
        assert again.session.design.distal_length_mm == 29.0
        box = _slider_row(page_a, "Distal length").locator("input:not([type='hidden'])")
        page_a.wait_for_function("(el) => Math.abs(parseFloat(el.value) - 29) < 1e-6", arg=box.element_handle(),
                                 timeout=120_000)
        assert tab_b.session.design.distal_length_mm == 33.0
    finally:
        page_a.close()
        page_b.close()


NODE_POSE_JS = """(name) => {
  const node = window.__viserMutable && window.__viserMutable.nodeRefFromName[name];
  if (!node) return null;
  node.updateWorldMatrix(true, false);
  return Array.from(node.matrixWorld.elements);
}"""


def test_simulate_then_play_moves_the_replayed_fingers_in_the_browser(browser, app):
    page, tab = _open(browser, app)
    try:
        page.get_by_role("tab", name="Simulate").click(timeout=90_000)
        page.get_by_role("button", name="Simulate", exact=True).click()
        page.get_by_text("Simulation done").first.wait_for(timeout=120_000)
        assert tab.session.last_trajectory is not None
        page.wait_for_function(f"() => ({NODE_POSE_JS})('/replay/finger_0_distal') !== null", timeout=120_000)
        start = page.evaluate(NODE_POSE_JS, "/replay/finger_0_distal")
        page.get_by_role("button", name="Play").click()
        page.wait_for_function(
            f"""() => {{
                const now = ({NODE_POSE_JS})('/replay/finger_0_distal');
                const start = {start};
                return now && now.some((v, i) => Math.abs(v - start[i]) > 1e-4);
            }}""", timeout=120_000)
        assert page.get_by_text(tab.session.last_trajectory.outcome, exact=True).count() >= 1
        page.get_by_text("Joint angles [deg]").first.wait_for(timeout=120_000)
    finally:
        page.close()
