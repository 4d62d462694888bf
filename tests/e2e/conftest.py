"""Fixtures for the end-to-end tests: Debian's headless Chromium driven by Playwright
against a real explorer started in this process on a free port.

* ``browser`` (session): Chromium from ``/usr/lib/chromium/chromium`` (never ``playwright
  install``); every e2e test is skipped cleanly when it or Playwright is missing.
* ``explorer`` (module): ``explorer.cli.start`` on port 0, without the environment map
  (software WebGL is slow on it), stopped after the module.
* ``page`` (module): one page per module, connected, with the three plots drawn.

Run: ``python -m pytest -m e2e tests/e2e``. On failure a screenshot and the HTML are saved
under ``test-artifacts/``.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import pytest

CHROMIUM = next((p for p in ("/usr/lib/chromium/chromium", shutil.which("chromium") or "")
                 if p and os.path.exists(p)), None)
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
]
ROOT = Path(__file__).resolve().parents[2]
ARTIFACTS = ROOT / "test-artifacts"
VIEWPORT = {"width": 1280, "height": 800}


def pytest_collection_modifyitems(items):
    here = Path(__file__).parent
    for item in items:
        if here in Path(str(item.fspath)).parents:
            item.add_marker(pytest.mark.e2e)


@pytest.hookimpl(tryfirst=True, hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, "rep_" + rep.when, rep)


@pytest.fixture(scope="session")
def browser():
    if CHROMIUM is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def explorer(browser):
    """A running explorer on the locomotive preset (the default), on a free port."""
    from explorer.cli import start

    app = start(ROOT / "assets" / "locomotive.toml", host="127.0.0.1", port=0, envmap=False,
                wait=None)
    deadline = time.monotonic() + 60
    while app.view.shown.result is None and time.monotonic() < deadline:
        time.sleep(0.05)
    yield app
    app.stop()
    app.server.stop()


@pytest.fixture(scope="module")
def page(browser, explorer, request):
    from playwright.sync_api import expect

    from pageutil import wait_plots

    ctx = browser.new_context(viewport=VIEWPORT)
    pg = ctx.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.goto(f"http://127.0.0.1:{explorer.server.get_port()}/")
    expect(pg.get_by_text("Connected", exact=True)).to_be_visible(timeout=20_000)
    wait_plots(pg)
    pg.errors = errors  # type: ignore[attr-defined]
    yield pg
    ctx.close()


@pytest.fixture(autouse=True)
def _artifacts_on_failure(request):
    yield
    rep = getattr(request.node, "rep_call", None)
    if rep is None or not rep.failed or "page" not in request.fixturenames:
        return
    pg = request.getfixturevalue("page")
    ARTIFACTS.mkdir(exist_ok=True)
    stem = ARTIFACTS / request.node.name
    try:
        pg.screenshot(path=f"{stem}.png")
        Path(f"{stem}.html").write_text(pg.content())
    except Exception:
        pass
