"""How fast could chain10 run at all on this machine? A floor for issue 2's 100x target.

Usage::

    python benchmarks/chain10_floor.py [--seconds S] [--repeats R]

The product kernel (``solver.kernel.advance``) is generic: any driveline's arrays go through
one compiled function. This script writes Python source for kernels *specialised* to
chain10's topology -- every cluster, shaft end and delay unrolled into straight-line code,
every coefficient and state a local variable kept across the whole run, the block length a
compile-time constant -- compiles them with numba and times them in the same process as
the product kernel, alternating the runs and keeping each one's best thread CPU time (the
machine's speed swings by up to 1.7x from minute to minute, so only figures from one run
compare). They are timing models, not solvers: their coefficients are synthetic (stable
recurrences of the product kernel's form), their delays chain10's at a 10 us step, and no
results are kept. What they do per step:

* ``core``: only the wave method's unavoidable arithmetic -- each shaft end's arriving wave
  by 4-point interpolation from its doubled ring, each cluster's trapezoidal update (a lone
  body: one multiply-add recurrence; two bodies and a spring: the 3-state recurrence of
  ``kernel._pair_block``), each departing wave into its ring; one step of the whole
  driveline per loop iteration;
* ``+ bookkeeping``: also what the product kernel does at every step besides the outputs --
  body angles, the work and dissipation sums, the spring force's statistics (sum, sum of
  squares, max, min), each shaft's mid-span torque and its statistics, the running
  integrals of the departing waves;
* ``blocks of B``: the bookkeeping kernel organised as the product kernel is (a cluster
  advances B steps on its own, its arriving waves read in one vectorisable pass, its
  departing waves written in another; two colours, one B/2 steps behind the other).

None of them writes output samples, so the product kernel is also timed with its outputs
off (one sample at the end) besides its default output step (every 10 steps here).
"""

from __future__ import annotations

import argparse
import importlib.util
import math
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

DT = 1e-5  # s, issue 2's step
IND = "    "


class Topology:
    """chain10's clusters (one body, or two bodies joined by one spring), shaft ends and
    delays [steps], read from the driveline model."""

    def __init__(self, d) -> None:
        names = [b.name for b in d.bodies]
        index = {n: i for i, n in enumerate(names)}
        partner = {}
        for s in d.springs:
            a, b = index[s.from_], index[s.to]
            if a in partner or b in partner:
                raise SystemExit("the timing model handles clusters of at most two bodies")
            partner[a], partner[b] = b, a
        self.clusters: list[list[int]] = []
        seen = set()
        for i in range(len(names)):
            if i not in seen:
                c = [i] + ([partner[i]] if i in partner else [])
                seen.update(c)
                self.clusters.append(c)
        self.cluster_of = {i: k for k, c in enumerate(self.clusters) for i in c}
        # shaft j: end 2j at its from-body, end 2j+1 at its to-body; end p reads ring p ^ 1
        self.end_body = []
        self.delay = []
        for s in d.shafts:
            self.end_body += [index[s.from_], index[s.to]]
            self.delay.append(s.transit_time / DT)
        self.n_ends = len(self.end_body)
        self.ends_of = {i: [p for p in range(self.n_ends) if self.end_body[p] == i]
                        for i in range(len(names))}
        # two colours along the chain (clusters in file order: no shaft joins one colour)
        self.colour = [0] * len(self.clusters)
        for j in range(len(d.shafts)):
            a = self.cluster_of[self.end_body[2 * j]]
            b = self.cluster_of[self.end_body[2 * j + 1]]
            self.colour[max(a, b)] = 1 - self.colour[min(a, b)]
        # 4 taps: floor(d) - 1 .. floor(d) + 2 steps back
        self.back = [int(math.floor(self.delay[p // 2])) + 2 for p in range(self.n_ends)]
        self.ring = 1 << max(6, int(math.ceil(math.log2(max(self.back) + 70))))


def coefficients(topo: Topology):
    """Synthetic coefficients of the product kernel's form; stable recurrences."""
    rng = np.random.default_rng(1)
    ec = rng.uniform(0.1, 0.3, (topo.n_ends, 4))
    ec /= ec.sum(1, keepdims=True)  # interpolation weights sum to one
    ez2 = rng.uniform(0.5, 1.0, topo.n_ends) * 1e-3
    cs = rng.uniform(-0.02, 0.02, (len(topo.clusters), 18))
    cs[:, 0] = 0.9
    cs[:, 15] = 0.5 * DT
    cs[:, 16:18] = 1.0
    return ec, ez2, cs


def _header(name: str, topo: Topology, block: int = 0) -> list[str]:
    """Signature, constants and running values; with `block`, the block scratch rows."""
    src = ["import numpy as np", "from numba import njit", "",
           "@njit(cache=False, error_model='numpy', boundscheck=False)",
           f"def {name}(count, ring, ec, ez2, cs, acc, nkr, every):",
           f"{IND}hh = {0.5 * DT!r}"]
    for p in range(topo.n_ends):
        src.append(f"{IND}c{p}_0, c{p}_1, c{p}_2, c{p}_3, z{p} = "
                   f"ec[{p}, 0], ec[{p}, 1], ec[{p}, 2], ec[{p}, 3], ez2[{p}]")
        src.append(f"{IND}ig{p} = 0.0; pv{p} = 0.0; x{p} = 0.0")
    for c in range(len(topo.clusters)):
        src.append(IND + "; ".join(f"k{c}_{q} = cs[{c}, {q}]" for q in range(18)))
        src.append(IND + "; ".join(f"s{c}_{q} = 0.0" for q in range(5)))
        src.append(f"{IND}th{c} = 0.0; tb{c} = 0.0; wk{c} = 0.0; dp{c} = 0.0; de{c} = 0.0; "
                   f"pp{c} = 0.0; ss{c} = 0.0; sq{c} = 0.0; hi{c} = -1e300; lo{c} = 1e300")
    for j in range(topo.n_ends // 2):
        src.append(f"{IND}ms{j} = 0.0; mq{j} = 0.0; mh{j} = -1e300; ml{j} = 1e300")
    if block:
        nb = len(topo.cluster_of)
        src.append(f"{IND}xs = np.zeros(({topo.n_ends}, {block})); zs = np.zeros(({nb}, {block}))"
                   f"; ws = np.zeros(({nb}, {block}))")
    return src


def _footer(topo: Topology) -> list[str]:
    """Fold every running value into acc, so that nothing is dead code."""
    src = []
    for c in range(len(topo.clusters)):
        src.append(f"{IND}acc[0] += " + " + ".join(f"s{c}_{q}" for q in range(5)))
        src.append(f"{IND}acc[1] += th{c} + tb{c} + wk{c} + dp{c} + de{c} + ss{c} + sq{c} "
                   f"+ hi{c} + lo{c}")
    for p in range(topo.n_ends):
        src.append(f"{IND}acc[2] += ig{p}")
    for j in range(topo.n_ends // 2):
        src.append(f"{IND}acc[3] += ms{j} + mq{j} + mh{j} + ml{j}")
    return src


def _cluster_step(c: int, bodies: list[int], zw: dict, out: dict, book: bool,
                  ind: str) -> list[str]:
    """One trapezoidal step of cluster c: zw[body] the forcing expression, out[body] a
    callback writing the new speed (name) of the body."""
    k = lambda q: f"k{c}_{q}"  # noqa: E731
    s = lambda q: f"s{c}_{q}"  # noqa: E731
    src = []
    if len(bodies) == 1:
        b = bodies[0]
        src.append(f"{ind}zw = {zw[b]}")
        src.append(f"{ind}w1 = {k(0)} * {s(0)} + {k(1)} * ({k(2)} + {s(1)} + zw)")
        if book:
            src.append(f"{ind}th{c} += hh * ({s(0)} + w1)")
            src.append(f"{ind}wk{c} += hh * ({k(16)} * {s(0)} + {k(16)} * w1)")
        src += out[b]("w1", ind)
        src.append(f"{ind}{s(0)} = w1; {s(1)} = zw")
        return src
    a, b = bodies
    src.append(f"{ind}zwa = {zw[a]}; zwb = {zw[b]}")
    src.append(f"{ind}fa = {k(15)} * ({k(16)} + {s(3)} + zwa)")
    src.append(f"{ind}fb = {k(15)} * ({k(17)} + {s(4)} + zwb)")
    src.append(f"{ind}wa1 = ({k(0)} * {s(0)} + {k(1)} * {s(1)}) + ({k(4)} * {s(2)} + "
               f"({k(11)} * fa + {k(12)} * fb))")
    src.append(f"{ind}wb1 = ({k(2)} * {s(0)} + {k(3)} * {s(1)}) + ({k(5)} * {s(2)} + "
               f"({k(13)} * fa + {k(14)} * fb))")
    src.append(f"{ind}tw1 = ({k(6)} * {s(0)} + {k(7)} * {s(1)}) + ({k(8)} * {s(2)} + "
               f"({k(9)} * fa + {k(10)} * fb))")
    if book:
        src.append(f"{ind}th{c} += hh * ({s(0)} + wa1); tb{c} += hh * ({s(1)} + wb1)")
        src.append(f"{ind}v = wa1 - wb1; fe = {k(3)} * tw1; f = fe + {k(4)} * v")
        src.append(f"{ind}dp{c} += hh * {k(5)} * ({s(1)} * {s(1)} + wb1 * wb1)")
        src.append(f"{ind}pd = {k(4)} * v * v; de{c} += hh * (pp{c} + pd); pp{c} = pd")
        src.append(f"{ind}ss{c} += f; sq{c} += f * f")
        src.append(f"{ind}if f > hi{c}: hi{c} = f")
        src.append(f"{ind}if f < lo{c}: lo{c} = f")
    src += out[a]("wa1", ind) + out[b]("wb1", ind)
    src.append(f"{ind}{s(0)} = wa1; {s(1)} = wb1; {s(2)} = tw1; {s(3)} = zwa; {s(4)} = zwb")
    return src


def step_major(topo: Topology, book: bool) -> str:
    """One step of the whole driveline per iteration of the loop over steps."""
    mask = topo.ring - 1
    L = topo.ring
    src = _header("run", topo)
    src.append(f"{IND}for n in range(count):")
    ind = IND * 2
    src.append(f"{ind}pos = n & {mask}")
    src.append(f"{ind}wpos = (n + 1) & {mask}")
    for c, bodies in enumerate(topo.clusters):
        zw = {}
        for b in bodies:
            for p in topo.ends_of[b]:
                src.append(f"{ind}i = (pos - {topo.back[p]} + 1) & {mask}; r = ring[{p ^ 1}]")
                src.append(f"{ind}x{p} = c{p}_0 * r[i] + c{p}_1 * r[i + 1] + c{p}_2 * r[i + 2] "
                           f"+ c{p}_3 * r[i + 3]")
            zw[b] = " + ".join(f"z{p} * x{p}" for p in topo.ends_of[b]) or "0.0"

        def out(b):
            def write(name, ind):
                lines = []
                for p in topo.ends_of[b]:
                    lines.append(f"{ind}u = {name} - x{p}; r = ring[{p}]; r[wpos] = u; "
                                 f"r[wpos + {L}] = u")
                    if book:
                        lines.append(f"{ind}ig{p} += hh * (pv{p} + u); pv{p} = u")
                return lines
            return write
        src += _cluster_step(c, bodies, zw, {b: out(b) for b in bodies}, book, ind)
    if book:
        for j in range(topo.n_ends // 2):
            src.append(f"{ind}i = (pos - {topo.back[2 * j] // 2}) & {mask}")
            src.append(f"{ind}t = 0.3 * (ring[{2 * j}, i] - ring[{2 * j + 1}, i]) + 0.7 * "
                       f"(ring[{2 * j}, i + 1] - ring[{2 * j + 1}, i + 1])")
            src.append(f"{ind}ms{j} += t; mq{j} += t * t; mh{j} = max(mh{j}, t); "
                       f"ml{j} = min(ml{j}, t)")
    return "\n".join(src + _footer(topo)) + "\n"


def blocks(topo: Topology, block: int, countdown: bool = False) -> str:
    """The bookkeeping kernel in rounds of `block` steps (the product kernel's schedule).

    countdown: as in the product kernel, the block length is a run-time value and every
    loop counts down to the next output sample (every `every` steps), where it does one
    addition in place of the output work."""
    mask = topo.ring - 1
    L = topo.ring
    half = block // 2
    nk = "nkr" if countdown else str(block)
    src = _header("run", topo, block)
    src.append(f"{IND}for rnd in range(count):")
    ind = IND * 2
    inner = IND * 3

    def loop(body: list[str], sample: str) -> list[str]:
        head = [f"{ind}for k in range({nk}):"]
        if not countdown:
            return head + body
        return ([f"{ind}rm = every"] + head + body
                + [f"{inner}rm -= 1", f"{inner}if rm == 0:", f"{inner}{IND}rm = every",
                   f"{inner}{IND}{sample}"])
    src.append(f"{ind}front = (rnd + 4) * {block}")
    order = sorted(range(len(topo.clusters)), key=lambda c: topo.colour[c])
    for c in order:
        bodies = topo.clusters[c]
        lag = half if topo.colour[c] == 0 else 0
        src.append(f"{ind}n0 = front - {block} - {lag}")
        for b in bodies:
            ends = topo.ends_of[b]
            if not ends:
                src.append(f"{ind}zs[{b}, :] = 0.0")
            for q, p in enumerate(ends):
                src.append(f"{ind}i0 = (n0 + 2 - {topo.back[p]}) & {mask}")
                src.append(f"{ind}sr = ring[{p ^ 1}, i0:i0 + {nk} + 3]; xr = xs[{p}]; "
                           f"zr = zs[{b}]")
                src.append(f"{ind}for k in range({nk}):")
                src.append(f"{inner}x = c{p}_0 * sr[k] + c{p}_1 * sr[k + 1] + c{p}_2 * sr[k + 2]"
                           f" + c{p}_3 * sr[k + 3]")
                src.append(f"{inner}xr[k] = x; zr[k] {'=' if q == 0 else '+='} z{p} * x")
        src.append(f"{ind}" + "; ".join(f"z{b}r = zs[{b}]; w{b}r = ws[{b}]" for b in bodies))
        zw = {b: f"z{b}r[k]" for b in bodies}

        def out(b):
            return lambda name, ind: [f"{ind}w{b}r[k] = {name}"]
        src += loop(_cluster_step(c, bodies, zw, {b: out(b) for b in bodies}, True, inner),
                    f"acc[0] += s{c}_0")
        for b in bodies:
            for p in topo.ends_of[b]:
                src.append(f"{ind}q0 = (n0 + 1) & {mask}; ro = ring[{p}]; wr = ws[{b}]; "
                           f"xr = xs[{p}]")
                src += loop([f"{inner}u = wr[k] - xr[k]",
                             f"{inner}ig{p} += hh * (pv{p} + u); pv{p} = u",
                             f"{inner}q = (q0 + k) & {mask}; ro[q] = u; ro[q + {L}] = u"],
                            f"acc[1] += ig{p}")
    for j in range(topo.n_ends // 2):
        src.append(f"{ind}m0 = (front - {half + block - 1 + topo.back[2 * j] // 2}) & {mask}")
        src.append(f"{ind}ru = ring[{2 * j}, m0:m0 + {nk} + 1]; "
                   f"rv = ring[{2 * j + 1}, m0:m0 + {nk} + 1]")
        src += loop([f"{inner}t = 0.3 * (ru[k] - rv[k]) + 0.7 * (ru[k + 1] - rv[k + 1])",
                     f"{inner}ms{j} += t; mq{j} += t * t; mh{j} = max(mh{j}, t); "
                     f"ml{j} = min(ml{j}, t)"], f"acc[2] += ms{j}")
    return "\n".join(src + _footer(topo)) + "\n"


def generated(topo: Topology) -> list[tuple[str, str, int]]:
    """(label, source, steps per loop iteration) of every generated kernel."""
    return [("generated, blocks of 16 + output countdown", blocks(topo, 16, True), 16),
            ("generated, blocks of 16 (+ bookkeeping)", blocks(topo, 16), 16),
            ("generated, blocks of 64 (+ bookkeeping)", blocks(topo, 64), 64),
            ("generated, step-major + bookkeeping", step_major(topo, True), 1),
            ("generated, step-major core", step_major(topo, False), 1)]


def compile_kernel(source: str, tmp: Path, name: str):
    """Compile a generated kernel's source (written to tmp/name.py); returns its function."""
    path = tmp / f"{name}.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.run


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated time per run [s]")
    ap.add_argument("--repeats", type=int, default=7, help="alternating rounds (best kept)")
    args = ap.parse_args(argv)
    d = solver.load(ROOT / "assets" / "chain10.toml")
    topo = Topology(d)
    steps = int(round(args.seconds / DT))
    ec, ez2, cs = coefficients(topo)
    variants = []  # (label, timed callable returning ns/step)

    def product(output_step):
        def go():
            r = Run(d, duration=args.seconds, time_step=DT, output_step=output_step)
            t0 = time.thread_time()
            r.advance()
            return (time.thread_time() - t0) / r.steps.n_steps * 1e9
        return go

    variants.append(("product kernel, default output step", product(None)))
    variants.append(("product kernel, outputs off", product(args.seconds)))
    with tempfile.TemporaryDirectory() as tmp:
        for k, (label, source, per) in enumerate(generated(topo)):
            fn = compile_kernel(source, Path(tmp), f"floor{k}")

            def go(fn=fn, per=per):
                ring = np.zeros((topo.n_ends, 2 * topo.ring))
                acc = np.zeros(4)
                count = steps // per
                t0 = time.thread_time()
                fn(count, ring, ec, ez2, cs, acc, per, 10)
                t = time.thread_time() - t0
                if not np.isfinite(acc).all():
                    raise SystemExit(f"{label}: not finite (unstable synthetic coefficients)")
                return t / (count * per) * 1e9
            go(fn, per)  # compile
            variants.append((label, go))
        product(None)()  # load the product kernel's cache
        best = {label: math.inf for label, _ in variants}
        for _ in range(args.repeats):
            for label, go in variants:
                best[label] = min(best[label], go())
    base = best[variants[0][0]]
    print(f"chain10 at {DT * 1e6:g} us, {args.seconds:g} s simulated, best of {args.repeats} "
          "alternating runs (thread CPU time)")
    print(f"{'kernel':44s} {'ns/step':>8s} {'x real time':>12s} {'vs product':>11s}")
    for label, _ in variants:
        ns = best[label]
        print(f"{label:44s} {ns:8.1f} {DT * 1e9 / ns:12.1f} {ns / base:11.2f}")
    print(f"{'issue 2 target':44s} {100.0:8.1f} {100.0:12.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
