"""Alternating A/B of the 3D view's render quality in one headless Chromium page.

Starts an explorer on the car preset (no environment map, as ``python -m explorer
--no-envmap``; with ``--envmap`` the user's default, the environment map on), opens a
1280x800 page, plays the animation and, ROUNDS times, for each quality given (``auto``,
``full``, ``fast``: the "render quality" dropdown), measures the page for SECONDS with the
budget test's counter (tests/e2e/test_scene.py ``JS_FPS``):
requestAnimationFrame callbacks per second and renders that drew a new pose. Prints each
run and the medians. The machine's speed drifts, so compare qualities by their
alternating runs, not with numbers taken at another time.

    python scripts/render_quality_ab.py --rounds 5 --seconds 6 full auto
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "e2e")]

from explorer.scene import RENDER_QUALITIES  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("qualities", nargs="+", choices=RENDER_QUALITIES)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--preset", default="car")
    ap.add_argument("--envmap", action="store_true",
                    help="light the scene with the environment map (the explorer's default)")
    args = ap.parse_args()

    from playwright.sync_api import sync_playwright

    from conftest import CHROMIUM, CHROMIUM_ARGS, VIEWPORT
    from explorer.cli import start
    from test_scene import JS_FPS, JS_RENDER_STATE, _open

    app = start(ROOT / "assets" / f"{args.preset}.toml", host="127.0.0.1", port=0,
                envmap=args.envmap, wait=120)
    runs: dict[str, list[tuple[float, float]]] = {q: [] for q in args.qualities}
    try:
        while app.playback.motion is None:
            time.sleep(0.1)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True,
                                        args=CHROMIUM_ARGS)
            _, page = _open(browser, app, VIEWPORT)  # the e2e tests' way in
            page.wait_for_timeout(3000)
            app.playback.play()
            for r in range(args.rounds):
                for q in args.qualities:
                    app.playback.quality.value = q
                    page.wait_for_timeout(2000)
                    out = page.evaluate(JS_FPS, int(1000 * args.seconds))
                    state = page.evaluate(JS_RENDER_STATE)
                    runs[q].append((out["fps"], out["fresh"]))
                    print(f"{r} {q}: {out['fps']:.1f} fps, new poses {out['fresh']:.1f}/s, "
                          f"canvas {out['canvas'][0]}x{out['canvas'][1]}, "
                          f"without multisampling: {bool(state and state['active'])}",
                          flush=True)
            browser.close()
    finally:
        app.playback.pause()
        app.stop()
        app.server.stop()
    for q, v in runs.items():
        fps, fresh = [a for a, _ in v], [b for _, b in v]
        print(f"{q}: median {statistics.median(fps):.1f} fps {[round(x, 1) for x in fps]}, "
              f"new poses {statistics.median(fresh):.1f}/s {[round(x, 1) for x in fresh]}")


if __name__ == "__main__":
    main()
