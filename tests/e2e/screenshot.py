"""Screenshot of the explorer for the README: ``python tests/e2e/screenshot.py [OUT.png]``.

Starts the explorer on the locomotive preset (complete first run), asks for the
"compare without backlash" baseline, waits until both are drawn, and saves a 1280x800
screenshot of headless Chromium (default ``assets/explorer.png``). Not a test module.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).parent))

from conftest import CHROMIUM, CHROMIUM_ARGS, VIEWPORT  # noqa: E402
from pageutil import wait_plot, wait_plots  # noqa: E402


def main() -> None:
    from playwright.sync_api import expect, sync_playwright

    from explorer.cli import start

    out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "assets" / "explorer.png"
    app = start(ROOT / "assets" / "locomotive.toml", port=0, envmap=False, wait=900)
    try:
        app.compare_without_backlash()
        app.worker.wait_idle(900)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True,
                                        args=CHROMIUM_ARGS)
            page = browser.new_page(viewport=VIEWPORT)
            page.goto(f"http://127.0.0.1:{app.server.get_port()}/")
            expect(page.get_by_text("Connected", exact=True)).to_be_visible(timeout=30_000)
            wait_plots(page)
            wait_plot(page, "torque [N m]", "p => p.complete && p.traces.length === 2")
            time.sleep(1.0)
            for button in page.locator(".mantine-Notification-closeButton").all():
                button.click()  # the "Software WebGL rendering detected" toast
            time.sleep(1.5)
            page.screenshot(path=str(out))
            browser.close()
        print(f"saved {out}")
    finally:
        app.stop()
        app.server.stop()


if __name__ == "__main__":
    main()
