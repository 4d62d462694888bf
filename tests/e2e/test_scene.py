"""The animated 3D driveline in headless Chromium (issue 6).

One page for the module (fixtures of conftest.py: the locomotive, no environment map).
The tests read the three.js pose of a body node in the page
(``window.__viserMutable.nodeRefFromName[...]``, internal to viser) and compare it with the
vibratory angle the playback computes from the result at the scrubbed time; the budget
test measures the page's frame rate (requestAnimationFrame) and the server's CPU while
the car animates; the screenshot test writes assets/locomotive-3d.png and assets/car-3d.png.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import pytest
from playwright.sync_api import Page, expect

from pageutil import slider_thumb

ROOT = Path(__file__).resolve().parents[2]

JS_ANGLE = """(name) => {
  const m = window.__viserMutable;
  const node = m && m.nodeRefFromName && m.nodeRefFromName[name];
  if (!node) return null;
  const q = node.quaternion;
  return [q.w, q.x, q.y, q.z];
}"""

JS_FPS = """(ms) => new Promise(resolve => {
  let n = 0; const t0 = performance.now();
  function tick(now) { n++; if (now - t0 < ms) requestAnimationFrame(tick);
                       else resolve(1000 * n / (now - t0)); }
  requestAnimationFrame(tick);
})"""


def page_angle(page: Page, node: str) -> float | None:
    q = page.evaluate(JS_ANGLE, node)
    if q is None:
        return None
    w, x, y, z = q
    assert abs(y) < 1e-6 and abs(z) < 1e-6  # a rotation about the driveline axis
    return 2.0 * math.atan2(x, w)


def expected_angle(app, body: str, t: float) -> float:
    pb = app.playback
    i = [b.name for b in pb.motion.driveline.bodies].index(body)
    a = pb.amplification * pb.motion.bodies(t, bool(pb.oscillation.value))[i]
    return app.scene.layout.bodies[body].sign * a


def wrapped(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def wait_pose(page: Page, node: str, want: float, timeout: float = 10.0) -> float:
    deadline = time.monotonic() + timeout
    got = None
    while time.monotonic() < deadline:
        got = page_angle(page, node)
        if got is not None and abs(wrapped(got - want)) < 2e-3:
            return got
        time.sleep(0.05)
    raise AssertionError(f"{node}: page angle {got} != expected {want}")


@pytest.fixture(scope="module")
def app(explorer):
    explorer.playback.pause()
    deadline = time.monotonic() + 60
    while explorer.playback.motion is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert explorer.playback.motion is not None
    return explorer


def test_scene_is_built_with_every_element(page: Page, app) -> None:
    lay = app.scene.layout
    page.wait_for_function(
        "(names) => names.every(n => window.__viserMutable && "
        "window.__viserMutable.nodeRefFromName[n])",
        arg=[app.scene.node_name(b) for b in lay.bodies] + ["/driveline/shafts"],
        timeout=30_000)
    assert set(lay.gears) == {"mesh1", "mesh2"}


@pytest.mark.parametrize("body", ["gear2", "motor_rotor"])
def test_body_pose_follows_result_at_scrubbed_time(page: Page, app, body: str) -> None:
    node = app.scene.node_name(body)
    for t in (1.234, 6.05, 8.5):
        app.playback.seek(t)
        want = expected_angle(app, body, t)
        assert abs(want) > 1e-4  # something to see
        wait_pose(page, node, want)


def test_time_slider_in_the_page_scrubs(page: Page, app) -> None:
    pb = app.playback
    pb.seek(2.0)
    pb._sync_slider(force=True)
    thumb = slider_thumb(page, pb.time)
    before = pb.t
    thumb.focus()
    for _ in range(5):
        thumb.press("ArrowRight")
    deadline = time.monotonic() + 10
    while pb.t == before and time.monotonic() < deadline:
        time.sleep(0.05)
    assert pb.t > before
    time.sleep(0.3)  # let the last key's callback land
    t = pb.t
    assert float(pb.time.value) == pytest.approx(t, abs=1e-9)
    wait_pose(page, app.scene.node_name("gear2"), expected_angle(app, "gear2", t))
    # the cursor line on the torque plot is at the scrubbed time
    page.wait_for_function(
        """(t) => Array.from(document.querySelectorAll('.js-plotly-plot')).some(g =>
             (g.layout.shapes || []).some(s => s.name === 'playback-cursor'
                                             && Math.abs(s.x0 - t) < 1e-6))""",
        arg=t, timeout=10_000)


def test_playing_moves_and_pauses(page: Page, app) -> None:
    pb = app.playback
    pb.seek(3.0)
    pb.play()
    time.sleep(1.5)
    pb.pause()
    assert pb.t > 3.0
    t = pb.t
    wait_pose(page, app.scene.node_name("gear2"), expected_angle(app, "gear2", t))
    time.sleep(0.5)
    assert pb.t == t  # paused stays paused


def test_mode_shape_animates(page: Page, app) -> None:
    pb = app.playback
    options = list(pb.mode_select.options)
    assert len(options) > 2 and options[1].startswith("mode 1:")
    pb.mode_select.value = options[1]
    time.sleep(0.6)
    a1 = page_angle(page, app.scene.node_name("motor_rotor"))
    time.sleep(0.23)
    a2 = page_angle(page, app.scene.node_name("motor_rotor"))
    pb.mode_select.value = "simulation"
    pb.pause()
    assert a1 is not None and a2 is not None and a1 != a2


def _screenshot(browser, app, preset: str) -> Path:
    if app.preset_name != preset:
        app.load_preset(preset)
        app.worker.wait_idle(120)
    deadline = time.monotonic() + 60
    while (app.playback.motion is None or app.playback.motion.driveline.name != preset) \
            and time.monotonic() < deadline:
        time.sleep(0.05)
    pb = app.playback
    ctx = browser.new_context(viewport={"width": 1920, "height": 1080})
    pg = ctx.new_page()
    try:
        pg.goto(f"http://127.0.0.1:{app.server.get_port()}/")
        expect(pg.get_by_text("Connected", exact=True)).to_be_visible(timeout=20_000)
        pg.wait_for_function(
            "(n) => window.__viserMutable && window.__viserMutable.nodeRefFromName[n]",
            arg="/driveline/shafts", timeout=30_000)
        pb.seek(SHOT_TIME[preset] * pb.motion.duration)
        pb.play()
        time.sleep(4.0)  # animated, frames settled
        pb.pause()
        time.sleep(0.5)
        try:  # the "Software WebGL rendering detected" toast
            pg.locator(".mantine-Notification-closeButton").first.click(timeout=2000)
        except Exception:
            pass
        out = ROOT / "assets" / f"{preset}-3d.png"
        box = pg.locator("canvas").first.bounding_box()
        pg.screenshot(path=str(out), clip=box)  # the 3D view only
        return out
    finally:
        ctx.close()


SHOT_TIME = {"locomotive": 0.61, "car": 0.5}


def reference_fps(browser) -> float:
    """Page fps of the reference scene of ../shared/viser-notes.md (20 cylinders turned at
    30 Hz; 21-26 fps there on an idle machine of this kind): calibrates the machine load."""
    import threading

    import viser

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    server.scene.configure_environment_map(None)
    nodes = [server.scene.add_cylinder(f"/c{i}", radius=0.1, height=0.05,
                                       position=(0.2 * i, 0.0, 0.0)) for i in range(20)]
    stop = threading.Event()

    def loop() -> None:
        while not stop.is_set():
            a = math.sin(3 * time.time())
            with server.atomic():
                for n in nodes:
                    n.wxyz = (math.cos(a / 2), math.sin(a / 2), 0.0, 0.0)
            time.sleep(1 / 30)

    ctx = browser.new_context(viewport={"width": 1280, "height": 800})
    try:
        pg = ctx.new_page()
        pg.goto(f"http://127.0.0.1:{server.get_port()}/")
        expect(pg.get_by_text("Connected", exact=True)).to_be_visible(timeout=20_000)
        time.sleep(3.0)
        threading.Thread(target=loop, daemon=True).start()
        time.sleep(1.0)
        return float(pg.evaluate(JS_FPS, 4000))
    finally:
        stop.set()
        ctx.close()
        server.stop()


def test_animation_budget_car(browser, page, app) -> None:
    """Server CPU (% of one core) and page fps while the car animates at 30 Hz."""
    psutil = pytest.importorskip("psutil")
    page.goto("about:blank")  # the module's page would render the animation too
    if app.preset_name != "car":
        app.load_preset("car")
        app.worker.wait_idle(120)
    deadline = time.monotonic() + 60
    while (app.playback.motion is None or app.playback.motion.driveline.name != "car") \
            and time.monotonic() < deadline:
        time.sleep(0.05)
    ctx = browser.new_context(viewport={"width": 1280, "height": 800})
    pg = ctx.new_page()
    try:
        pg.goto(f"http://127.0.0.1:{app.server.get_port()}/")
        expect(pg.get_by_text("Connected", exact=True)).to_be_visible(timeout=20_000)
        pg.wait_for_function(
            "(n) => window.__viserMutable && window.__viserMutable.nodeRefFromName[n]",
            arg="/driveline/shafts", timeout=30_000)
        time.sleep(3.0)
        app.playback.play()
        time.sleep(2.0)
        proc = psutil.Process(os.getpid())
        frames0 = app.playback.frames
        proc.cpu_percent(None)
        fps = pg.evaluate(JS_FPS, 8000)
        cpu = proc.cpu_percent(None)
        loop_fps = (app.playback.frames - frames0) / 8.0
        app.playback.pause()
        print(f"\ncar animating: server CPU {cpu:.1f} % of one core (whole test process), "
              f"scene loop {loop_fps:.1f} frames/s, page {fps:.1f} fps")
        (ROOT / "test-artifacts").mkdir(exist_ok=True)
        (ROOT / "test-artifacts" / "scene-budget.txt").write_text(
            f"server_cpu_percent {cpu:.1f}\nloop_fps {loop_fps:.1f}\npage_fps {fps:.1f}\n")
        assert loop_fps > 20
        assert cpu < 25
    finally:
        ctx.close()
    if fps < 20:
        ref = reference_fps(browser)
        (ROOT / "test-artifacts" / "scene-budget.txt").write_text(
            f"server_cpu_percent {cpu:.1f}\nloop_fps {loop_fps:.1f}\npage_fps {fps:.1f}\n"
            f"reference_fps {ref:.1f}\n")
        print(f"reference scene (20 cylinders): {ref:.1f} fps")
        if ref < 20:
            pytest.skip(f"machine too loaded to measure: the notes' reference scene renders "
                        f"at {ref:.1f} fps (21-26 idle); the car at {fps:.1f} fps")
        assert fps >= 20


@pytest.mark.parametrize("preset", ["locomotive", "car"])
def test_screenshots(browser, app, preset: str) -> None:
    out = _screenshot(browser, app, preset)
    assert out.stat().st_size > 20_000
