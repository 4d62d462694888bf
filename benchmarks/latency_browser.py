"""Slider-to-plot latency of the explorer, measured in a real (headless Chromium) page.

For each of N changes of the ``mesh2`` backlash slider (keyboard arrow on the slider
thumb; by default always upwards, so every change is a driveline never computed before and
none is served from the worker's cache), the page records the ``keydown`` time and the time
of the first ``plotly_afterplot`` of the torque plot whose ``layout.meta.generation`` is
newer than the one shown before the key press, both with ``performance.now()`` in the page:
the latency is what the user sees, including the websocket, the Python callback, the
worker's cancellation of the running job, the first chunk, the figure and plotly's drawing.

Changes are spaced so that each one lands while the previous run is still computing (the
cancellation path) as long as a run takes longer than the spacing. At the end one change
is left to run to completion: the time until the page shows the complete run is the "full
run in the page".

Where the time goes (the ``breakdown`` in the JSON and the table printed at the end), each
change split into consecutive parts, from events recorded on both sides (the server's
``time.time()`` and the page's ``performance.timeOrigin + performance.now()``, one clock
on one machine):

* ``key->callback``: keydown in the page -> the explorer's parameter callback in Python;
* ``callback->first chunk``: cancelling the running chunk, building the new
  ``solver.Run`` and computing its first chunk;
* ``first chunk->torque sent``: building the torque figure and assigning it to the plot;
* ``sent->plotly starts``: websocket, viser's decoding worker, and the page's main thread
  finishing whatever it was doing (long tasks are counted: a 3D frame, other plots);
* ``plotly starts->drawn``: ``Plotly.react`` of the torque plot until its
  ``plotly_afterplot`` (other plots of the same message batch included);

and per change: plot updates sent by the server and their JSON bytes, ``Plotly.react``
calls in the page and their total time, Python GC pauses. For the full run: the kernel's
wall time (sum of the chunks), chunks, partial results published, the time from the last
chunk to the final torque plot sent, and to drawn.

Usage::

    python benchmarks/latency_browser.py [--changes 20] [--preset assets/locomotive.toml]
        [--spacing 0.6] [--alternate] [--envmap] [--full-timeout 300] [--json out.json]

Budget (issue 5): median and worst <= 300 ms for the locomotive; full 10 s run-up <= 1.5 s.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import statistics
import sys
import threading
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

TORQUE = "torque [N m]"
"""Part of the torque plot's title."""

JS_INIT = r"""
(() => {
  const T = () => performance.timeOrigin + performance.now();
  const lat = window.__lat = {keys: [], plots: [], batches: [], react: [], long: []};
  document.addEventListener('keydown', () => lat.keys.push(T()), true);
  try {
    new PerformanceObserver(l => l.getEntries().forEach(e =>
        lat.long.push([performance.timeOrigin + e.startTime, e.duration])))
      .observe({type: 'longtask', buffered: true});
  } catch (e) {}
  // viser decodes the websocket in a worker and posts message batches to the page
  const NativeWorker = window.Worker;
  window.Worker = function (...args) {
    const w = new NativeWorker(...args);
    w.addEventListener('message', e => {
      const d = e.data;
      if (d && d.type === 'message_batch') {
        const plots = d.messages.filter(m => m.updates && '_plotly_json_str' in m.updates).length;
        lat.batches.push([T(), d.messages.length, plots]);
      }
    });
    return w;
  };
  window.Worker.prototype = NativeWorker.prototype;
  // time every Plotly.react (viser loads plotly.js with a script message)
  let plotly;
  Object.defineProperty(window, 'Plotly', {configurable: true, get() { return plotly; },
    set(v) {
      plotly = v;
      const react = v.react;
      v.react = function (gd, data, layout) {
        const t0 = T();
        const out = react.apply(this, arguments);
        lat.react.push([t0, T(), (layout && layout.title && layout.title.text) || '',
                        (layout && layout.meta && layout.meta.generation) || 0]);
        return out;
      };
    }});
})();
"""

JS_HOOK = """() => {
  let n = 0;
  for (const gd of document.querySelectorAll('.js-plotly-plot')) {
    if (gd.__latHooked) continue;
    gd.__latHooked = true; n++;
    gd.on('plotly_afterplot', () => {
      const m = gd.layout.meta || {};
      window.__lat.plots.push({t: performance.timeOrigin + performance.now(),
                               gen: m.generation || 0, complete: !!m.complete,
                               title: (gd.layout.title && gd.layout.title.text) || ''});
    });
  }
  return n;
}"""

JS_GEN = f"""() => {{ const g = Array.from(document.querySelectorAll('.js-plotly-plot'))
  .find(g => g.layout && g.layout.title && g.layout.title.text.includes('{TORQUE}'));
  return (g.layout.meta || {{}}).generation || 0; }}"""

JS_FIRST_NEWER = f"""([gen, complete]) => {{
  const p = window.__lat.plots.find(p => p.title.includes('{TORQUE}') && p.gen > gen
                                        && (!complete || p.complete));
  return p ? p.t : null; }}"""


class ServerProbe:
    """Timestamps (epoch ms) of what the explorer does, recorded in its own process."""

    def __init__(self, app) -> None:
        import viser._gui_handles as handles

        self.events: list[tuple] = []
        self._handles = handles
        self._prop = prop = handles.GuiPlotlyHandle.figure
        events = self.events

        def set_figure(h, fig):
            prop.fset(h, fig)
            layout = fig.layout
            meta = layout.meta if isinstance(layout.meta, dict) else {}
            events.append(("figure", 1e3 * time.time(), {
                "title": layout.title.text or "", "gen": meta.get("generation", 0),
                "complete": bool(meta.get("complete")), "bytes": len(h._plotly_json_str),
                "thread": threading.current_thread().name}))

        handles.GuiPlotlyHandle.figure = property(prop.fget, set_figure)

        set_parameter = app.set_parameter

        def timed_set_parameter(path, value):
            events.append(("callback", 1e3 * time.time(), value))
            return set_parameter(path, value)

        app.set_parameter = timed_set_parameter

        make_run = app.worker._make_run

        def timed_make_run(driveline):
            t0 = 1e3 * time.time()
            run = make_run(driveline)
            events.append(("run", t0, 1e3 * time.time()))
            advance = run.advance

            def timed_advance(seconds=None):
                a, s0, c0 = 1e3 * time.time(), run.time, time.thread_time()
                advance(seconds)
                events.append(("chunk", a, 1e3 * time.time(), s0, run.time, run.done,
                               1e3 * (time.thread_time() - c0)))

            run.advance = timed_advance
            return run

        app.worker._make_run = timed_make_run
        self._gc_start = 0.0

        def on_gc(phase, info):
            if phase == "start":
                self._gc_start = time.perf_counter()
            else:
                events.append(("gc", 1e3 * time.time(),
                               1e3 * (time.perf_counter() - self._gc_start), info["generation"]))

        self._on_gc = on_gc
        gc.callbacks.append(on_gc)

    def close(self) -> None:
        self._handles.GuiPlotlyHandle.figure = self._prop
        if self._on_gc in gc.callbacks:
            gc.callbacks.remove(self._on_gc)

    def of(self, kind: str, lo: float = -1e300, hi: float = 1e300) -> list[tuple]:
        return [e for e in self.events if e[0] == kind and lo <= e[1] < hi]


def _cpu_times() -> tuple[float, float] | None:
    """(busy, total) jiffies of the whole machine (/proc/stat), None where unreadable."""
    try:
        v = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return None
    return float(sum(v) - v[3] - v[4]), float(sum(v))


def _busy_cores(a, b) -> float | None:
    """Cores busy on average between two :func:`_cpu_times` (every process, also other
    users' on a shared machine)."""
    if a is None or b is None or b[1] <= a[1]:
        return None
    return round((os.cpu_count() or 1) * (b[0] - a[0]) / (b[1] - a[1]), 2)


def _overlap(intervals, lo: float, hi: float) -> float:
    return sum(max(0.0, min(hi, t + d) - max(lo, t)) for t, d in intervals)


def change_breakdown(probe: ServerProbe, lat: dict, key: float, drawn: float, gen: int,
                     window_end: float) -> dict:
    """The parts of one change's latency (ms) and what was sent and drawn meanwhile."""
    out: dict = {"total": drawn - key, "generation": gen}
    callbacks = probe.of("callback", key - 5, drawn)
    callback = callbacks[0][1] if callbacks else None
    sent = [e for e in probe.of("figure", key, drawn)
            if TORQUE in e[2]["title"] and e[2]["gen"] == gen]
    sent_t = sent[0][1] if sent else None
    runs = probe.of("run", callback or key, sent_t or drawn)
    chunks = [e for e in probe.of("chunk", callback or key, sent_t or drawn) if e[3] == 0.0]
    react = [r for r in lat["react"] if TORQUE in r[2] and r[3] == gen and key <= r[0] <= drawn]
    out["cache_hit"] = not runs
    if callback is not None:
        out["key->callback"] = callback - key
    if callback is not None and chunks:
        out["callback->first chunk"] = chunks[0][2] - callback
        out["run construction"] = runs[0][2] - runs[0][1] if runs else None
        out["first chunk"] = chunks[0][2] - chunks[0][1]
        out["waiting for the old chunk"] = (runs[0][1] - callback) if runs else None
        if sent_t is not None:
            out["first chunk->torque sent"] = sent_t - chunks[0][2]
    if callback is not None and sent_t is not None:
        out["callback->torque sent"] = sent_t - callback
    if sent_t is not None and react:
        out["sent->plotly starts"] = react[0][0] - sent_t
        out["plotly starts->drawn"] = drawn - react[0][0]
        out["page long tasks while waiting"] = _overlap(lat["long"], sent_t, react[0][0])
    out["page long tasks key->drawn"] = _overlap(lat["long"], key, drawn)
    figs = probe.of("figure", key, window_end)
    out["plot updates sent"] = len(figs)
    out["plot updates sent by playback"] = sum(1 for e in figs if e[2]["thread"] == "playback")
    out["plot bytes sent"] = sum(e[2]["bytes"] for e in figs)
    reacts = [r for r in lat["react"] if key <= r[0] < window_end]
    out["Plotly.react calls"] = len(reacts)
    out["Plotly.react ms"] = sum(r[1] - r[0] for r in reacts)
    gcs = probe.of("gc", key, drawn)
    out["gc pauses ms"] = sum(e[2] for e in gcs)
    return out


def full_breakdown(probe: ServerProbe, lat: dict, key: float, drawn: float) -> dict:
    callbacks = probe.of("callback", key - 5, drawn)
    callback = callbacks[0][1] if callbacks else key
    runs = probe.of("run", callback, drawn)
    out: dict = {"total_s": (drawn - key) / 1e3}
    if not runs:
        out["cache_hit"] = True
        return out
    start = runs[-1][1]
    chunks = probe.of("chunk", start, drawn)
    done = [c for c in chunks if c[5]]
    figs = [e for e in probe.of("figure", start, drawn) if TORQUE in e[2]["title"]]
    final = [e for e in figs if e[2]["complete"]]
    out.update({
        "key->callback_ms": callback - key,
        "run construction_ms": runs[-1][2] - runs[-1][1],
        "kernel_s": sum(c[2] - c[1] for c in chunks) / 1e3,
        "kernel CPU_s": sum(c[6] for c in chunks) / 1e3,
        "chunks": len(chunks),
        "between chunks_s": ((done[0][2] if done else drawn) - chunks[0][1]) / 1e3
                            - sum(c[2] - c[1] for c in chunks) / 1e3 if chunks else None,
        "partial torque plots": sum(1 for e in figs if not e[2]["complete"]
                                    and e[2]["thread"] != "playback"),
        "plot updates sent by playback": sum(1 for e in probe.of("figure", start, drawn)
                                             if e[2]["thread"] == "playback"),
        "plot bytes sent": sum(e[2]["bytes"] for e in probe.of("figure", start, drawn)),
        "gc pauses_ms": sum(e[2] for e in probe.of("gc", callback, drawn)),
    })
    if done:
        out["last chunk->final torque sent_ms"] = (final[0][1] - done[0][2]) if final else None
    if final:
        out["final torque sent->drawn_ms"] = drawn - final[0][1]
    # the other plots (acceleration, spectrum) showing the complete run too
    complete = {}
    for p in lat["plots"]:
        if p["complete"] and p["t"] >= key and p["title"] not in complete:
            complete[p["title"]] = p["t"]
    if len(complete) >= 3:
        out["all plots complete_s"] = (max(complete.values()) - key) / 1e3
    return out


def summarize(rows: list[dict]) -> dict:
    """Median and worst of every numeric part over the changes."""
    keys: list[str] = []
    for r in rows:
        keys += [k for k, v in r.items() if k not in keys and k != "generation"
                 and isinstance(v, (int, float)) and not isinstance(v, bool)]
    out: dict = {}
    for k in keys:
        vals = [r[k] for r in rows if isinstance(r.get(k), (int, float))
                and not isinstance(r.get(k), bool)]
        out[k] = {"median": round(statistics.median(vals), 1), "worst": round(max(vals), 1)}
    out["cache hits"] = sum(1 for r in rows if r.get("cache_hit"))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--changes", type=int, default=20)
    ap.add_argument("--preset", default=str(ROOT / "assets" / "locomotive.toml"))
    ap.add_argument("--spacing", type=float, default=0.6,
                    help="seconds between a plot update and the next change")
    ap.add_argument("--alternate", action="store_true",
                    help="alternate right/left (every other value is then a cache hit once "
                         "its run has finished) instead of always moving right")
    ap.add_argument("--envmap", action="store_true", help="keep the environment map on")
    ap.add_argument("--full-timeout", type=float, default=300.0,
                    help="seconds to wait for the complete run at the end (0: skip)")
    ap.add_argument("--json", help="write the numbers to this file")
    ap.add_argument("--raw", help="write every recorded event (server and page) to this file")
    args = ap.parse_args()

    from playwright.sync_api import expect, sync_playwright

    from explorer.cli import start

    if not os.path.exists(CHROMIUM):
        sys.exit(f"no chromium at {CHROMIUM}")
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    app = start(args.preset, port=0, envmap=args.envmap, wait=None)
    startup = time.perf_counter() - t0
    handle = app.parameters.handles.get("mesh2.backlash")
    if handle is None:
        sys.exit("the preset has no mesh2 backlash slider")
    probe = ServerProbe(app)
    marks: list[tuple[float, float, int, bool]] = []  # key, drawn, generation, last
    machine_busy = None
    lat: dict = {}
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True,
                                        args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.add_init_script(JS_INIT)
            page.goto(f"http://127.0.0.1:{app.server.get_port()}/")
            expect(page.get_by_text("Connected", exact=True)).to_be_visible(timeout=30_000)
            page.wait_for_function(
                "() => Array.from(document.querySelectorAll('.js-plotly-plot')).some(g =>"
                " g.layout && g.layout.meta && g.layout.meta.generation > 0)", timeout=120_000)
            time.sleep(1.0)
            page.evaluate(JS_HOOK)
            thumb = page.locator(f'[id="{handle._impl.uuid}"] [role="slider"]')
            thumb.focus()
            for i in range(args.changes + 1):
                last = i == args.changes
                if last and not args.full_timeout:
                    break
                gen = page.evaluate(JS_GEN)
                n_keys = page.evaluate("() => window.__lat.keys.length")
                thumb.press("ArrowLeft" if args.alternate and i % 2 else "ArrowRight")
                page.wait_for_function(f"() => window.__lat.keys.length > {n_keys}")
                key_t = page.evaluate(f"() => window.__lat.keys[{n_keys}]")
                if last:
                    cpu0 = _cpu_times()
                timeout = args.full_timeout * 1000 if last else 30_000
                drawn = page.wait_for_function(JS_FIRST_NEWER, arg=[gen, last], timeout=timeout,
                                               polling="raf").json_value()
                marks.append((key_t, drawn, app.worker.generation, last))
                if last:
                    machine_busy = _busy_cores(cpu0, _cpu_times())
                what = "complete run" if last else "first plot"
                print(f"change {i + 1:2d}: {drawn - key_t:6.0f} ms to the {what} in the page",
                      flush=True)
                if not last:
                    time.sleep(args.spacing)
            time.sleep(0.5)
            lat = page.evaluate("() => window.__lat")
            browser.close()
    finally:
        probe.close()
        app.stop()
        app.server.stop()

    rows, full = [], None
    for k, (key_t, drawn, gen, last) in enumerate(marks):
        end = marks[k + 1][0] if k + 1 < len(marks) else drawn
        if last:
            full = full_breakdown(probe, lat, key_t, drawn)
            if machine_busy is not None:
                full["machine busy_cores"] = machine_busy
        else:
            rows.append(change_breakdown(probe, lat, key_t, drawn, gen, end))
    latencies = [r["total"] / 1e3 for r in rows]
    breakdown = summarize(rows) if rows else {}
    report = {
        "preset": Path(args.preset).stem,
        "changes": len(latencies),
        "median_ms": round(1000 * statistics.median(latencies), 1),
        "worst_ms": round(1000 * max(latencies), 1),
        "best_ms": round(1000 * min(latencies), 1),
        "key_to_callback_median_ms": breakdown.get("key->callback", {}).get("median"),
        "callback_to_sent_median_ms": breakdown.get("callback->torque sent", {}).get("median"),
        "full_run_in_page_s": None if full is None else round(full["total_s"], 2),
        "startup_s": round(startup, 2),
        "load_average": [round(load0, 2), round(os.getloadavg()[0], 2)],
        "breakdown": breakdown,
        "full_run_breakdown": full,
        "per_change": rows,
    }
    print("\nwhere the time goes, per change (ms unless noted): median / worst")
    for k, v in breakdown.items():
        if isinstance(v, dict):
            print(f"  {k:34s} {v['median']:9.1f} / {v['worst']:9.1f}")
        else:
            print(f"  {k:34s} {v}")
    if full:
        print("full run:")
        for k, v in full.items():
            print(f"  {k:34s} {v if not isinstance(v, float) else round(v, 3)}")
    summary = {k: v for k, v in report.items() if k not in ("breakdown", "per_change",
                                                           "full_run_breakdown")}
    print(json.dumps(summary, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
    if args.raw:
        Path(args.raw).write_text(json.dumps({"marks": marks, "server": probe.events,
                                              "page": lat}, default=str))


if __name__ == "__main__":
    main()
