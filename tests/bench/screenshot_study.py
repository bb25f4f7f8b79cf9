"""Screenshot the Study tab in headless Chromium: python tests/bench/screenshot_study.py STUDY_DIR OUT.png.

Loads a finished `studio study fig13` folder, shows the sequential-minus-movable-pulley ejection map,
and hovers its first cell.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from screenshot_studio import studio_page

from studio.session.study import DIFFERENCE


def main(study: str, out: str) -> None:
    with studio_page(height=900, study_dir=study, lighting="simple") as (app, page):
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


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else "static/screenshot_study.png")
