"""Wave solver vs the lumped-parameter model integrated with scipy, at matched accuracy.

The lumped model is the independent test reference ``tests/reference/lumped.py`` (each
shaft cut into N segments, every element law re-written, integrated by
``scipy.integrate.solve_ivp`` with its Jacobian). The accuracy of every run is measured
against a converged reference, the wave solver at a very fine step: the wave method is exact
for the shafts, so its only error is the time discretisation, which converges at second order
(measured here: the reference's own error, wave at 2x the reference step vs the reference, is
printed), and the lumped runs are checked to converge toward the same reference as N grows.

Accuracy of a run = (max over the torque signals of the relative L2 error of the history on
the 10 kHz output grid, max over the torque signals of the error of the window's max and min
relative to the reference peak |T|). "Matched accuracy" for a pair of runs = the L2 error of
one is <= that of the other and both peak errors are <= 1 %.

Two comparisons per case and integrator, both measured in this run:

* lumped at the accuracy of the wave run at its automatic (standard) step: the smallest N in
  the ladder that reaches it. If none does within the ladder, the ratio reported is a lower
  bound (time of the finest lumped run, which is still less accurate, over the wave time).
* wave at the accuracy of the best lumped run: the cheapest (coarsest-step) wave run that is
  at least as accurate. This ratio is at matched accuracy by construction.

Cases and windows (chosen so that the whole `python -m benchmarks` stays near 10 minutes on
the 2-core machine; lumped runs are single runs, wave runs medians of 3):

* chain5 (linear: 3 steel shafts, a spring, a 100 N m step on b1): 0.02 s (about 200 shaft
  transit times; the step's wavefronts are the hard part for a lumped model).
* locomotive: the first 0.2 s of the run-up (motor ramp 0 -> 5 kN m over 0.1 s, both
  meshes start centred in their backlash: the take-up produces tooth impacts in the window).

Usage: ``python -m benchmarks.vs_lumped [--quick]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks import ASSETS, INFO, PASS, Row, fmt_s, log, timed, verdict

TARGET_RATIO = 20.0
OUTPUT_STEP = 1e-4  # every wave step below is OUTPUT_STEP / k, so all runs share one grid

CASES = {
    # name: window [s], wave steps as OUTPUT_STEP / k (the standard k first), reference k,
    #       lumped ladders {method: [(N, rtol), ...]}
    "chain5": dict(window=0.02, std_k=9, ks=[2, 3, 5, 9, 18], ref_k=288,
                   lumped={"LSODA": [(4, 1e-8), (8, 1e-9), (16, 1e-9), (32, 1e-10)],
                           "Radau": [(4, 1e-8), (8, 1e-9)]}),
    "locomotive": dict(window=0.2, std_k=11, ks=[4, 6, 11, 22], ref_k=88,
                       lumped={"LSODA": [(2, 1e-8), (4, 1e-9)],
                               "Radau": [(2, 1e-8)]}),
}
QUICK = {
    "chain5": dict(window=0.003, std_k=9, ks=[3, 9], ref_k=72,
                   lumped={"LSODA": [(2, 1e-7), (4, 1e-8)], "Radau": [(2, 1e-7)]}),
    "locomotive": dict(window=0.004, std_k=11, ks=[11], ref_k=44,
                       lumped={"LSODA": [(2, 1e-7)], "Radau": [(2, 1e-7)]}),
}


def torque_names(result) -> list[str]:
    return [n for n in result.names() if n.endswith(".torque")]


def accuracy(run: dict, ref: dict, names: list[str], median: bool = False):
    """(max relative L2 error, max relative peak error, name of the worst L2 signal)
    over the torque signals; with median=True also the median L2 error over them."""
    l2s, peak, worst = [], 0.0, ""
    for n in names:
        a, b = np.asarray(run[n]), np.asarray(ref[n])
        if a.shape != b.shape:
            raise ValueError(f"{n}: {a.shape} samples vs {b.shape} in the reference")
        scale = float(np.abs(b).max()) or 1.0
        e = float(np.linalg.norm(a - b) / (np.linalg.norm(b) or 1.0))
        p = max(abs(a.max() - b.max()), abs(a.min() - b.min())) / scale
        if not l2s or e > max(l2s):
            worst = n
        l2s.append(e)
        peak = max(peak, p)
    if median:
        return max(l2s), peak, worst, float(np.median(l2s))
    return max(l2s), peak, worst


def _signals(result, names) -> dict:
    return {n: np.asarray(result[n]) for n in names}


def bench_case(case: str, cfg: dict, repeats: int = 3) -> list[Row]:
    import solver
    from reference.lumped import LumpedModel

    d = solver.load(ASSETS / f"{case}.toml")
    T = cfg["window"]
    group = "vs lumped"

    def wave(k):
        return solver.simulate(d, duration=T, time_step=OUTPUT_STEP / k, output_step=OUTPUT_STEP)

    solver.simulate(d, duration=min(T, 0.002))  # compile / load the kernel cache (excluded)
    log(f"[vs_lumped] {case}: reference wave run, dt = {OUTPUT_STEP / cfg['ref_k']:.3g} s")
    ref_r = wave(cfg["ref_k"])
    names = torque_names(ref_r)
    ref = _signals(ref_r, names)
    half = _signals(wave(cfg["ref_k"] // 2), names)
    ref_self, _, _ = accuracy(half, ref, names)

    waves = {}  # k -> (wall, l2, peak)
    for k in cfg["ks"]:
        wall, r = timed(lambda k=k: wave(k), repeats)
        l2, pk, _ = accuracy(_signals(r, names), ref, names)
        waves[k] = (wall, l2, pk)
        log(f"[vs_lumped] {case}: wave dt = {OUTPUT_STEP / k:.3g} s: {fmt_s(wall)}, "
            f"L2 {l2:.2e}, peak {pk:.2e}")
    w_wall, w_l2, w_pk = waves[cfg["std_k"]]
    std_dt = OUTPUT_STEP / cfg["std_k"]
    rows = [Row(group, f"{case} {T:g} s: wave at its standard step dt = {1e6 * std_dt:.2f} us",
                fmt_s(w_wall), "-", INFO,
                f"L2 error {w_l2:.2e}, peak error {w_pk:.2e} vs wave dt = "
                f"{1e6 * OUTPUT_STEP / cfg['ref_k']:.3g} us (reference; its own error, "
                f"2x its step vs it: {ref_self:.1e}); {len(names)} torque signals, "
                f"10 kHz grid")]

    for method, ladder in cfg["lumped"].items():
        lumped = []  # (N, rtol, wall, l2, peak, worst)
        for N, rtol in ladder:
            t0 = time.perf_counter()
            out = LumpedModel(d, segments=N).simulate(ref_r.t, method=method, rtol=rtol)
            wall = time.perf_counter() - t0
            l2, pk, worst, med = accuracy(out, ref, names, median=True)
            lumped.append((N, rtol, wall, l2, pk, worst, med))
            log(f"[vs_lumped] {case}: lumped {method} N={N} rtol={rtol:g}: {fmt_s(wall)}, "
                f"L2 {l2:.2e} ({worst}), median L2 {med:.2e}, peak {pk:.2e}")
        # the wave reference is the converged solution: the lumped errors must fall with N
        # (the median over the signals at every refinement; the worst signal, the one that
        # carries the step's wavefront, converges slowly and not monotonically, so only
        # finest < coarsest is asked of it)
        errs = [x[3] for x in lumped]
        meds = [x[6] for x in lumped]
        ladder_txt = "worst / median L2: " + ", ".join(
            f"N={x[0]}: {x[3]:.1e} ({x[5]}) / {x[6]:.1e} in {fmt_s(x[2])}" for x in lumped)
        if len(errs) > 1:
            conv = errs[-1] < errs[0] and all(b < a for a, b in zip(meds, meds[1:]))
            rows.append(Row(group, f"{case}: lumped {method} converges toward the wave reference",
                            f"median L2 {meds[0]:.1e} -> {meds[-1]:.1e}", "falls with N",
                            verdict(conv), ladder_txt))
        # (1) lumped at the standard wave accuracy
        match = [x for x in lumped if x[3] <= w_l2 and x[4] <= 0.01]
        if match:
            N, rtol, wall, l2, pk, _, _ = match[0]
            ratio = wall / w_wall
            rows.append(Row(group, f"{case}: lumped {method} / wave, at the wave's standard accuracy",
                            f"{ratio:.0f}x", f">= {TARGET_RATIO:g}x", verdict(ratio >= TARGET_RATIO),
                            f"lumped N={N} rtol={rtol:g}: {fmt_s(wall)}, L2 {l2:.1e}, peak {pk:.1e}; "
                            f"wave {fmt_s(w_wall)}, L2 {w_l2:.1e}"))
        else:
            N, rtol, wall, l2, pk, worst, _ = lumped[-1]
            ratio = wall / w_wall
            rows.append(Row(group, f"{case}: lumped {method} / wave, at the wave's standard accuracy",
                            f">= {ratio:.0f}x", f">= {TARGET_RATIO:g}x", verdict(ratio >= TARGET_RATIO),
                            f"lower bound: the finest lumped run (N={N}, rtol={rtol:g}, {fmt_s(wall)}) "
                            f"is still {l2 / w_l2:.1f}x less accurate (L2 {l2:.1e} on {worst}, "
                            f"peak {pk:.1e}) than the wave (L2 {w_l2:.1e}, {fmt_s(w_wall)})"))
        # (2) wave at the best lumped accuracy (coarsest wave step that is as accurate)
        N, rtol, wall, l2, pk, _, _ = min(lumped, key=lambda x: x[3])
        ok = [k for k in sorted(waves) if waves[k][1] <= l2 and waves[k][2] <= 0.01 and pk <= 0.01]
        if ok:
            k = ok[0]
            ww, wl2, wpk = waves[k]
            ratio = wall / ww
            rows.append(Row(group, f"{case}: lumped {method} / wave, at the best lumped accuracy",
                            f"{ratio:.0f}x", f">= {TARGET_RATIO:g}x", verdict(ratio >= TARGET_RATIO),
                            f"lumped N={N} rtol={rtol:g}: {fmt_s(wall)}, L2 {l2:.1e}, peak {pk:.1e}; "
                            f"wave dt = {1e6 * OUTPUT_STEP / k:.3g} us: {fmt_s(ww)}, L2 {wl2:.1e}, "
                            f"peak {wpk:.1e}"))
        else:
            rows.append(Row(group, f"{case}: lumped {method} / wave, at the best lumped accuracy",
                            "n/a", f">= {TARGET_RATIO:g}x", "FAIL",
                            f"no wave run in the ladder is as accurate as lumped N={N} "
                            f"(L2 {l2:.1e}, peak {pk:.1e})"))
    return rows


def run(quick: bool = False) -> list[Row]:
    cases = QUICK if quick else CASES
    rows: list[Row] = []
    for case, cfg in cases.items():
        rows += bench_case(case, cfg, repeats=1 if quick else 3)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny windows (smoke test)")
    args = ap.parse_args()
    for r in run(args.quick):
        print(f"{r.status:4} | {r.name} | {r.value} | {r.target} | {r.note}")


if __name__ == "__main__":
    main()
