"""Convergence of tooth-impact peaks with the time step (locomotive rattle phase).

Runs the locomotive preset (assets/locomotive.toml, with backlash) up to the end of the
re-application tip-in at several fixed time steps and at the automatic step, and compares
with the finest run. Two cases:

* ``full``: the preset's own profile (cut-off 6.0-6.1 s, re-applied 7.0-7.1 s), run to
  7.6 s, default output step (100 us);
* ``short``: the same drive with the profile moved 5 s earlier (cut-off 1.0-1.1 s,
  re-applied 2.0-2.1 s, via ``d.with_changes``), run to 2.6 s with output every 10-40 us
  (finer onset times; and the absolute angles stay small, see docs/time-step.md).

Measured in each case:

* per-event impact peaks in the rattle phase (traction cut off, e.g. 6.1-7.05 s): every contact
  onset of mesh1 and mesh2 (an output interval whose full-rate force envelope is non-zero
  after one where it is exactly zero), peak = largest |torque| within 1.5 ms of the onset,
  matched to the reference's events of the same flank by onset time (within 1 ms); events
  smaller than 2 % of the largest reference impact are left out (grazing contacts);
* window extremes from the full-rate envelope: rattle-phase max/min of mesh1 and mesh2, and
  the tip-in maximum (7.0-7.6 s) of mesh2 and of the wheel-side axle;
* wall time of each run (compile excluded: a short warm-up run comes first).

Usage (from the repository root)::

    python scripts/convergence_table.py                 # markdown tables on stdout
    python scripts/convergence_table.py --json out.json # also the raw numbers

The tables in docs/time-step.md come from this script.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import solver  # noqa: E402
from solver.assembly import choose_time_step, local_mode_periods  # noqa: E402
from solver.runner import simulate  # noqa: E402

STEPS_US = [40.0, 20.0, 10.0, 5.0, 2.5]
REFERENCE_US = 1.25
SHORT_PROFILE = [[0.0, 0.0], [0.1, 1.0], [1.0, 1.0], [1.1, 0.0], [2.0, 0.0], [2.1, 1.0]]
CASES = {
    # name: (changes, duration, rattle window, tip-in window, output step or None)
    "full": ({}, 7.6, (6.1, 7.05), (7.0, 7.6), None),
    "short": ({"motor_rotor_motor.profile": SHORT_PROFILE}, 2.6, (1.1, 2.05), (2.0, 2.6),
              10e-6),
}
PEAK_WINDOW = 1.5e-3
MATCH_TOLERANCE = 1.0e-3
SMALL_EVENT = 0.02
MESHES = ("mesh1", "mesh2")


def events(r, mesh: str, window: tuple[float, float]) -> list[tuple[float, int, float]]:
    """(onset time, flank +1/-1, peak |torque|) of every contact onset inside `window`."""
    lo, hi = (np.asarray(a) for a in r.envelope(f"{mesh}.torque"))
    t = r.t
    gap = (hi == 0.0) & (lo == 0.0)
    onsets = np.nonzero(gap[:-1] & ~gap[1:])[0] + 1
    out = []
    for k in onsets:
        if not (window[0] <= t[k] < window[1]):
            continue
        flank = 1 if hi[k] > 0 else -1
        sel = (t >= t[k]) & (t <= t[k] + PEAK_WINDOW)
        peak = max(hi[sel].max(), -lo[sel].min())
        # bin k covers (t[k-1], t[k]]: the onset is inside it; use its centre
        out.append((t[k] - 0.5 * r.output_step, flank, float(peak)))
    return out


def match(ref: list, run: list) -> dict:
    """Relative peak errors of `run`'s events against the reference's events."""
    big = max(p for _, _, p in ref)
    errors, shifts, lost, used = [], [], 0, set()
    counted = [e for e in ref if e[2] >= SMALL_EVENT * big]
    for t0, flank, p0 in counted:
        best, best_dt = None, MATCH_TOLERANCE
        for i, (t1, f1, _) in enumerate(run):
            if f1 == flank and i not in used and abs(t1 - t0) <= best_dt:
                best, best_dt = i, abs(t1 - t0)
        if best is None:
            lost += 1
            continue
        used.add(best)
        errors.append(abs(run[best][2] - p0) / p0)
        shifts.append(best_dt)
    e = np.array(errors) if errors else np.array([np.nan])
    return {"events": len(counted), "matched": len(errors), "lost": lost,
            "median": float(np.median(e)), "max": float(np.max(e)),
            "max_shift": float(max(shifts)) if shifts else float("nan"),
            "largest": float(big)}


def window_extremes(r, name: str, window: tuple[float, float]) -> tuple[float, float]:
    lo, hi = (np.asarray(a) for a in r.envelope(name))
    sel = (r.t > window[0]) & (r.t <= window[1])
    return float(hi[sel].max()), float(lo[sel].min())


def measure(d, time_step: float | None, case: str) -> dict:
    _, duration, rattle, tip_in, out_step = CASES[case]
    if out_step is not None:  # a multiple of the step, at least out_step
        out_step = time_step * max(1, round(out_step / time_step))
    t0 = time.perf_counter()
    try:
        r = simulate(d, duration=duration, time_step=time_step, output_step=out_step)
    except solver.SimulationError as exc:  # reported in the table, not hidden
        return {"time_step": time_step, "wall": time.perf_counter() - t0, "failed": str(exc)}
    wall = time.perf_counter() - t0
    out = {"time_step": r.time_step, "output_step": r.output_step, "wall": wall,
           "kernel": r.wall_time, "failed": None}
    for m in MESHES:
        out[f"{m}.events"] = events(r, m, rattle)
        out[f"{m}.rattle"] = window_extremes(r, f"{m}.torque", rattle)
    out["mesh2.tipin"] = window_extremes(r, "mesh2.torque", tip_in)[0]
    out["axle.tipin"] = window_extremes(r, "axle_disk2_wheels.torque", tip_in)[0]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the numbers to this file")
    ap.add_argument("--case", choices=[*CASES, "both"], default="both")
    ap.add_argument("--steps", default=",".join(str(s) for s in STEPS_US),
                    help="time steps [us], comma separated (default %(default)s)")
    ap.add_argument("--reference", type=float, default=REFERENCE_US,
                    help="reference step [us] (default %(default)s)")
    args = ap.parse_args(argv)
    base = solver.load(os.path.join(ROOT, "assets", "locomotive.toml"))
    auto = choose_time_step(base).time_step
    periods = local_mode_periods(base)
    tau_min = min(s.transit_time for s in base.shafts)
    print(f"locomotive: tau_min = {tau_min * 1e6:.1f} us, local mesh periods "
          + ", ".join(f"{k} {v * 1e6:.1f} us" for k, v in periods.items() if k.startswith("mesh"))
          + f"; automatic step {auto * 1e6:.4f} us", flush=True)
    simulate(base, duration=0.01)  # compile outside the timings
    steps = [float(s) * 1e-6 for s in args.steps.split(",")]
    mesh_T = min(periods["mesh1"], periods["mesh2"])
    tables = {}
    for case in (CASES if args.case == "both" else [args.case]):
        tables[case] = run_case(base.with_changes(CASES[case][0]) if CASES[case][0] else base,
                                case, steps, args.reference * 1e-6, auto, mesh_T)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(tables, f, indent=1)
    return 0


def run_case(d, case: str, steps: list[float], ref_step: float, auto: float,
             mesh_T: float) -> dict:
    _, duration, rattle, tip_in, _ = CASES[case]
    print(f"\n## case {case}: {duration} s, rattle {rattle[0]}-{rattle[1]} s, tip-in "
          f"{tip_in[0]}-{tip_in[1]} s\n", flush=True)
    runs = {}
    ref = measure(d, ref_step, case)
    if ref["failed"]:
        raise SystemExit(f"the reference run failed: {ref['failed']}")
    print(f"reference {ref_step * 1e6:g} us: wall {ref['wall']:.1f} s", flush=True)
    for dt in steps:
        o = runs[f"{dt * 1e6:g} us"] = measure(d, dt, case)
        print(f"{dt * 1e6:g} us: wall {o['wall']:.1f} s {o['failed'] or ''}", flush=True)
    # the automatic step; in the short case passed explicitly (same value) so that the
    # output can be finer than the default 100 us
    o = runs[f"auto {auto * 1e6:.2f} us"] = measure(d, None if case == "full" else auto, case)
    print(f"auto: wall {o['wall']:.1f} s {o['failed'] or ''}", flush=True)
    runs[f"{ref_step * 1e6:g} us (ref)"] = ref

    print()
    print(f"Per-event impact peaks, rattle phase {rattle[0]}-{rattle[1]} s, vs the "
          f"{ref_step * 1e6:g} us run (events >= {SMALL_EVENT:.0%} of the largest):")
    print()
    print("| time step | T_mesh1 / dt | mesh1: median / max error | lost | mesh2: median / max "
          f"error | lost | max onset shift (output step) | wall ({duration} s run) |")
    print("|---|---|---|---|---|---|---|---|")
    table = {}
    for label, o in runs.items():
        if o["failed"]:
            print(f"| {label} | {mesh_T / o['time_step']:.0f} | failed: {o['failed']} |")
            table[label] = {"time_step": o["time_step"], "failed": o["failed"]}
            continue
        row = {"time_step": o["time_step"], "wall": o["wall"], "kernel": o["kernel"]}
        cells = []
        shift = 0.0
        for m in MESHES:
            s = match(ref[f"{m}.events"], o[f"{m}.events"])
            row[m] = s
            shift = max(shift, s["max_shift"])
            cells.append(f"{100 * s['median']:.2g} % / {100 * s['max']:.2g} %")
            cells.append(f"{s['lost']}")
        print(f"| {label} | {mesh_T / o['time_step']:.0f} | {cells[0]} | {cells[1]} | "
              f"{cells[2]} | {cells[3]} | {shift * 1e6:.0f} us ({o['output_step'] * 1e6:.3g} us)"
              f" | {o['wall']:.1f} s |")
        table[label] = row
    for m in MESHES:
        s = match(ref[f"{m}.events"], ref[f"{m}.events"])
        print(f"\n{m}: {s['events']} events in the reference, largest {s['largest']:.0f} N m")

    print()
    print("Window extremes (full-rate envelope) and their relative error vs the reference:")
    print()
    print("| time step | mesh1 rattle max / min [N m] | mesh2 rattle max / min [N m] | "
          "mesh2 tip-in max [N m] | axle tip-in max [N m] |")
    print("|---|---|---|---|---|")

    def cell(v, v0):
        return f"{v:.0f} ({100 * (v - v0) / abs(v0):+.2g} %)"

    for label, o in runs.items():
        if o["failed"]:
            print(f"| {label} | failed | | | |")
            continue
        m1, m2 = o["mesh1.rattle"], o["mesh2.rattle"]
        r1, r2 = ref["mesh1.rattle"], ref["mesh2.rattle"]
        print(f"| {label} | {cell(m1[0], r1[0])} / {cell(m1[1], r1[1])} | "
              f"{cell(m2[0], r2[0])} / {cell(m2[1], r2[1])} | "
              f"{cell(o['mesh2.tipin'], ref['mesh2.tipin'])} | "
              f"{cell(o['axle.tipin'], ref['axle.tipin'])} |")
        table[label].update({k: o[k] for k in ("mesh1.rattle", "mesh2.rattle", "mesh2.tipin",
                                                "axle.tipin")})
    return table


if __name__ == "__main__":
    raise SystemExit(main())
