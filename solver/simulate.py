"""Running a driveline: :class:`Run` (chunked, for interactive use) and :func:`simulate`."""

from __future__ import annotations

import math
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
        f = np.float64
        self.theta = a.theta0.copy()
        self.omega = a.omega0.copy()
        self.acc = np.zeros(nb)
        self.rlast = np.zeros(nb)
        self.mlast = np.zeros(nb)
        total = int(a.sh_buf_len.sum())
        self.ubuf = np.zeros(total)
        self.vbuf = np.zeros(total)
        dt = self.steps.time_step
        for j in range(ns):
            # slot of step k <= 0 holds the wave that left at t = k dt: the initial shaft state
            off, ln = a.sh_buf_off[j], a.sh_buf_len[j]
            k = -np.arange(ln)
            s = np.maximum(k * dt, -driveline.shafts[j].transit_time)
            self.ubuf[off + (k % ln)] = a.sh_u0[j] - a.sh_slope[j] * s
            self.vbuf[off + (k % ln)] = a.sh_v0[j] + a.sh_slope[j] * s
        # waves arriving at t = 0 come from the initial (steady) histories
        taus = np.array([s.transit_time for s in driveline.shafts])
        self.win_l = a.sh_v0 - a.sh_slope * taus
        self.win_r = a.sh_u0 + a.sh_slope * taus
        self.sh_uv_int = np.zeros((ns, 2))
        self.acc_e = np.zeros(8)
        self.el_f = np.zeros(ne)
        self.el_ct = np.zeros(ne, np.int64)
        self.impacts = np.zeros(ne, np.int64)
        self.gap_steps = np.zeros(ne, np.int64)
        nsig = ns + ne
        self.st_sum = np.zeros(nsig)
        self.st_sq = np.zeros(nsig)
        self.st_max = np.full(nsig, -np.inf)
        self.st_min = np.full(nsig, np.inf)
        self.env_lo = np.full(nsig, np.inf)
        self.env_hi = np.full(nsig, -np.inf)
        self.o_theta = np.zeros((n_out, nb), f)
        self.o_omega = np.zeros((n_out, nb), f)
        self.o_acc = np.zeros((n_out, nb), f)
        self.o_sht = np.zeros((n_out, ns), f)
        self.o_shw = np.zeros((n_out, ns, 4), f)
        self.o_elf = np.zeros((n_out, ne), f)
        self.o_elct = np.zeros((n_out, ne), np.int8)
        self.o_envlo = np.zeros((n_out, nsig), f)
        self.o_envhi = np.zeros((n_out, nsig), f)
        self.o_energy = np.zeros((n_out, len(kernel.ENERGY_COLUMNS)), f)
        self.istate = np.zeros(3, np.int64)
        self.wall_time = 0.0
        kernel.initialize(
            self.theta, self.omega, self.acc, self.rlast, self.mlast, self.win_l, self.win_r,
            self.el_f, self.el_ct, a.inertia, a.damping, a.fixed, a.crank, a.zsum, a.etaz,
            a.sh_left, a.sh_right, a.sh_z, a.el_code, a.el_a, a.el_b, a.el_par,
            a.tq_code, a.tq_par, a.tq_tab_off, a.tq_tab_n, a.tab_t, a.tab_v,
            a.tq_harm_off, a.tq_harm_n, a.harm_q, a.harm_a, a.body_tq_ptr, a.body_tq_idx,
            a.cl_body_ptr, a.cl_body_idx, a.cl_el_ptr, a.cl_el_idx, a.local_idx,
            a.max_cluster)
        kernel._write_output(
            0, 0, self.steps.time_step, self.theta, self.omega, self.acc, self.ubuf,
            self.vbuf, self.sh_uv_int, a.sh_z, a.sh_delay, a.sh_buf_off, a.sh_buf_len,
            self.el_f, self.el_ct, a.el_code, a.el_par, np.zeros(ne), a.inertia, a.crank,
            self.acc_e, self.o_theta, self.o_omega, self.o_acc, self.o_sht, self.o_shw,
            self.o_elf, self.o_elct, self.o_energy)
        first = np.concatenate([self.o_sht[0], self.o_elf[0]])
        self.st_sum[:] = first
        self.st_sq[:] = first**2
        self.st_max[:] = first
        self.st_min[:] = first
        self.o_envlo[0] = first
        self.o_envhi[0] = first
        # the elastic energy at t = 0 (the kernel stores it from the next sample on)
        self.o_energy[0, 3] = _elastic_energy(a, self.theta, self.omega)
        self._static = (
            a.inertia, a.damping, a.fixed, a.crank, a.zsum, a.etaz,
            a.sh_left, a.sh_right, a.sh_z, a.sh_eta, a.sh_delay, a.sh_buf_off, a.sh_buf_len,
            a.sh_ap_m, a.sh_ap_g,
            a.el_code, a.el_a, a.el_b, a.el_par,
            a.tq_code, a.tq_par, a.tq_tab_off, a.tq_tab_n, a.tab_t, a.tab_v,
            a.tq_harm_off, a.tq_harm_n, a.harm_q, a.harm_a, a.body_tq_ptr, a.body_tq_idx,
            a.cl_body_ptr, a.cl_body_idx, a.cl_el_ptr, a.cl_el_idx, a.cl_linear, a.local_idx,
            a.max_cluster)
        self._state = (
            self.istate, self.theta, self.omega, self.acc, self.rlast, self.mlast,
            self.ubuf, self.vbuf, self.win_l, self.win_r, self.sh_uv_int, self.acc_e,
            self.el_f, self.el_ct, self.impacts, self.gap_steps,
            self.st_sum, self.st_sq, self.st_max, self.st_min, self.env_lo, self.env_hi,
            self.o_theta, self.o_omega, self.o_acc, self.o_sht, self.o_shw, self.o_elf,
            self.o_elct, self.o_envlo, self.o_envhi, self.o_energy)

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
                                *self._state, *self._static)
        self.wall_time += _time.perf_counter() - t0
        if status != kernel.OK:
            self._raise(status)

    def _raise(self, status: int) -> None:
        t = self.time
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


def _elastic_energy(a: Assembly, theta: np.ndarray, omega: np.ndarray) -> float:
    total = 0.0
    for k in range(len(a.el_code)):
        out = kernel.element_force(a.el_code[k], a.el_par[k], theta[a.el_a[k]],
                                   theta[a.el_b[k]], omega[a.el_a[k]], omega[a.el_b[k]])
        total += out[6]
    return total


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
_ = math
