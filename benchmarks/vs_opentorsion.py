"""Wave solver vs opentorsion (0.3.x) on a linear chain both can express (chain5).

opentorsion models a shaft as finite elements (2 nodes, consistent mass matrix
rho J L / 6 [[2, 1], [1, 2]], stiffness G J / L); a spring is a massless element (``Shaft``
with ``k`` and ``c``); bodies are ``Disk`` s with their damping to ground. Its time-domain
simulation, ``Assembly.dsim``, is the exact zero-order-hold discretisation of the state-space
model (matrix exponential) stepped at the sampling interval; its frequencies come from
``Assembly.undamped_modal_analysis`` (generalised eigenproblem K, M). Both are exact for the FE
model, so opentorsion's error is the spatial one, set by N, the elements per shaft.

Rows (each opentorsion ladder N = 1, 2, 4, ... until it matches, or stops at a time cap):

* first three natural frequencies: opentorsion's relative error vs ``solver.modes`` (the
  exact roots of the hybrid model's frequency equation); the N at which all three are within
  1e-6, and the ratio of its wall time (Assembly + modal analysis) to ``solver.modes``.
* step response (100 N m on b1, 0.05 s, 10 kHz grid; torque of every element at mid-span,
  i.e. the mean of the two middle elements): accuracy against the fine wave reference exactly
  as in vs_lumped (relative L2 of each torque history, peaks within 1 %); opentorsion is
  refined until it is as accurate as the wave run at its standard step; the ratio of wall
  times (opentorsion: Assembly + TransientExcitation + dsim; wave: solver.simulate).

Usage: ``python -m benchmarks.vs_opentorsion [--quick]``.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from benchmarks import ASSETS, INFO, PASS, SKIP, Row, fmt_s, log, timed, verdict
from benchmarks.vs_lumped import OUTPUT_STEP, accuracy, torque_names

FREQ_TOL = 1e-6
CASE = "chain5"


def chain_order(d) -> list:
    """The driveline's elements as a path: [body, element, body, element, ..., body]."""
    if d.gears or d.couplings or d.joints:
        raise ValueError("opentorsion comparison: linear chains of shafts and springs only")
    edges = [*d.shafts, *d.springs]
    nbr: dict[str, list] = {b.name: [] for b in d.bodies}
    for e in edges:
        nbr[e.from_].append(e)
        nbr[e.to].append(e)
    ends = [b for b, es in nbr.items() if len(es) == 1]
    if len(ends) != 2 or any(len(es) > 2 for es in nbr.values()):
        raise ValueError("opentorsion comparison: the driveline is not a chain")
    path, body, prev = [ends[0]], ends[0], None
    while True:
        nxt = [e for e in nbr[body] if e is not prev]
        if not nxt:
            return path
        e = nxt[0]
        body = e.to if e.from_ == body else e.from_
        path += [e, body]
        prev = e


class OTChain:
    """An opentorsion Assembly of a chain driveline, N elements per shaft."""

    def __init__(self, d, N: int):
        import opentorsion as ot

        path = chain_order(d)
        bodies = {b.name: b for b in d.bodies}
        shafts, disks = [], []
        self.signal_rows: dict[str, list[int]] = {}
        node = 0
        for q in range(0, len(path) - 1, 2):
            b, e = bodies[path[q]], path[q + 1]
            disks.append(ot.Disk(node, I=b.inertia, c=b.damping))
            sign = 1.0 if e.from_ == b.name else -1.0  # element torque from its `from` end
            if hasattr(e, "length"):  # a shaft: N elements (lengths in mm, as opentorsion wants)
                if e.loss_factor:
                    raise ValueError("opentorsion has no shaft end damping (loss_factor)")
                rows = []
                for i in range(N):
                    shafts.append(ot.Shaft(node + i, node + i + 1, L=1e3 * e.length / N,
                                           odl=1e3 * e.diameter, idl=1e3 * e.bore,
                                           G=e.shear_modulus, rho=e.density))
                    rows.append(node + i)
                mid = [rows[N // 2 - 1], rows[N // 2]] if N % 2 == 0 else [rows[N // 2]]
                self.signal_rows[f"{e.name}.torque"] = [sign, *mid]
                node += N
            else:  # a massless spring-damper
                shafts.append(ot.Shaft(node, node + 1, k=e.stiffness, c=e.damping, I=0.0))
                self.signal_rows[f"{e.name}.torque"] = [sign, node]
                node += 1
        last = bodies[path[-1]]
        disks.append(ot.Disk(node, I=last.inertia, c=last.damping))
        self.body_node = {path[q]: q_node for q, q_node in zip(range(0, len(path), 2),
                                                               self._body_nodes(path, N))}
        self.assembly = ot.Assembly(shaft_elements=shafts, disk_elements=disks)
        self.n_dofs = node + 1

    @staticmethod
    def _body_nodes(path, N):
        node, out = 0, []
        for q in range(0, len(path), 2):
            out.append(node)
            if q + 1 < len(path):
                node += N if hasattr(path[q + 1], "length") else 1
        return out

    def frequencies(self, count=3) -> np.ndarray:
        lam, _ = self.assembly.undamped_modal_analysis()
        lam = np.sort(np.real(lam))
        lam = lam[lam > 1e-6 * lam.max()]
        return np.sqrt(lam[:count]) / (2.0 * np.pi)

    def step(self, d, t: np.ndarray) -> dict:
        import opentorsion as ot

        exc = ot.TransientExcitation(self.n_dofs, t)
        for tq in d.torques:
            if type(tq).__name__ != "ConstantTorque":
                raise ValueError("opentorsion comparison: constant torques only")
            exc.add_transient(self.body_node[tq.body], np.full(t.size, tq.torque))
        torques, _, _ = self.assembly.dsim(exc)
        out = {}
        for name, (sign, *rows) in self.signal_rows.items():
            out[name] = sign * np.mean([torques[r] for r in rows], axis=0)
        return out


def run(quick: bool = False) -> list[Row]:
    group = "vs opentorsion"
    try:
        import opentorsion  # noqa: F401
    except ImportError as exc:
        return [Row(group, "opentorsion", "not installed", "-", SKIP, str(exc))]
    import solver

    d = solver.load(ASSETS / f"{CASE}.toml")
    window = 0.004 if quick else 0.05
    ladder = [1, 2, 4, 8] if quick else [1, 2, 4, 8, 16, 32, 64, 128, 256]
    time_cap = 2.0 if quick else 30.0  # stop refining once one opentorsion run takes this long
    repeats = 1 if quick else 3
    rows: list[Row] = []

    # --- frequencies
    solver.modes(d, count=3)  # warm
    t_modes, m = timed(lambda: solver.modes(d, count=3), repeats)
    exact = np.asarray(m.frequencies[:3])
    freq_hit, freq_txt = None, []
    for N in ladder:
        t0 = time.perf_counter()
        f = OTChain(d, N).frequencies(3)
        wall = time.perf_counter() - t0
        err = float(np.max(np.abs(f - exact) / exact))
        freq_txt.append(f"N={N}: {err:.1e}")
        log(f"[vs_opentorsion] frequencies N={N}: {fmt_s(wall)}, max rel. error {err:.2e}")
        if err <= FREQ_TOL:
            freq_hit = (N, wall, err)
            break
        if wall > time_cap:
            break
    fx = ", ".join(f"{x:.2f}" for x in exact)
    if freq_hit:
        N, wall, err = freq_hit
        rows.append(Row(group, f"{CASE}: first 3 frequencies, opentorsion / solver.modes wall time",
                        f"{wall / t_modes:.1f}x", f"match <= {FREQ_TOL:g}", PASS,
                        f"exact {fx} Hz; opentorsion N={N} elements/shaft: error {err:.1e}, "
                        f"{fmt_s(wall)}; solver.modes {fmt_s(t_modes)}; ladder {', '.join(freq_txt)}"))
    else:
        rows.append(Row(group, f"{CASE}: first 3 frequencies, opentorsion / solver.modes wall time",
                        "n/a", f"match <= {FREQ_TOL:g}", "FAIL",
                        f"opentorsion did not reach {FREQ_TOL:g} in the ladder: {', '.join(freq_txt)}"))

    # --- step response
    def wave(k):
        return solver.simulate(d, duration=window, time_step=OUTPUT_STEP / k,
                               output_step=OUTPUT_STEP)

    solver.simulate(d, duration=0.001)
    ref_r = wave(288 if not quick else 72)
    names = torque_names(ref_r)
    ref = {n: np.asarray(ref_r[n]) for n in names}
    t_wave, r = timed(lambda: wave(9), repeats)
    w_l2, w_pk, _ = accuracy({n: r[n] for n in names}, ref, names)
    log(f"[vs_opentorsion] wave standard: {fmt_s(t_wave)}, L2 {w_l2:.2e}, peak {w_pk:.2e}")
    hit, txt, last = None, [], None
    for N in (ladder[:2] if quick else ladder):
        def ot_run(N=N):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return OTChain(d, N).step(d, ref_r.t)
        wall, out = timed(ot_run, 1)
        l2, pk, worst = accuracy(out, ref, names)
        last = (N, wall, l2, pk, worst)
        txt.append(f"N={N}: {l2:.1e} ({fmt_s(wall)})")
        log(f"[vs_opentorsion] step N={N}: {fmt_s(wall)}, L2 {l2:.2e} ({worst}), peak {pk:.2e}")
        if l2 <= w_l2 and pk <= 0.01:
            hit = last
            break
        if wall > time_cap:
            break
    if hit:
        N, wall, l2, pk, _ = hit
        if wall < 1.0:  # cheap enough to take a median; a long run is timed once
            wall, _ = timed(lambda: OTChain(d, N).step(d, ref_r.t), repeats)
        rows.append(Row(group, f"{CASE} step {window:g} s: opentorsion dsim / wave, matched accuracy",
                        f"{wall / t_wave:.1f}x", ">= 1x", verdict(wall / t_wave >= 1.0),
                        f"opentorsion N={N}: {fmt_s(wall)}, L2 {l2:.1e}, peak {pk:.1e}; wave dt = "
                        f"{1e6 * OUTPUT_STEP / 9:.2f} us: {fmt_s(t_wave)}, L2 {w_l2:.1e}; "
                        f"ladder {', '.join(txt)}"))
    else:
        N, wall, l2, pk, worst = last
        rows.append(Row(group, f"{CASE} step {window:g} s: opentorsion dsim / wave, matched accuracy",
                        f">= {wall / t_wave:.1f}x", ">= 1x", verdict(wall / t_wave >= 1.0),
                        f"lower bound: opentorsion N={N} ({fmt_s(wall)}) still {l2 / w_l2:.1f}x less "
                        f"accurate (L2 {l2:.1e} on {worst}, peak {pk:.1e}) than the wave "
                        f"(L2 {w_l2:.1e}, {fmt_s(t_wave)}); ladder {', '.join(txt)}"))
    rows.append(Row(group, f"{CASE}: opentorsion one element per shaft (the usual model)",
                    txt[0].split(": ")[1], "-", INFO,
                    f"step-response L2 error with N=1; frequency error {freq_txt[0].split(': ')[1]}"))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    for r in run(args.quick):
        print(f"{r.status:4} | {r.name} | {r.value} | {r.target} | {r.note}")


if __name__ == "__main__":
    main()
