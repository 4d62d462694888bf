"""Running a driveline: :class:`Run` (chunked, for interactive use) and :func:`simulate`."""

from __future__ import annotations

import os
import time as _time
from typing import Callable

import numpy as np

from . import kernel
from .assembly import OUTPUT_MEMORY_LIMIT, Assembly, Steps, assemble, choose_time_step
from .errors import DrivelineError, SimulationError
from .model import Driveline
from .result import Result


def _memory_limit() -> int:
    try:
        physical = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        physical = OUTPUT_MEMORY_LIMIT * 2
    return int(min(OUTPUT_MEMORY_LIMIT, physical // 2))


class Run:
    """A simulation in progress. The explorer advances it chunk by chunk.

    Args:
        driveline: a validated driveline.
        duration: simulated time [s] (default: the file's `simulation.duration`).
        time_step: integration step [s] (default: the file's, else automatic; see
            :func:`solver.assembly.choose_time_step`).
        output_step: result sampling [s] (default: the file's, else automatic).

    Raises:
        DrivelineError: a step the method cannot take, or results that would not fit in
            memory.
    """

    def __init__(self, driveline: Driveline, duration: float | None = None,
                 time_step: float | None = None, output_step: float | None = None) -> None:
        self.driveline = driveline
        self.steps: Steps = choose_time_step(driveline, time_step, output_step, duration)
        self.asm: Assembly = assemble(driveline, self.steps)
        a = self.asm
        nb, ns = len(a.inertia), len(a.sh_z)
        ne = len(a.el_code)
        n_out = self.steps.n_out
        per_sample = 8 * (3 * nb + 5 * ns + 2 * ne + 2 * (ns + ne) + len(kernel.ENERGY_COLUMNS))
        need = per_sample * n_out
        limit = _memory_limit()
        if need > limit:
            min_step = self.steps.output_step * need / limit
            raise DrivelineError(
                f"the results would need {need / 2**30:.1f} GiB (limit {limit / 2**30:.1f} GiB): "
                f"{n_out} samples; use an output_step of at least {min_step:.3g} s or a "
                f"shorter duration", element="simulation", field="output_step")
        K = kernel
        self.bs = np.zeros((nb, 5))
        self.bs[:, K.S_THETA] = a.theta0
        self.bs[:, K.S_OMEGA] = a.omega0
        dt = self.steps.time_step
        # the delay rings: per shaft the u ring then the v ring, each stored twice in a row;
        # slot k % ln (k <= 0) holds the wave that left at t = k dt: the initial shaft state
        self.wav = np.zeros(int(4 * a.sh_buf_len.sum()))
        for j in range(ns):
            off, ln = a.sh_buf_off[j], a.sh_buf_len[j]
            k = -np.arange(ln)
            s = np.maximum(k * dt, -driveline.shafts[j].transit_time)
            slots = k % ln
            for copy in (0, ln):
                self.wav[off + copy + slots] = a.sh_u0[j] - a.sh_slope[j] * s
                self.wav[off + 2 * ln + copy + slots] = a.sh_v0[j] + a.sh_slope[j] * s
        self._model = a.packed()
        bf, bi, sf, si, ef, ei, lel, tf, ti, tab, harm, btq, cl, cb_idx, ce_idx, eni, enf = \
            self._model
        # end state: the waves arriving at t = 0 left the far end at -tau
        taus = np.array([sh.transit_time for sh in driveline.shafts])
        self.es = np.zeros((len(eni), 3))
        for p in range(len(eni)):
            j, side = eni[p, K.EN_SHAFT], eni[p, K.EN_SIDE]
            self.es[p, K.ES_WIN] = (a.sh_v0[j] - a.sh_slope[j] * taus[j] if side == 0
                                    else a.sh_u0[j] + a.sh_slope[j] * taus[j])
        self.escr = np.zeros((ne, 10))
        self.gc = np.zeros((ne, 2), np.int64)
        nsig = ns + ne
        self.st = np.zeros((nsig, 6))
        self.acc = np.zeros((len(cl), 5))
        self.o_body = np.zeros((n_out, nb, 3))
        self.o_sht = np.zeros((n_out, ns))
        self.o_shw = np.zeros((n_out, ns, 4))
        self.o_elf = np.zeros((n_out, ne))
        self.o_elct = np.zeros((n_out, ne), np.int8)
        self.o_env = np.zeros((n_out, nsig, 2))
        self.o_energy = np.zeros((n_out, len(K.ENERGY_COLUMNS)))
        self._out = (self.o_body, self.o_sht, self.o_shw, self.o_elf, self.o_elct, self.o_env,
                     self.o_energy)
        self.istate = np.zeros(4, np.int64)
        self.wall_time = 0.0
        K.initialize(self.bs, self.es, self.escr, self._model, a.max_cluster)
        m = np.diff(a.cl_body_ptr)
        self.linv = np.zeros(int((m * m).sum()))
        K.prepare_linear(dt, self.bs, np.zeros((nb, 6)), self.escr.copy(), bf, bi, ef, ei, tf,
                         ti, harm, btq, cl, cb_idx, ce_idx, self.linv)
        K.initial_output(dt, self.bs, self.wav, self.es, self.escr, self.st, self.acc,
                         self._out, self._model)
        first = np.concatenate([self.o_sht[0], self.o_elf[0]])
        self.st[:, K.ST_SUM] = first
        self.st[:, K.ST_SQ] = first**2
        self.st[:, K.ST_MAX] = first
        self.st[:, K.ST_MIN] = first
        self.st[:, K.ST_LO] = np.inf
        self.st[:, K.ST_HI] = -np.inf
        self.o_env[0, :, 0] = first
        self.o_env[0, :, 1] = first
        mc = a.max_cluster
        self._prog = np.zeros((len(cl) + ns, 4), np.int64)  # the kernel's schedule
        blk = a.block
        self._state = (self.bs, self.wav, self.es, np.zeros(len(eni), np.int64), self.escr,
                       self.gc, self.st, self.acc, np.zeros((nb, 6)), np.zeros(mc),
                       np.zeros((mc, mc)), np.zeros((len(a.tq_code), 2)), self.linv,
                       np.zeros((len(eni), blk)), np.zeros((nb, blk)), np.zeros((nb, blk)),
                       np.zeros((nb + 1, blk)))

    # -- progress -----------------------------------------------------------------------
    @property
    def step(self) -> int:
        """Steps done."""
        return int(self.istate[0])

    @property
    def time(self) -> float:
        """Simulated time reached [s]."""
        return self.step * self.steps.time_step

    @property
    def duration(self) -> float:
        """Simulated time of the whole run [s]."""
        return self.steps.n_steps * self.steps.time_step

    @property
    def done(self) -> bool:
        return self.step >= self.steps.n_steps

    @property
    def fraction(self) -> float:
        """Fraction of the run done, 0..1."""
        return self.step / self.steps.n_steps

    @property
    def newton_iterations(self) -> int:
        return int(self.istate[2])

    # -- work ---------------------------------------------------------------------------
    def advance(self, seconds: float | None = None) -> None:
        """Simulate `seconds` more of simulated time (to the end by default).

        Raises:
            SimulationError: Newton failed or the state stopped being finite.
        """
        if seconds is None:
            target = self.steps.n_steps
        else:
            target = min(self.steps.n_steps, self.step + max(1, round(seconds / self.steps.time_step)))
        t0 = _time.perf_counter()
        status = kernel.advance(target, self.steps.time_step, self.steps.output_every,
                                self.asm.block, self.istate, self._state, self._out,
                                self._model, self._prog)
        self.wall_time += _time.perf_counter() - t0
        if status != kernel.OK:
            self._raise(status)

    def _raise(self, status: int) -> None:
        t = int(self.istate[kernel.I_FAIL_STEP]) * self.steps.time_step
        if status == kernel.NEWTON_FAILED:
            c = int(self.istate[1])
            a = self.asm
            names = [self.driveline.bodies[i].name
                     for i in a.cl_body_idx[a.cl_body_ptr[c]:a.cl_body_ptr[c + 1]]]
            raise SimulationError(
                f"the implicit step did not converge at t = {t:.6g} s for bodies "
                f"{', '.join(names)}; try a smaller time_step (now {self.steps.time_step:.3g} s)"
                " or check stiffness/damping values")
        raise SimulationError(
            f"the solution stopped being finite at t = {t:.6g} s (diverged); try a smaller "
            f"time_step (now {self.steps.time_step:.3g} s) or check the parameters")

    def result(self) -> Result:
        """The results so far (a complete :class:`Result` once :attr:`done`)."""
        n_done = self.step // self.steps.output_every + 1
        return Result(self, n_done)


def simulate(driveline: Driveline, duration: float | None = None,
             time_step: float | None = None, output_step: float | None = None,
             progress: Callable[[float, Result], None] | None = None,
             chunk: float | None = None) -> Result:
    """Simulate a driveline and return its :class:`Result`.

    Args:
        driveline: from :func:`solver.load`.
        duration, time_step, output_step: override the file's `[simulation]` values [s].
        progress: called as ``progress(fraction, partial_result)`` after each chunk; raise
            :class:`solver.Cancelled` inside it to stop the run.
        chunk: simulated seconds per chunk when `progress` is given (default: 1/50 of the
            run).
    """
    run = Run(driveline, duration=duration, time_step=time_step, output_step=output_step)
    if progress is None:
        run.advance()
    else:
        step = chunk if chunk is not None else run.duration / 50
        while not run.done:
            run.advance(step)
            progress(run.fraction, run.result())
    return run.result()


def warm_up() -> float:
    """Compile (or load from the on-disk cache) the kernel with every element kind; seconds."""
    from .fileformat import loads

    t0 = _time.perf_counter()
    text = """
name = "warm-up"
[simulation]
duration = 0.002
[[bodies]]
name = "a"
inertia = 1.0
crank = { radius = 0.04, reciprocating_mass = 0.5, connecting_rod_ratio = 0.3 }
[[bodies]]
name = "b"
inertia = 1.0
[[bodies]]
name = "c"
inertia = 1.0
[[bodies]]
name = "d"
inertia = 1.0
[[bodies]]
name = "e"
inertia = 1.0
[[shafts]]
name = "s"
from = "a"
to = "b"
length = 0.5
diameter = 0.05
loss_factor = 1e-5
[[gears]]
name = "g"
from = "b"
to = "c"
base_radius_from = 0.05
base_radius_to = 0.1
mesh_stiffness = 1e8
stiffness_variation = 0.1
teeth_from = 20
backlash = 1e-4
mesh_damping = 100.0
[[couplings]]
name = "k"
from = "c"
to = "d"
stiffness = 1e4
characteristic = "friction"
friction_torque = 1.0
[[joints]]
name = "j"
from = "d"
to = "e"
bend_angle = 0.2
stiffness = 1e4
[[torques]]
body = "a"
kind = "engine"
mean_torque = 10.0
orders = [0.5, 1.0]
amplitudes = [1.0, 0.5]
[[torques]]
body = "a"
kind = "motor"
torque = 10.0
base_speed = 10.0
profile = [[0.0, 0.0], [0.001, 1.0]]
[[torques]]
body = "e"
kind = "drag"
constant = 1.0
quadratic = 0.1
[[torques]]
body = "e"
kind = "table"
points = [[0.0, 0.0], [1.0, 1.0]]
[[torques]]
body = "b"
kind = "constant"
torque = 1.0
"""
    simulate(loads(text, source="warm-up"))
    return _time.perf_counter() - t0


__all__ = ["Run", "simulate", "warm_up"]
