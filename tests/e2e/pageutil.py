"""Helpers to read and drive the explorer page (Playwright sync API)."""

from __future__ import annotations

from typing import Any

JS_PLOT = """(sub) => {
  for (const g of document.querySelectorAll('.js-plotly-plot')) {
    const t = g.layout && g.layout.title && g.layout.title.text;
    if (!t || !t.includes(sub) || !g._fullData) continue;
    const meta = g.layout.meta || {};
    return {title: t, generation: meta.generation || 0, complete: !!meta.complete,
            t_end: meta.t_end || 0,
            traces: g._fullData.map(d => ({name: d.name, n: d.x.length,
                                           x: Array.from(d.x), y: Array.from(d.y)}))};
  }
  return null;
}"""


def wait_plots(page, timeout: float = 30_000) -> None:
    """Until the three plots are drawn with data."""
    page.wait_for_function(
        "() => { const g = document.querySelectorAll('.js-plotly-plot');"
        " return g.length >= 3 && Array.from(g).every(p => p._fullData && p._fullData.length > 0"
        " && p.layout.meta && p.layout.meta.generation > 0); }",
        timeout=timeout,
    )


def plot(page, title_part: str) -> dict[str, Any] | None:
    """The plot whose title contains `title_part`: meta and traces (x, y lists)."""
    return page.evaluate(JS_PLOT, title_part)


def wait_plot(page, title_part: str, predicate_js: str, timeout: float = 30_000) -> dict:
    """Wait until ``predicate_js(plot)`` holds for the plot titled `title_part`.

    `predicate_js` is a JS arrow function of the object returned by :func:`plot`.
    """
    page.wait_for_function(
        f"(sub) => {{ const p = ({JS_PLOT})(sub); return p !== null && ({predicate_js})(p); }}",
        arg=title_part,
        timeout=timeout,
    )
    return plot(page, title_part)


def handle_id(handle: Any) -> str:
    """The DOM id of a viser GUI input (its uuid): the label's ``for`` and the input id."""
    return handle._impl.uuid


def slider_thumb(page, handle: Any):
    return page.locator(f'[id="{handle_id(handle)}"] [role="slider"]')


def input_of(page, handle: Any):
    return page.locator(f'[id="{handle_id(handle)}"]')
