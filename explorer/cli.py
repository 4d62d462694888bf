"""Start the explorer: warm the kernel, start the server, compute the first result.

``python -m explorer [FILE.toml] [--host 127.0.0.1] [--port 8080] [--no-envmap]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import viser

from .app import ASSETS, DEFAULT_PRESET, Explorer, Options

NO_ENVMAP_ENV = "WAVETRAIN_NO_ENVMAP"
"""Set to 1 to start without the environment map (fast headless-browser tests)."""


def warm_up() -> float:
    """Compile (or load from numba's on-disk cache) the solver kernel; seconds taken."""
    t0 = time.perf_counter()
    try:
        from solver.runner import warm_up as solver_warm_up
    except ImportError:
        return 0.0
    solver_warm_up()
    return time.perf_counter() - t0


def start(
    preset: Path | str | None = None,
    *,
    host: str = "127.0.0.1",
    port: int = 8080,
    envmap: bool | None = None,
    wait: float | None = 120.0,
    options: Options | None = None,
) -> Explorer:
    """Start an explorer and return it (the server runs in its own threads).

    Args:
        preset: driveline file shown first (default ``assets/locomotive.toml``).
        host, port: where to listen; port 0 picks a free port (read ``server.get_port()``;
            viser also moves to the next port silently when the asked one is busy).
        envmap: environment map in the 3D view (default: on unless ``WAVETRAIN_NO_ENVMAP=1``).
        wait: seconds to wait for the first complete result (None: do not wait).
    """
    path = Path(preset) if preset else ASSETS / f"{DEFAULT_PRESET}.toml"
    if envmap is None:
        envmap = os.environ.get(NO_ENVMAP_ENV, "") not in ("1", "true", "yes")
    opts = options or Options()
    opts.envmap = envmap
    warm_up()
    server = viser.ViserServer(host=host, port=port, verbose=False)
    try:
        app = Explorer(server, path, options=opts)
    except BaseException:
        server.stop()
        raise
    if wait:
        app.worker.wait_idle(wait)
    return app


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m explorer",
                                 description="Wavetrain: live what-if explorer in the browser")
    ap.add_argument("file", nargs="?", help="driveline file (default: assets/locomotive.toml)")
    ap.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    ap.add_argument("--port", type=int, default=8080, help="port (default 8080; 0 = any free)")
    ap.add_argument("--no-envmap", action="store_true",
                    help=f"no environment map in the 3D view (also {NO_ENVMAP_ENV}=1)")
    ap.add_argument("--no-wait", action="store_true",
                    help="serve before the first result is complete")
    args = ap.parse_args(argv)
    if args.file and not Path(args.file).is_file():
        sys.exit(f"python -m explorer: no such file: {args.file}")
    print("compiling the solver kernel (cached after the first time)…", flush=True)
    try:
        app = start(args.file, host=args.host, port=args.port,
                    envmap=False if args.no_envmap else None,
                    wait=None if args.no_wait else 600.0)
    except Exception as exc:  # a bad file: one line, no traceback
        sys.exit(f"python -m explorer: {exc}")
    server = app.server
    host = server.get_host()
    shown = "127.0.0.1" if host in ("0.0.0.0", "") else host
    print(f"Wavetrain explorer: http://{shown}:{server.get_port()}/", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
        server.stop()
