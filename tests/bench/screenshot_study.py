"""Screenshot the Study tab in headless Chromium: python tests/bench/screenshot_study.py STUDY_DIR OUT.png.

Loads a finished `studio study fig13` folder, shows the sequential-minus-movable-pulley ejection map,
and clicks the first tile of the 3-D board so that a representative trial replays.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from playwright.sync_api import sync_playwright
from screenshot_studio import ARGS

from studio.server.app import StudioApp
from studio.session.study import DIFFERENCE


def main(study: str, out: str) -> None:
    with tempfile.TemporaryDirectory() as designs, tempfile.TemporaryDirectory() as udd, sync_playwright() as p:
        app = StudioApp(port=0, designs_dir=designs, study_dir=study, lighting="simple")
        try:
            ctx = p.chromium.launch_persistent_context(
                udd, executable_path="/usr/bin/chromium", headless=True, args=ARGS,
                viewport={"width": 1400, "height": 900})
            page = ctx.pages[0]
            page.goto(f"{app.url}&fixedDpr=1")
            page.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=120_000)
            tab = app.wait_for_tabs(1)[0]
            t0 = time.monotonic()
            while tab.session.study is None and time.monotonic() - t0 < 120:
                time.sleep(0.1)
            tab.worker.wait_idle()
            page.get_by_role("tab", name="Study").click()
            if DIFFERENCE in tab.study.network.options:
                tab.study.network.value = DIFFERENCE
            tab.worker.wait_idle()
            page.wait_for_timeout(3000)
            note = page.locator(".mantine-Notification-root", has_text="Software WebGL")
            if note.count():
                note.locator("button").first.click()
            page.locator("td[title]").first.hover()
            page.wait_for_timeout(1500)
            Path(out).parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=out)
            ctx.close()
        finally:
            app.stop()


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else "static/screenshot_study.png")
