"""Kernel speed: cost per step, per body-step and per shaft-step, real-time factors, compile time.

Usage::

    python benchmarks/kernel.py [--quick] [--json out.json]

CPU time of the calling thread (``time.thread_time``) of ``Run.advance`` is what is compared
with the targets (the kernel runs in that thread; ``process_time`` would also count numpy's
BLAS worker threads, which spin for a while after a BLAS call such as ``np.polyfit`` and
doubled the chain10 figure on 2 cores): the machine is shared, so wall time is shown beside
it but varies with the load. Each
timing is the best of a few repeats. Compile time is measured in subprocesses with a
temporary ``NUMBA_CACHE_DIR``: cold (empty cache) and warm (the cache just written).

Targets (issues 2 and 3):

* chain10 (10 bodies, 6 shafts, 3 springs), 10 s at 10 us (1e6 steps): < 0.1 s CPU, i.e.
  >= 100 x real time;
* locomotive 10 s run-up at its automatic step: < 1 s;
* car 4.2 s run-up: no number given ("as fast as you can").

:func:`run` returns the rows as dicts (for a ``python -m benchmarks`` runner).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import solver  # noqa: E402
from solver.runner import Run  # noqa: E402


def chain_toml(n_bodies: int) -> str:
    """A linear chain like assets/chain10.toml: pattern b =s= b =s= b -k- b, repeated.

    Every third link is a massless spring, the others steel shafts 0.3-0.6 m long (transit
    times >= 93 us, above the 10 us step); a step torque on the first body and viscous
    damping to ground on the last. 10 bodies give 6 shafts and 3 springs as in chain10.
    """
    lines = ['name = "chain%d"' % n_bodies, "[simulation]", "duration = 1.0"]
    for i in range(n_bodies):
        inertia = round(0.2 + 0.1 * (i % 7), 3)
        damping = "\ndamping = 100.0" if i == n_bodies - 1 else ""
        lines.append(f'[[bodies]]\nname = "b{i}"\ninertia = {inertia}{damping}')
    for i in range(n_bodies - 1):
        if i % 3 == 2:
            lines.append(f'[[springs]]\nname = "k{i}"\nfrom = "b{i}"\nto = "b{i + 1}"\n'
                         f'stiffness = {4e4 + 1e4 * (i % 5)}\ndamping = 5.0')
        else:
            lines.append(f'[[shafts]]\nname = "s{i}"\nfrom = "b{i}"\nto = "b{i + 1}"\n'
                         f'length = {0.3 + 0.05 * (i % 7)}\ndiameter = 0.05')
    lines.append('[[torques]]\nbody = "b0"\nkind = "constant"\ntorque = 200.0')
    return "\n".join(lines) + "\n"


def _timed_run(d, repeats: int, **kw) -> tuple[float, float, Run]:
    """(best CPU s, wall s of that run, the run) of Run(d, **kw).advance(), compile excluded."""
    Run(d, duration=min(1e-3, kw.get("duration") or 1e-3),
        **{k: v for k, v in kw.items() if k != "duration"}).advance()  # compile / load
    best = (np.inf, np.inf, None)
    for _ in range(repeats):
        r = Run(d, **kw)
        c0, w0 = time.thread_time(), time.perf_counter()
        r.advance()
        c, w = time.thread_time() - c0, time.perf_counter() - w0
        if c < best[0]:
            best = (c, w, r)
    return best


def _compile_seconds(cache_dir: str) -> float:
    code = ("import time; t = time.perf_counter(); from solver.runner import warm_up; "
            "warm_up(); print(time.perf_counter() - t)")
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, check=True,
                         capture_output=True, text=True).stdout
    return float(out.split()[-1])


def run(quick: bool = False) -> list[dict]:
    rows: list[dict] = []
    rep = 2 if quick else 3

    def row(name, value, unit, target="", **extra):
        rows.append({"benchmark": name, "value": value, "unit": unit, "target": target, **extra})

    # chains: cost per step against size
    sizes = (10, 100, 1000)
    per_step = []
    for nb in sizes:
        d = solver.loads(chain_toml(nb), source=f"chain{nb}")
        steps = {10: 100_000, 100: 20_000, 1000: 2_000}[nb] // (5 if quick else 1)
        cpu, wall, r = _timed_run(d, rep, time_step=1e-5, duration=steps * 1e-5)
        ns_step = cpu / r.steps.n_steps * 1e9
        n_sh = len(d.shafts)
        per_step.append((nb, n_sh, ns_step))
        row(f"chain{nb}: per step", round(ns_step, 1), "ns", "~100 ns for 10 bodies" if nb == 10 else "")
        row(f"chain{nb}: per body-step", round(ns_step / nb, 2), "ns")
        row(f"chain{nb}: per shaft-step", round(ns_step / n_sh, 2), "ns")
    nbs = np.array([p[0] for p in per_step], float)
    cost = np.array([p[2] for p in per_step])
    slope, icpt = np.polyfit(nbs, cost, 1)
    row("chains: fitted cost per body (with its 2/3 shaft)", round(slope, 2), "ns/step",
        "linear growth")
    row("chains: fitted fixed cost", round(icpt, 1), "ns/step")
    row("chains: cost/body 1000 vs 10 bodies", round((cost[-1] / nbs[-1]) / (cost[0] / nbs[0]), 2),
        "ratio", "~1 (linear)")

    # the case: chain10 asset, 10 s at 10 us
    d = solver.load(ROOT / "assets" / "chain10.toml")
    dur = 1.0 if quick else 10.0
    cpu, wall, r = _timed_run(d, rep, time_step=1e-5, duration=dur)
    row("chain10 10 s @ 10 us: CPU", round(cpu * 10.0 / dur, 4), "s", "< 0.1 s",
        wall=round(wall * 10.0 / dur, 4), ns_per_step=round(cpu / r.steps.n_steps * 1e9, 1))
    row("chain10 10 s @ 10 us: real-time factor", round(dur / cpu, 1), "x", ">= 100 x")

    for stem, target in (("locomotive", "< 1 s (10 s run-up)"), ("car", "as fast as possible")):
        d = solver.load(ROOT / "assets" / f"{stem}.toml")
        dur = min(1.0, d.simulation.duration) if quick else d.simulation.duration
        cpu, wall, r = _timed_run(d, 1 if not quick else rep, duration=dur)
        scale = d.simulation.duration / dur
        row(f"{stem} full run ({d.simulation.duration:g} s): CPU", round(cpu * scale, 3), "s",
            target, wall=round(wall * scale, 3), steps=int(r.steps.n_steps * scale),
            ns_per_step=round(cpu / r.steps.n_steps * 1e9, 1),
            time_step=r.steps.time_step)

    if quick:  # a cold compile takes about a minute: not in a smoke run
        return rows
    with tempfile.TemporaryDirectory() as tmp:
        cold = _compile_seconds(tmp)
        warm = _compile_seconds(tmp)
    row("numba compile, cold cache (warm_up, subprocess)", round(cold, 2), "s", "reported")
    row("numba load, warm cache (warm_up, subprocess)", round(warm, 2), "s", "reported")
    return rows


def print_table(rows: list[dict]) -> None:
    w = max(len(r["benchmark"]) for r in rows)
    print(f"{'benchmark':{w}s}  {'value':>10s}  {'unit':8s}  {'target':24s}  extra")
    for r in rows:
        extra = {k: v for k, v in r.items() if k not in ("benchmark", "value", "unit", "target")}
        ex = ", ".join(f"{k}={v}" for k, v in extra.items())
        print(f"{r['benchmark']:{w}s}  {r['value']:>10}  {r['unit']:8s}  {r['target']:24s}  {ex}")


def main(argv: list[str] | None = None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="shorter runs (a smoke test)")
    p.add_argument("--json", help="also write the rows to this file")
    a = p.parse_args(argv)
    rows = run(quick=a.quick)
    print_table(rows)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    return rows


if __name__ == "__main__":
    main()
