"""The driveline editor in a real browser: build a chain from nothing, run, save, reload.

One page for the module (the conftest's fixtures, a fresh explorer on the locomotive);
the tests run in file order and build on each other.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from playwright.sync_api import Page, expect

import solver
from pageutil import input_of, plot, wait_plot

pytestmark = pytest.mark.e2e

ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts"
state: dict = {}


def pick(page: Page, handle, option: str) -> None:
    """Choose `option` in a viser dropdown."""
    input_of(page, handle).click()
    page.get_by_role("option", name=option, exact=True).click()
    expect(input_of(page, handle)).to_have_value(option)


def add(page: Page, explorer, kind: str, where_prefix: str) -> None:
    ed = explorer.editor
    n = len(ed.draft.names())
    pick(page, ed.kind, kind)
    # the server fills the "where" options in its callback of the kind change: wait for it
    # (on a loaded machine it can come after the dropdown shows the new kind)
    until(page, lambda: any(o.startswith(where_prefix) for o in ed.where.options),
          f"no '{where_prefix}' option in {ed.where.options}")
    where = next(o for o in ed.where.options if o.startswith(where_prefix))
    pick(page, ed.where, where)
    page.get_by_role("button", name="Add", exact=True).click()
    until(page, lambda: len(ed.draft.names()) > n, ed.note.content)


def text_input(page: Page, handle):
    """The <input> of a viser text widget (its id is Mantine's, not the handle's uuid)."""
    uuid = handle._impl.uuid
    return page.locator(f'xpath=//label[@for="{uuid}"]/ancestor::div'
                        '[contains(@class, "Flex-root")][1]//input')


def until(page: Page, condition, message: str = "", timeout_ms: int = 10_000) -> None:
    """Wait (letting the page run) until the server side satisfies `condition`."""
    for _ in range(timeout_ms // 50):
        if condition():
            return
        page.wait_for_timeout(50)
    assert condition(), message


def test_build_a_geared_chain_from_an_empty_driveline(page: Page, explorer) -> None:
    ed = explorer.editor
    page.get_by_text("Edit driveline", exact=True).click()  # open the folder
    page.get_by_role("button", name="New empty driveline").click()
    expect(page.get_by_text("Not valid yet").first).to_be_visible(timeout=10_000)
    assert explorer.driveline.name == "locomotive"  # the last valid one keeps running

    add(page, explorer, "body", "first body")
    add(page, explorer, "shaft", "append at the end")
    add(page, explorer, "gear", "append at the end")
    add(page, explorer, "shaft", "append at the end")
    add(page, explorer, "torque: constant", "on body1")
    d = ed.draft.driveline
    assert d is not None, ed.draft.error
    assert [b.name for b in d.bodies] == ["body1", "body2", "body3", "body4"]
    assert [(s.from_, s.to) for s in d.shafts] == [("body1", "body2"), ("body3", "body4")]
    assert [(g.from_, g.to) for g in d.gears] == [("body2", "body3")]
    expect(page.get_by_text("is valid and running").first).to_be_visible()

    # a refused value is shown under its field and notified; what was typed stays
    pick(page, ed.element, "simulation: run settings")
    until(page, lambda: ed.selected == "simulation" and "duration" in ed.field_handles)
    duration = text_input(page, ed.field_handles["duration"])
    duration.fill("-2")
    expect(page.get_by_text("got -2.0, must be > 0 [s]").first).to_be_visible(timeout=10_000)
    expect(page.get_by_text("Invalid value").first).to_be_visible(timeout=10_000)
    expect(duration).to_have_value("-2")
    assert explorer.driveline.simulation.duration == 1.0
    duration.fill("0.2")
    p = wait_plot(page, "torque [N m]",
                  "p => p.complete && p.title.startsWith('gear1') && Math.abs(p.t_end - 0.2) < 1e-6",
                  timeout=60_000)
    assert explorer.driveline == ed.draft.driveline
    assert explorer.driveline.simulation.duration == 0.2
    assert p["traces"][-1]["n"] > 10 and max(map(abs, p["traces"][-1]["y"])) > 0
    state["plot"] = p
    state["driveline"] = explorer.driveline


def test_save_downloads_a_file_the_cli_accepts(page: Page, explorer, tmp_path_factory) -> None:
    with page.expect_download(timeout=15_000) as info:
        page.get_by_role("button", name="Save driveline (TOML)").click()
    download = info.value
    assert download.suggested_filename == "untitled.toml"
    path = tmp_path_factory.mktemp("saved") / download.suggested_filename
    download.save_as(path)
    text = path.read_text()
    assert solver.loads(text) == state["driveline"]
    assert text == solver.dumps(state["driveline"])
    state["file"] = path


def test_reload_the_saved_file_shows_the_same_plot(page: Page, explorer) -> None:
    # go somewhere else first, so the upload really brings the chain back
    explorer.load_preset("two_disk_shaft")
    wait_plot(page, "torque [N m]", "p => p.title.startsWith('shaft') && p.complete", timeout=60_000)
    with page.expect_file_chooser(timeout=10_000) as chooser:
        page.get_by_text("Load driveline (TOML)", exact=True).click()
    chooser.value.set_files(str(state["file"]))
    p = wait_plot(page, "torque [N m]",
                  "p => p.complete && p.title.startsWith('gear1') && Math.abs(p.t_end - 0.2) < 1e-6",
                  timeout=60_000)
    assert explorer.driveline == state["driveline"]
    assert explorer.editor.draft.driveline == state["driveline"]
    before = state["plot"]
    assert p["title"] == before["title"]
    assert [t["name"] for t in p["traces"]] == [t["name"] for t in before["traces"]]
    for new, old in zip(p["traces"], before["traces"]):
        assert new["x"] == old["x"] and new["y"] == old["y"]
    expect(page.get_by_text("loaded untitled.toml").first).to_be_visible()
    assert not page.errors  # type: ignore[attr-defined]


def test_undo_and_screenshot(page: Page, explorer) -> None:
    ed = explorer.editor
    pick(page, ed.element, "gear1 (gear)")
    until(page, lambda: ed.selected == "gear1" and "backlash" in ed.field_handles)
    backlash = text_input(page, ed.field_handles["backlash"])
    backlash.fill("0.0002")
    page.wait_for_timeout(800)
    assert explorer.driveline.element("gear1").backlash == 0.0002
    page.get_by_role("button", name="Undo", exact=True).click()
    page.wait_for_timeout(500)
    assert explorer.driveline.element("gear1").backlash == 0.0
    page.get_by_role("button", name="Redo", exact=True).click()
    page.wait_for_timeout(500)
    assert explorer.driveline.element("gear1").backlash == 0.0002
    # the editor with a refused value under its field, for a look (test-artifacts/)
    mesh = text_input(page, ed.field_handles["mesh_stiffness"])
    mesh.fill("-5")
    expect(page.get_by_text("got -5.0, must be > 0 [N/m]").first).to_be_visible(timeout=10_000)
    page.get_by_text("got -5.0, must be > 0 [N/m]").last.scroll_into_view_if_needed()
    page.mouse.move(700, 780)  # no tooltip over the panel
    ARTIFACTS.mkdir(exist_ok=True)
    page.wait_for_timeout(1000)
    page.screenshot(path=str(ARTIFACTS / "editor.png"))
    assert explorer.driveline.element("gear1").mesh_stiffness == 1e8  # still the last valid
    mesh.fill("2e8")
    until(page, lambda: explorer.driveline.element("gear1").mesh_stiffness == 2e8)
    assert plot(page, "torque [N m]") is not None
