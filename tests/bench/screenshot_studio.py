"""Save a screenshot of the studio in headless Chromium (README): python tests/bench/screenshot_studio.py OUT."""

from __future__ import annotations

import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from playwright.sync_api import Error as PlaywrightError
from playwright.sync_api import Page, sync_playwright

from studio.server.app import StudioApp

ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run", "--disable-quic"]


@contextmanager
def studio_page(height: int = 860, **app_options: Any) -> Iterator[tuple[StudioApp, Page]]:
    """A studio server (with `app_options`) and a connected headless Chromium page of it."""
    with tempfile.TemporaryDirectory() as designs, tempfile.TemporaryDirectory() as udd, sync_playwright() as p:
        app = StudioApp(port=0, designs_dir=designs, **app_options)
        try:
            ctx = p.chromium.launch_persistent_context(
                udd, executable_path="/usr/bin/chromium", headless=True, args=ARGS,
                viewport={"width": 1400, "height": height})
            page = ctx.pages[0]
            page.goto(f"{app.url}&fixedDpr=1")
            page.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=120_000)
            yield app, page
            ctx.close()
        finally:
            app.stop()
            time.sleep(0.1)


def main(out: str, preview: float = 0.2, simulate_out: str | None = None) -> None:
    with studio_page() as (app, page):
        tab = app.wait_for_tabs(1)[0]
        tab.worker.wait_idle()
        tab.preview.value = preview
        tab.worker.wait_idle()
        page.wait_for_timeout(4000)
        note = page.locator(".mantine-Notification-root", has_text="Software WebGL")
        if note.count():
            note.locator("button").first.click()
        page.wait_for_timeout(1500)
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=out)
        if simulate_out:
            page.get_by_role("tab", name="Simulate").click()
            page.get_by_role("button", name="Simulate").first.click()
            page.get_by_text("Replay time [s]").first.wait_for()
            t0 = time.monotonic()
            while tab.session.replay is None and time.monotonic() - t0 < 120:
                time.sleep(0.1)
            tab.worker.wait_idle()
            tab.player.time.value = float(tab.player.time.max) * 0.8
            page.wait_for_timeout(2000)
            for attempt in range(5):  # the plots are rebuilt as the replay loads: their nodes come and go
                try:
                    page.get_by_text("Hall sensors [deg]").first.scroll_into_view_if_needed(timeout=10_000)
                    break
                except PlaywrightError:
                    if attempt == 4:
                        raise
                    page.wait_for_timeout(1000)
            page.wait_for_timeout(4000)
            page.screenshot(path=simulate_out)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "static/screenshot.png",
         simulate_out=sys.argv[2] if len(sys.argv) > 2 else None)
