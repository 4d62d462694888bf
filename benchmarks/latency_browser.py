"""Slider-to-plot latency of the explorer, measured in a real (headless Chromium) page.

For each of N changes of the ``mesh2`` backlash slider (keyboard arrow on the slider
thumb, alternating right/left), the page records the ``keydown`` time and the time of the
first ``plotly_afterplot`` of the torque plot whose ``layout.meta.generation`` is newer than
the one shown before the key press, both with ``performance.now()`` in the page: the
latency is what the user sees, including the websocket, the Python callback, the worker's
cancellation of the running job, the first chunk, the figure and plotly's drawing.

Changes are spaced so that each one lands while the previous run is still computing (the
cancellation path). At the end one change is left to run to completion: the time until the
page shows the complete run is the "full run in the page".

Usage::

    python benchmarks/latency_browser.py [--changes 20] [--preset assets/locomotive.toml]
        [--spacing 0.6] [--envmap] [--full-timeout 300] [--json out.json]

Budget (issue 5): median and worst <= 300 ms for the locomotive; full 10 s run-up <= 1.5 s.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

CHROMIUM = "/usr/lib/chromium/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--disable-dev-shm-usage",
]

JS_INSTALL = """() => {
  const gd = Array.from(document.querySelectorAll('.js-plotly-plot'))
      .find(g => g.layout && g.layout.title && g.layout.title.text.includes('torque [N m]'));
  window.__lat = {keys: [], plots: []};
  document.addEventListener('keydown',
      () => window.__lat.keys.push(performance.timeOrigin + performance.now()), true);
  gd.on('plotly_afterplot', () => {
    const m = gd.layout.meta || {};
    window.__lat.plots.push({t: performance.timeOrigin + performance.now(),
                             gen: m.generation || 0,
                             complete: !!m.complete});
  });
  return (gd.layout.meta || {}).generation || 0;
}"""

JS_GEN = """() => { const g = Array.from(document.querySelectorAll('.js-plotly-plot'))
  .find(g => g.layout && g.layout.title && g.layout.title.text.includes('torque [N m]'));
  return (g.layout.meta || {}).generation || 0; }"""

JS_FIRST_NEWER = """([gen, complete]) => {
  const p = window.__lat.plots.find(p => p.gen > gen && (!complete || p.complete));
  return p ? p.t : null; }"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--changes", type=int, default=20)
    ap.add_argument("--preset", default=str(ROOT / "assets" / "locomotive.toml"))
    ap.add_argument("--spacing", type=float, default=0.6,
                    help="seconds between a plot update and the next change")
    ap.add_argument("--envmap", action="store_true", help="keep the environment map on")
    ap.add_argument("--full-timeout", type=float, default=300.0,
                    help="seconds to wait for the complete run at the end (0: skip)")
    ap.add_argument("--json", help="write the numbers to this file")
    args = ap.parse_args()

    from playwright.sync_api import expect, sync_playwright

    from explorer.cli import start

    if not os.path.exists(CHROMIUM):
        sys.exit(f"no chromium at {CHROMIUM}")
    t0 = time.perf_counter()
    app = start(args.preset, port=0, envmap=args.envmap, wait=None)
    startup = time.perf_counter() - t0
    handle = app.parameters.handles.get("mesh2.backlash")
    if handle is None:
        sys.exit("the preset has no mesh2 backlash slider")
    latencies: list[float] = []
    server_side: list[float] = []
    to_callback: list[float] = []
    callbacks: list[float] = []  # epoch seconds of each parameter callback
    set_parameter = app.set_parameter

    def timed_set_parameter(path, value):
        callbacks.append(time.time())
        return set_parameter(path, value)

    app.set_parameter = timed_set_parameter
    full_run = None
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True,
                                        args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(f"http://127.0.0.1:{app.server.get_port()}/")
            expect(page.get_by_text("Connected", exact=True)).to_be_visible(timeout=30_000)
            page.wait_for_function(
                "() => Array.from(document.querySelectorAll('.js-plotly-plot')).some(g =>"
                " g.layout && g.layout.meta && g.layout.meta.generation > 0)", timeout=120_000)
            time.sleep(1.0)
            page.evaluate(JS_INSTALL)
            thumb = page.locator(f'[id="{handle._impl.uuid}"] [role="slider"]')
            thumb.focus()
            for i in range(args.changes + 1):
                last = i == args.changes
                gen = page.evaluate(JS_GEN)
                n_keys = page.evaluate("() => window.__lat.keys.length")
                thumb.press("ArrowRight" if i % 2 == 0 else "ArrowLeft")
                page.wait_for_function(f"() => window.__lat.keys.length > {n_keys}")
                key_t = page.evaluate(f"() => window.__lat.keys[{n_keys}]")
                if last:
                    if not args.full_timeout:
                        break
                    done_t = page.wait_for_function(
                        JS_FIRST_NEWER, arg=[gen, True], timeout=args.full_timeout * 1000,
                        polling=50).json_value()
                    full_run = (done_t - key_t) / 1000.0
                    break
                plot_t = page.wait_for_function(JS_FIRST_NEWER, arg=[gen, False],
                                                timeout=30_000, polling="raf").json_value()
                latencies.append((plot_t - key_t) / 1000.0)
                new_gen = app.worker.generation
                note = ""
                if new_gen in app.first_shown and callbacks:
                    server_side.append(app.first_shown[new_gen])
                    to_callback.append(callbacks[-1] - key_t / 1000.0)
                    sent = callbacks[-1] + server_side[-1]
                    note = (f" (key->callback {1000 * to_callback[-1]:.0f} ms, callback->plot sent "
                            f"{1000 * server_side[-1]:.0f} ms, sent->drawn "
                            f"{plot_t - 1000 * sent:.0f} ms)")
                print(f"change {i + 1:2d}: {1000 * latencies[-1]:6.0f} ms in the page{note}",
                      flush=True)
                time.sleep(args.spacing)
            browser.close()
    finally:
        app.stop()
        app.server.stop()

    report = {
        "preset": Path(args.preset).stem,
        "changes": len(latencies),
        "median_ms": round(1000 * statistics.median(latencies), 1),
        "worst_ms": round(1000 * max(latencies), 1),
        "best_ms": round(1000 * min(latencies), 1),
        "key_to_callback_median_ms":
            round(1000 * statistics.median(to_callback), 1) if to_callback else None,
        "callback_to_sent_median_ms":
            round(1000 * statistics.median(server_side), 1) if server_side else None,
        "full_run_in_page_s": None if full_run is None else round(full_run, 2),
        "startup_s": round(startup, 2),
    }
    print(json.dumps(report, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
