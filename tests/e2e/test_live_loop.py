"""The live what-if loop in a real browser (headless Chromium) against a real explorer.

One page for the whole module, on the default locomotive preset; the tests run in file
order (the preset switch comes last).
"""

from __future__ import annotations

import numpy as np
import pytest
from playwright.sync_api import Page, expect

from pageutil import input_of, plot, slider_thumb, wait_plot

pytestmark = pytest.mark.e2e


def test_page_connects_and_shows_the_locomotive(page: Page, explorer) -> None:
    torque = plot(page, "torque [N m]")
    assert torque is not None and torque["title"].startswith("mesh2"), torque and torque["title"]
    assert all(tr["n"] <= 2000 for tr in torque["traces"])
    assert plot(page, "torque spectrum") is not None
    assert plot(page, "angular acceleration") is not None
    expect(input_of(page, explorer.preset_select)).to_have_value("locomotive")
    expect(page.get_by_text("total ratio")).to_be_visible()
    assert page.get_by_text("Share", exact=True).count() == 0, "no Share button"
    assert not page.errors  # type: ignore[attr-defined]


def test_backlash_slider_changes_the_plotted_torque(page: Page, explorer) -> None:
    # let the first run get 0.3 s in, and keep its result to compare with
    before = wait_plot(page, "torque [N m]", "p => p.t_end >= 0.3", timeout=60_000)
    old = explorer.view.shown.result
    assert old is not None and old.t[-1] >= 0.3
    thumb = slider_thumb(page, explorer.parameters.handles["mesh2.backlash"])
    expect(thumb).to_have_attribute("aria-valuenow", "0.35")
    thumb.focus()
    thumb.press("Home")  # backlash -> 0 mm
    after = wait_plot(page, "torque [N m]",
                      f"p => p.generation > {before['generation']} && p.t_end >= 0.3",
                      timeout=60_000)
    assert explorer.driveline.element("mesh2").backlash == 0.0
    x = np.array(after["traces"][-1]["x"])
    y = np.array(after["traces"][-1]["y"])
    keep = x <= min(0.3, float(old.t[-1]))
    y_old = np.interp(x[keep], old.t, old["mesh2.torque"])
    change = np.max(np.abs(y[keep] - y_old))
    scale = np.ptp(old["mesh2.torque"][old.t <= 0.3])
    assert change > 0.05 * scale, (change, scale)


JS_CAMERA = """() => { const c = window.__viserMutable && window.__viserMutable.cameraControl;
  if (!c) return null; const p = c.camera.position; return [p.x, p.y, p.z]; }"""


def test_arrow_keys_on_a_slider_do_not_turn_the_3d_view(page: Page, explorer) -> None:
    # viser's keyboard camera controls skip inputs but not a slider thumb (a div): without
    # the explorer's page script every arrow key also turned the view (and made software
    # WebGL redraw it for ~0.7 s, during which the new plot waited)
    thumb = slider_thumb(page, explorer.parameters.handles["mesh2.backlash"])
    before = page.evaluate(JS_CAMERA)
    assert before is not None
    value = float(thumb.get_attribute("aria-valuenow"))
    thumb.focus()
    thumb.press("ArrowRight")
    expect(thumb).to_have_attribute("aria-valuenow", f"{value + 0.01:g}")
    page.wait_for_timeout(400)
    assert page.evaluate(JS_CAMERA) == before
    thumb.press("ArrowLeft")
    expect(thumb).to_have_attribute("aria-valuenow", f"{value:g}")


def test_pin_as_baseline_shows_two_traces(page: Page, explorer) -> None:
    page.get_by_role("button", name="Pin as baseline").click()
    for title in ("torque [N m]", "torque spectrum", "angular acceleration"):
        p = wait_plot(page, title, "p => p.traces.length === 2", timeout=10_000)
        assert [t["name"] for t in p["traces"]] == ["baseline", "current"]
    gen = plot(page, "torque [N m]")["generation"]
    thumb = slider_thumb(page, explorer.parameters.handles["mesh2.backlash"])
    thumb.focus()
    thumb.press("End")  # the largest backlash: the baseline stays under the new run
    p = wait_plot(page, "torque [N m]", f"p => p.generation > {gen}", timeout=30_000)
    assert len(p["traces"]) == 2
    page.get_by_role("button", name="Clear baseline").click()
    wait_plot(page, "torque [N m]", "p => p.traces.length === 1", timeout=10_000)


def test_invalid_value_shows_notification_and_app_keeps_working(page: Page, explorer) -> None:
    duration = input_of(page, explorer.parameters.handles["simulation.duration"])
    gen = plot(page, "torque [N m]")["generation"]
    duration.fill("-1")
    expect(page.get_by_text("Invalid value")).to_be_visible(timeout=10_000)
    expect(page.get_by_text("must be > 0").first).to_be_visible()
    expect(duration).to_have_value("-1")  # nothing the user typed is lost
    assert explorer.driveline.simulation.duration == 10.0
    duration.fill("2")
    duration.press("Enter")
    p = wait_plot(page, "torque [N m]", f"p => p.generation > {gen}", timeout=30_000)
    assert explorer.driveline.simulation.duration == 2.0
    assert p["traces"][0]["n"] > 0
    assert not page.errors  # type: ignore[attr-defined]


def test_second_tab_shares_the_session_and_gets_notifications(page: Page, browser,
                                                              explorer) -> None:
    from conftest import VIEWPORT
    from pageutil import wait_plots

    ctx = browser.new_context(viewport=VIEWPORT)
    try:
        other = ctx.new_page()
        other.goto(page.url)
        expect(other.get_by_text("Connected", exact=True)).to_be_visible(timeout=20_000)
        wait_plots(other)
        gen = explorer.view.shown.generation
        wait_plot(other, "torque [N m]", f"p => p.generation >= {gen}")
        expect(input_of(other, explorer.parameters.handles["simulation.duration"])).to_have_value("2")
        explorer.set_parameter("mesh2.stiffness_variation", 1.5)  # refused by the model
        for pg in (page, other):
            expect(pg.get_by_text("<= 0.99").first).to_be_visible(timeout=10_000)
        explorer.set_parameter("mesh2.stiffness_variation", 0.1)
    finally:
        ctx.close()


def test_preset_dropdown_switches_drivelines(page: Page, explorer) -> None:
    select = input_of(page, explorer.preset_select)
    select.click()
    page.get_by_role("option", name="two_disk_shaft").click()
    p = wait_plot(page, "torque [N m]", "p => !p.title.startsWith('mesh2') && p.complete",
                  timeout=30_000)
    element = explorer.view.element.value
    assert p["title"].startswith(element)
    assert explorer.driveline.name != "locomotive"
    expect(page.get_by_text(f"**{explorer.driveline.name}**", exact=False)).to_have_count(0)
    expect(page.get_by_text(explorer.driveline.name, exact=True).first).to_be_visible()
    assert "mesh2.backlash" not in explorer.parameters.handles
