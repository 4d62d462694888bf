"""Assembly: a validated :class:`~solver.model.Driveline` -> flat SI arrays for the kernel.

Nothing here runs in the time loop. It decides the time step, the delay of every shaft in
steps, the clusters (bodies tied by massless elements, solved together), and lays out the
element and torque parameters in the fixed-width arrays that :mod:`solver.kernel` reads.

Time step, when the file gives none (``choose_time_step``):

* hard limit: ``dt <= tau_min`` (the shortest shaft transit time) -- the wave method's
  explicitness condition: the wave arriving at ``t + dt`` must have left the far end before
  ``t``. A user step above it is refused, naming the shaft.
* accuracy: ``dt <= tau_min / 8`` (linear delay interpolation then damps a shaft's
  internal modes by less than ~1e-3 per transit, wave-method.md §10.2) and ``dt <= T_m / 60``
  for the local mode ``T_m = 2 pi / sqrt(k (g_a^2/I_a + g_b^2/I_b))`` of every massless
  element (about 1 % on the worst tooth-impact peak, 0.2 % typical, §10.4).
* the step then divides the output step exactly: ``dt = output_step / ceil(output_step /
  dt_max)``; the default output step is 1e-4 s (10 kHz) or the step itself if larger.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import DrivelineError
from .model import (
    ConstantTorque,
    Coupling,
    DragTorque,
    Driveline,
    EngineTorque,
    Gear,
    Joint,
    MotorTorque,
    Spring,
    TableTorque,
)

# element codes (kernel.element_force)
EL_LINEAR, EL_PROGRESSIVE, EL_FRICTION, EL_GEAR, EL_CARDAN = 0, 1, 2, 3, 4
# torque codes (kernel.body_torque)
TQ_CONSTANT, TQ_TABLE, TQ_DRAG, TQ_MOTOR, TQ_ENGINE = 0, 1, 2, 3, 4
EL_PAR = 8  # floats per element
TQ_PAR = 6  # floats per torque
DEFAULT_OUTPUT_STEP = 1e-4
SHAFT_STEPS_PER_TRANSIT = 8.0
STEPS_PER_MESH_PERIOD = 60.0
OUTPUT_MEMORY_LIMIT = 4 * 2**30  # bytes of result arrays we agree to allocate


@dataclass(frozen=True)
class Steps:
    """The integration and output steps of a run."""

    time_step: float
    """Integration step dt [s]."""
    output_every: int
    """Output sample every this many steps."""
    n_steps: int
    """Steps in the run."""

    @property
    def output_step(self) -> float:
        """Output sampling [s]."""
        return self.time_step * self.output_every

    @property
    def n_out(self) -> int:
        """Output samples including t = 0."""
        return self.n_steps // self.output_every + 1


def local_mode_periods(d: Driveline) -> dict[str, float]:
    """Period [s] of the local mode of each massless element between its two bodies."""
    inertia = {b.name: b.inertia + _crank_mean_inertia(b) for b in d.bodies}
    fixed = {b.name for b in d.bodies if b.fixed}
    periods = {}
    for e in d.massless():
        k, ga, gb = _linear_stiffness(e)
        if k <= 0:
            continue
        flex = 0.0
        if e.from_ not in fixed:
            flex += ga**2 / inertia[e.from_]
        if e.to not in fixed:
            flex += gb**2 / inertia[e.to]
        if flex > 0:
            periods[e.name] = 2 * math.pi / math.sqrt(k * flex)
    return periods


def _linear_stiffness(e) -> tuple[float, float, float]:
    """(stiffness, g_from, g_to) of a massless element linearised at zero twist."""
    if isinstance(e, Gear):
        k = e.mesh_stiffness * (1 + e.stiffness_variation)
        return k, e.base_radius_from, e.base_radius_to
    return e.stiffness, 1.0, 1.0


def _crank_mean_inertia(b) -> float:
    if b.crank is None:
        return 0.0
    phi = np.linspace(0, 2 * np.pi, 721)[:-1]
    return float(np.mean(crank_inertia(b.crank, phi)[0]))


def crank_inertia(crank, phi):
    """(I_rec, dI_rec/dphi) [kg m^2, kg m^2/rad] of a slider-crank at crank angle phi."""
    m, r, lam = crank.reciprocating_mass, crank.radius, crank.connecting_rod_ratio
    s, c = np.sin(phi), np.cos(phi)
    q = np.sqrt(1 - (lam * s) ** 2)
    f = s + lam * s * c / q
    df = c + lam * (np.cos(2 * phi) / q + lam**2 * s**2 * c**2 / q**3)
    return m * r * r * f * f, 2 * m * r * r * f * df


def choose_time_step(d: Driveline, time_step: float | None = None,
                     output_step: float | None = None, duration: float | None = None) -> Steps:
    """The integration step, output step and step count of a run (see module docs)."""
    sim = d.simulation
    duration = sim.duration if duration is None else duration
    time_step = sim.time_step if time_step is None else time_step
    output_step = sim.output_step if output_step is None else output_step
    if not (duration > 0 and math.isfinite(duration)):
        raise DrivelineError(f"duration = {duration!r}: must be a finite number > 0 [s]",
                             element="simulation", field="duration")
    limit, limiting_shaft = math.inf, None
    for s in d.shafts:
        if s.transit_time < limit:
            limit, limiting_shaft = s.transit_time, s.name
    if time_step is not None:
        if not (time_step > 0 and math.isfinite(time_step)):
            raise DrivelineError(f"time_step = {time_step!r}: must be a finite number > 0 [s]",
                                 element="simulation", field="time_step")
        if time_step > limit * (1 + 1e-12):
            raise DrivelineError(
                f"time_step = {time_step:g} s exceeds the transit time of shaft "
                f"'{limiting_shaft}' ({limit:.6g} s); the wave method needs time_step <= "
                f"{limit:.6g} s (the largest allowed step)",
                element="simulation", field="time_step")
        dt_max = time_step
    else:
        dt_max = limit / SHAFT_STEPS_PER_TRANSIT
        for period in local_mode_periods(d).values():
            dt_max = min(dt_max, period / STEPS_PER_MESH_PERIOD)
        if not math.isfinite(dt_max):  # no shafts, no springs: a few hundred steps
            dt_max = duration / 1000.0
    if output_step is None:
        output_step = max(DEFAULT_OUTPUT_STEP, dt_max)
        if dt_max > DEFAULT_OUTPUT_STEP and time_step is None:
            output_step = _nice_floor(dt_max)
    if output_step < dt_max * (1 - 1e-12) and time_step is not None:
        raise DrivelineError(
            f"output_step = {output_step:g} s is shorter than time_step = {time_step:g} s",
            element="simulation", field="output_step")
    if time_step is None:
        every = max(1, math.ceil(output_step / dt_max * (1 - 1e-12)))
        dt = output_step / every
    else:
        dt = time_step
        every = max(1, round(output_step / dt))
    n_steps = max(1, round(duration / dt))
    steps = Steps(time_step=dt, output_every=every, n_steps=n_steps)
    return steps


def _nice_floor(x: float) -> float:
    """Largest 1, 2, 2.5 or 5 times a power of ten not above x."""
    e = math.floor(math.log10(x))
    for m in (5.0, 2.5, 2.0, 1.0):
        if m * 10**e <= x * (1 + 1e-12):
            return m * 10**e
    return 10**e


@dataclass
class Assembly:
    """Flat arrays for :func:`solver.kernel.advance`. All SI. Built by :func:`assemble`."""

    driveline: Driveline
    steps: Steps
    # bodies
    inertia: np.ndarray
    damping: np.ndarray
    fixed: np.ndarray  # int8
    crank: np.ndarray  # (nb, 4): m r^2, lambda, phase, has_crank
    theta0: np.ndarray
    omega0: np.ndarray
    zsum: np.ndarray  # sum of shaft-end impedances at each body
    etaz: np.ndarray  # sum of eta*Z at each body
    # shafts
    sh_left: np.ndarray
    sh_right: np.ndarray
    sh_z: np.ndarray
    sh_eta: np.ndarray
    sh_delay: np.ndarray  # tau / dt, >= 1
    sh_buf_off: np.ndarray
    sh_buf_len: np.ndarray
    sh_base: np.ndarray  # delay read at n - base + mu by Lagrange (-1: linear interpolation)
    sh_lagrange: np.ndarray  # (ns, 4) Lagrange weights of samples i0-1 .. i0+2
    sh_u0: np.ndarray  # departing waves at t = 0
    sh_v0: np.ndarray
    sh_slope: np.ndarray  # initial history: u(s) = u0 - slope s, v(s) = v0 + slope s, s <= 0
    # massless elements
    el_code: np.ndarray
    el_a: np.ndarray
    el_b: np.ndarray
    el_par: np.ndarray  # (ne, EL_PAR)
    # torques
    tq_code: np.ndarray
    tq_body: np.ndarray
    tq_par: np.ndarray  # (nt, TQ_PAR)
    tq_tab_off: np.ndarray
    tq_tab_n: np.ndarray
    tab_t: np.ndarray
    tab_v: np.ndarray
    tq_harm_off: np.ndarray
    tq_harm_n: np.ndarray
    harm_q: np.ndarray
    harm_a: np.ndarray
    body_tq_ptr: np.ndarray
    body_tq_idx: np.ndarray
    # clusters
    cl_body_ptr: np.ndarray
    cl_body_idx: np.ndarray
    cl_el_ptr: np.ndarray
    cl_el_idx: np.ndarray
    cl_linear: np.ndarray  # int8: one Newton step is exact
    local_idx: np.ndarray  # body -> index among the free bodies of its cluster, -1 if fixed
    max_cluster: int
    cluster_of: np.ndarray  # body -> its cluster
    sh_back: np.ndarray  # the arriving wave's first sample lies sh_back steps back
    sh_weights: np.ndarray  # (ns, 4) its weights on 4 consecutive samples
    el_lin: np.ndarray  # (ne, 6) k, c, g_a, g_b, torque scale, gear flag (kernel L_*)
    block: int  # steps a cluster advances per round of the schedule (skew)
    cl_lag: np.ndarray  # cluster -> its lag behind the schedule's front [steps]
    cl_order: np.ndarray  # the clusters in the order a round runs them
    sh_cl: np.ndarray  # (ns, 2) clusters of each shaft's from and to ends

    def packed(self) -> tuple:
        """The model arrays in the packed layout of :mod:`solver.kernel` (column constants
        there): bf, bi, sf, si, ef, ei, lel, tf, ti, tab, harm, btq, cl, cb_idx, ce_idx, eni,
        enf.

        Linear clusters' inverse Jacobians take sum(m_c^2) floats at cl[:, C_INV_OFF]
        (filled by kernel.prepare_linear). Shaft ends are sorted by cluster and body."""
        nb, ns = len(self.inertia), len(self.sh_z)
        mconst = np.zeros(nb)  # the constant external torques on each body [N m]
        for k in range(len(self.tq_code)):
            if self.tq_code[k] == TQ_CONSTANT:
                mconst[self.tq_body[k]] += self.tq_par[k, 0]
        bf = np.column_stack([self.inertia, self.damping, self.zsum, self.etaz,
                              self.crank[:, 0], self.crank[:, 1], self.crank[:, 2],
                              self.crank[:, 3], 1.0 / (self.inertia + self.etaz),
                              mconst]).reshape(nb, 10)
        bi = np.column_stack([self.fixed.astype(np.int64), self.local_idx,
                              self.body_tq_ptr[:-1], self.body_tq_ptr[1:]]).reshape(nb, 4)
        # mid-span (n - delay/2: statistics and output) as (k, mu): the value at n - k + mu
        mid = 0.5 * self.sh_delay
        mid_k = np.ceil(mid)
        mid_mu = mid_k - mid
        # shaft ends: the left end (side 0) reads the v ring and writes the u ring
        ncl = len(self.cl_linear)
        ends = []
        for j in range(ns):
            for side, body in ((0, self.sh_left[j]), (1, self.sh_right[j])):
                ends.append((int(self.cluster_of[body]), int(body), j, side))
        ends.sort()  # by cluster, then body: a body's ends are consecutive
        eni = np.zeros((len(ends), 8), np.int64)
        enf = np.zeros((len(ends), 6))
        n_ptr = np.zeros(ncl + 1, np.int64)
        for p, (c, body, j, side) in enumerate(ends):
            uoff, ln = self.sh_buf_off[j], self.sh_buf_len[j]
            voff = uoff + 2 * ln
            local = nb if self.fixed[body] else body  # its row of the kernel's wb
            eni[p] = (body, j, side, voff if side == 0 else uoff, uoff if side == 0 else voff,
                      ln, self.sh_back[j], local)
            enf[p, :2] = (self.sh_z[j], self.sh_eta[j] * self.sh_z[j])
            enf[p, 2:] = self.sh_weights[j]
            n_ptr[c + 1] += 1
        n_ptr = np.cumsum(n_ptr)
        sf = np.column_stack([self.sh_z, self.sh_delay, 1.0 - mid_mu, mid_mu]).reshape(ns, 4)
        si = np.column_stack([self.sh_buf_off, self.sh_buf_off + 2 * self.sh_buf_len,
                              self.sh_buf_len, mid_k, self.sh_cl[:, 0],
                              self.sh_cl[:, 1]]).reshape(ns, 6).astype(np.int64)
        ne, nt = len(self.el_code), len(self.tq_code)
        ei = np.column_stack([self.el_code, self.el_a, self.el_b]).reshape(ne, 3).astype(np.int64)
        # engine harmonics whose orders are multiples k * base of one base order (k <= 64)
        # also as a dense list k = 1..kmax (order, amplitude), summed by recurrence
        tf = self.tq_par.copy()
        dense_off = np.zeros(nt, np.int64)
        dense_n = np.zeros(nt, np.int64)
        dense: list[tuple[float, float]] = []
        for k in range(nt):
            h0, hn = self.tq_harm_off[k], self.tq_harm_n[k]
            if self.tq_code[k] != TQ_ENGINE or hn == 0:
                continue
            orders, amps = self.harm_q[h0:h0 + hn], self.harm_a[h0:h0 + hn]
            base = float(orders.min())
            if not base > 0:
                continue
            mult = orders / base
            kint = np.round(mult).astype(np.int64)
            if np.any(np.abs(mult - kint) > 1e-12 * mult) or kint.max() > 64:
                continue
            amp = np.zeros(kint.max())
            np.add.at(amp, kint - 1, amps)
            dense_off[k] = len(self.harm_q) + len(dense)
            dense_n[k] = len(amp)
            dense.extend(((q + 1) * base, a) for q, a in enumerate(amp))
            tf[k, 2] = base
        ti = np.column_stack([self.tq_code, self.tq_body, self.tq_tab_off, self.tq_tab_n,
                              self.tq_harm_off, self.tq_harm_n, dense_off,
                              dense_n]).reshape(nt, 8).astype(np.int64)
        tab = np.column_stack([self.tab_t, self.tab_v]).reshape(-1, 2)
        harm = np.column_stack([self.harm_q, self.harm_a]).reshape(-1, 2)
        if dense:
            harm = np.vstack([harm, np.array(dense, float)])
        m = np.diff(self.cl_body_ptr)
        inv_off = np.concatenate([[0], np.cumsum(m * m)[:-1]]) if ncl else m
        # kinds (kernel KIND_*): one free body without elements, or two free bodies and one
        # element, are solved with their state in registers (linear with constant external
        # torques in closed form, the others by Newton)
        n_el = np.diff(self.cl_el_ptr)
        simple = np.zeros(ncl, np.int64)

        def constant_torques(i: int) -> bool:
            tqs = self.body_tq_idx[self.body_tq_ptr[i]:self.body_tq_ptr[i + 1]]
            return all(self.tq_code[k] == TQ_CONSTANT for k in tqs)

        for c in range(ncl):
            bodies = self.cl_body_idx[self.cl_body_ptr[c]:self.cl_body_ptr[c + 1]]
            if self.cl_linear[c] != 1:  # Newton; one body, or two and one element
                if m[c] == 1 and n_el[c] == 0:
                    simple[c] = 3
                elif m[c] == 2 and n_el[c] == 1:
                    k = self.cl_el_idx[self.cl_el_ptr[c]]
                    if not (self.fixed[self.el_a[k]] or self.fixed[self.el_b[k]]):
                        simple[c] = 4
                continue
            if not all(constant_torques(i) for i in bodies):
                continue
            if m[c] == 1 and n_el[c] == 0:
                simple[c] = 1
            elif m[c] == 2 and n_el[c] == 1:
                k = self.cl_el_idx[self.cl_el_ptr[c]]
                if not (self.fixed[self.el_a[k]] or self.fixed[self.el_b[k]]):
                    simple[c] = 2
        cl = np.column_stack([self.cl_body_ptr[:-1], self.cl_body_ptr[1:], self.cl_el_ptr[:-1],
                              self.cl_el_ptr[1:], self.cl_linear, inv_off, n_ptr[:-1],
                              n_ptr[1:], simple, self.cl_lag,
                              self.cl_order]).reshape(ncl, 11).astype(np.int64)
        c = np.ascontiguousarray
        return (c(bf), c(bi), c(sf), c(si), c(self.el_par), c(ei), c(self.el_lin), c(tf),
                c(ti), c(tab), c(harm), c(self.body_tq_idx), c(cl), c(self.cl_body_idx),
                c(self.cl_el_idx), c(eni), c(enf))

    @property
    def names(self):
        d = self.driveline
        return ([b.name for b in d.bodies], [s.name for s in d.shafts],
                [e.name for e in d.massless()])


MAX_BLOCK = 64


def look_ahead(back: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Per shaft, how far [steps] a cluster may run ahead of the far end's departures.

    A shaft end reads at step s the samples s - back .. s - back + 3 (weights); the newest
    with a non-zero weight must have been written before a block began at n, for every s
    in the block n .. n + K - 1: K <= back - r + 1 (r: the newest weighted sample's index).
    8 steps per transit give >= 6.
    """
    out = np.zeros(len(back), np.int64)
    for j in range(len(back)):
        r = max(q for q in range(4) if weights[j, q] != 0.0) if np.any(weights[j]) else 0
        out[j] = max(1, int(back[j]) - r + 1)
    return out


def block_steps(back: np.ndarray, weights: np.ndarray) -> int:
    """Steps every cluster may advance on its own when all advance in step (the shortest
    look-ahead); at least 1, at most MAX_BLOCK."""
    la = look_ahead(back, weights)
    return int(min(MAX_BLOCK, la.min())) if len(la) else MAX_BLOCK


def skew(ends: np.ndarray, ahead: np.ndarray,
         n_clusters: int) -> tuple[np.ndarray, int, np.ndarray]:
    """Per-cluster lags [steps], the time block and the processing order of the skewed
    schedule (kernel.advance).

    Clusters run one after another in `order`, each up to `front - lag`; the front
    advances by the block each round. For a shaft (ends[j] = its two clusters) between
    c, processed first, and d, with look-ahead D and delta = lag_c - lag_d: d reads c's
    waves of this round, so delta <= D; c reads d's of the round before, so block <= D +
    delta. When the shafts join the clusters into a two-colourable graph (chains, trees,
    even loops; no shaft with both ends in one cluster), the first colour runs first with
    lag Dmin, the second with lag 0: every shaft gets delta = Dmin, so blocks of 2 Dmin
    (Dmin: the shortest look-ahead) with every cluster within Dmin steps of the others
    (their output samples stay close together in memory). Otherwise all lags are zero,
    the block is Dmin and the clusters run in index order (everything in step).
    Returns (lag, block, order).
    """
    natural = np.arange(n_clusters, dtype=np.int64)
    if len(ahead) == 0:
        return np.zeros(n_clusters, np.int64), MAX_BLOCK, natural
    base = int(min(MAX_BLOCK, ahead.min()))
    lockstep = np.zeros(n_clusters, np.int64), base, natural
    nbr: list[list[int]] = [[] for _ in range(n_clusters)]
    for a, b in ends:
        if a == b:
            return lockstep
        nbr[int(a)].append(int(b))
        nbr[int(b)].append(int(a))
    colour = -np.ones(n_clusters, np.int64)
    for root in range(n_clusters):
        if colour[root] >= 0:
            continue
        colour[root] = 0
        stack = [root]
        while stack:
            c = stack.pop()
            for d in nbr[c]:
                if colour[d] < 0:
                    colour[d] = 1 - colour[c]
                    stack.append(d)
                elif colour[d] == colour[c]:
                    return lockstep  # an odd loop of shafts
    block = int(min(MAX_BLOCK, 2 * base))
    if block <= base:
        return lockstep
    lag = np.where(colour == 0, base, 0).astype(np.int64)
    order = np.concatenate([natural[colour == 0], natural[colour == 1]]).astype(np.int64)
    return lag, block, order


def clusters(d: Driveline) -> list[list[int]]:
    """Connected components of the bodies under massless elements (indices, file order)."""
    parent = list(range(len(d.bodies)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for e in d.massless():
        a, b = find(d.body_index(e.from_)), find(d.body_index(e.to))
        if a != b:
            parent[max(a, b)] = min(a, b)
    groups: dict[int, list[int]] = {}
    for i in range(len(d.bodies)):
        groups.setdefault(find(i), []).append(i)
    return list(groups.values())


def _table(points) -> tuple[list[float], list[float]]:
    return [float(p[0]) for p in points], [float(p[1]) for p in points]


def assemble(d: Driveline, steps: Steps) -> Assembly:
    """Lay the driveline out in flat arrays for the kernel."""
    dt = steps.time_step
    nb = len(d.bodies)
    bidx = {b.name: i for i, b in enumerate(d.bodies)}
    inertia = np.array([b.inertia for b in d.bodies], float)
    damping = np.array([b.damping for b in d.bodies], float)
    fixed = np.array([1 if b.fixed else 0 for b in d.bodies], np.int8)
    crank = np.zeros((nb, 4))
    for i, b in enumerate(d.bodies):
        if b.crank is not None:
            c = b.crank
            crank[i] = (c.reciprocating_mass * c.radius**2, c.connecting_rod_ratio, c.phase, 1.0)
    theta0 = np.array([b.initial_angle for b in d.bodies], float)
    omega0 = np.array([0.0 if b.fixed else b.initial_speed for b in d.bodies], float)

    ns = len(d.shafts)
    sh_left = np.array([bidx[s.from_] for s in d.shafts], np.int64)
    sh_right = np.array([bidx[s.to] for s in d.shafts], np.int64)
    sh_z = np.array([s.impedance for s in d.shafts], float)
    sh_eta = np.array([s.loss_factor for s in d.shafts], float)
    delay = np.array([s.transit_time / dt for s in d.shafts], float)
    snapped = np.round(delay)
    delay = np.where(np.abs(delay - snapped) < 1e-9, snapped, delay)
    if ns and delay.min() < 1.0:
        j = int(np.argmin(delay))
        raise DrivelineError(
            f"time_step = {dt:g} s exceeds the transit time of shaft '{d.shafts[j].name}' "
            f"({d.shafts[j].transit_time:.6g} s); the largest allowed step is "
            f"{d.shafts[j].transit_time:.6g} s", element="simulation", field="time_step")
    # delay = D_int + frac: read at i0 + mu with i0 = n - base (see kernel, step 1)
    d_int = np.floor(delay)
    frac = delay - d_int
    base = np.where(frac > 0, d_int, d_int - 1).astype(np.int64)
    mu = np.where(frac > 0, 1.0 - frac, 0.0)
    cubic = np.where(frac > 0, base >= 2, base >= 0)
    sh_base = np.where(cubic, base, -1).astype(np.int64)
    sh_lagrange = np.column_stack([-mu * (mu - 1) * (mu - 2) / 6, (mu + 1) * (mu - 1) * (mu - 2) / 2,
                                   -(mu + 1) * mu * (mu - 2) / 2, (mu + 1) * mu * (mu - 1) / 6])
    sh_lagrange = sh_lagrange.reshape(ns, 4)
    # the arriving wave as weights of 4 consecutive samples, the first sh_back steps back:
    # Lagrange at n - base + mu, or linear interpolation at n + 1 - delay (delays < 2 steps)
    lin_k = np.ceil(delay)
    lin_mu = lin_k - delay
    sh_back = np.where(sh_base >= 0, sh_base + 1, lin_k - 1).astype(np.int64)
    lin_w = np.column_stack([1.0 - lin_mu, lin_mu, np.zeros(ns), np.zeros(ns)]).reshape(ns, 4)
    sh_weights = np.where((sh_base >= 0)[:, None], sh_lagrange, lin_w)
    # clusters (bodies tied by massless elements), their lags and the time block
    groups = clusters(d)
    cluster_of = np.zeros(nb, np.int64)
    for c, g in enumerate(groups):
        for i in g:
            cluster_of[i] = c
    ahead = look_ahead(sh_back, sh_weights)
    sh_cl = np.array([[cluster_of[sh_left[j]], cluster_of[sh_right[j]]] for j in range(ns)],
                     np.int64).reshape(ns, 2)
    cl_lag, block, cl_order = skew(sh_cl, ahead, len(groups))
    # each ring holds the samples still read while its two ends run up to a block plus
    # their lag difference apart: delay + 2 blocks + the lag difference + a margin
    buf_len = ((np.floor(delay).astype(np.int64) + 2 * block
                + np.abs(cl_lag[sh_cl[:, 0]] - cl_lag[sh_cl[:, 1]]) + 8) if ns
               else np.zeros(0, np.int64))
    # u ring then v ring of each shaft, each stored twice in a row (2 * buf_len)
    buf_off = (np.concatenate([[0], np.cumsum(4 * buf_len)[:-1]]).astype(np.int64) if ns
               else buf_len)
    zsum = np.zeros(nb)
    etaz = np.zeros(nb)
    sh_u0 = np.zeros(ns)
    sh_v0 = np.zeros(ns)
    sh_slope = np.zeros(ns)
    for j, s in enumerate(d.shafts):
        L, R = sh_left[j], sh_right[j]
        zsum[L] += sh_z[j]
        zsum[R] += sh_z[j]
        etaz[L] += sh_eta[j] * sh_z[j]
        etaz[R] += sh_eta[j] * sh_z[j]
        # initial state: uniform static twist torque, speed linear from one end to the other
        torque0 = s.stiffness * (theta0[L] - theta0[R])
        sh_u0[j] = 0.5 * (omega0[L] + torque0 / sh_z[j])
        sh_v0[j] = 0.5 * (omega0[R] - torque0 / sh_z[j])
        sh_slope[j] = 0.5 * (omega0[R] - omega0[L]) / s.transit_time

    massless = list(d.massless())
    ne = len(massless)
    el_code = np.zeros(ne, np.int64)
    el_a = np.array([bidx[e.from_] for e in massless], np.int64)
    el_b = np.array([bidx[e.to] for e in massless], np.int64)
    el_par = np.zeros((ne, EL_PAR))
    nonlinear = np.zeros(ne, bool)
    for k, e in enumerate(massless):
        if isinstance(e, Spring):
            el_code[k] = EL_LINEAR
            el_par[k, :2] = (e.stiffness, e.damping)
        elif isinstance(e, Coupling):
            if e.characteristic == "linear":
                el_code[k] = EL_LINEAR
                el_par[k, :2] = (e.stiffness, e.damping)
            elif e.characteristic == "progressive":
                el_code[k] = EL_PROGRESSIVE
                el_par[k, :3] = (e.stiffness, e.damping, e.reference_twist)
                nonlinear[k] = True
            else:
                el_code[k] = EL_FRICTION
                el_par[k, :4] = (e.stiffness, e.damping, e.friction_torque, e.friction_speed)
                nonlinear[k] = e.friction_torque > 0
        elif isinstance(e, Gear):
            el_code[k] = EL_GEAR
            el_par[k] = (e.mesh_stiffness, e.stiffness_variation, float(e.teeth_from),
                         e.mesh_phase, e.backlash, e.mesh_damping,
                         e.base_radius_from, e.base_radius_to)
            nonlinear[k] = e.backlash > 0 or e.stiffness_variation > 0
        elif isinstance(e, Joint):
            el_code[k] = EL_CARDAN
            el_par[k, :3] = (e.bend_angle, e.stiffness, e.damping)
            nonlinear[k] = e.bend_angle > 0
        else:  # pragma: no cover - the model has no other massless kind
            raise TypeError(type(e))

    nt = len(d.torques)
    tq_code = np.zeros(nt, np.int64)
    tq_body = np.array([bidx[t.body] for t in d.torques], np.int64)
    tq_par = np.zeros((nt, TQ_PAR))
    tq_tab_off = np.zeros(nt, np.int64)
    tq_tab_n = np.zeros(nt, np.int64)
    tq_harm_off = np.zeros(nt, np.int64)
    tq_harm_n = np.zeros(nt, np.int64)
    tab_t: list[float] = []
    tab_v: list[float] = []
    harm_q: list[float] = []
    harm_a: list[float] = []
    torque_nonlinear = np.zeros(nb, bool)

    def add_table(k: int, points) -> None:
        ts, vs = _table(points)
        tq_tab_off[k] = len(tab_t)
        tq_tab_n[k] = len(ts)
        tab_t.extend(ts)
        tab_v.extend(vs)

    for k, t in enumerate(d.torques):
        i = tq_body[k]
        if isinstance(t, ConstantTorque):
            tq_code[k] = TQ_CONSTANT
            tq_par[k, 0] = t.torque
        elif isinstance(t, TableTorque):
            tq_code[k] = TQ_TABLE
            add_table(k, t.points)
        elif isinstance(t, DragTorque):
            tq_code[k] = TQ_DRAG
            tq_par[k, :3] = (t.constant, t.quadratic, t.regularization_speed)
            torque_nonlinear[i] = True
        elif isinstance(t, MotorTorque):
            tq_code[k] = TQ_MOTOR
            tq_par[k, :4] = (t.torque, t.base_speed, t.ripple, t.ripple_frequency)
            add_table(k, t.profile)
            torque_nonlinear[i] = True
        elif isinstance(t, EngineTorque):
            tq_code[k] = TQ_ENGINE
            tq_par[k, :2] = (t.mean_torque, t.firing_angle)
            add_table(k, t.profile)
            tq_harm_off[k] = len(harm_q)
            tq_harm_n[k] = len(t.orders)
            harm_q.extend(float(q) for q in t.orders)
            harm_a.extend(float(a) for a in t.amplitudes)
            torque_nonlinear[i] = True
        else:  # pragma: no cover
            raise TypeError(type(t))
    order = np.argsort(tq_body, kind="stable")
    counts = np.bincount(tq_body, minlength=nb) if nt else np.zeros(nb, np.int64)
    body_tq_ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    body_tq_idx = order.astype(np.int64)

    cl_body_ptr = [0]
    cl_body_idx: list[int] = []
    cl_el_ptr = [0]
    cl_el_idx: list[int] = []
    cl_linear = []
    local_idx = -np.ones(nb, np.int64)
    for c, g in enumerate(groups):
        free = [i for i in g if not fixed[i]]
        for pos, i in enumerate(free):
            local_idx[i] = pos
        cl_body_idx.extend(free)
        cl_body_ptr.append(len(cl_body_idx))
    members: list[list[int]] = [[] for _ in groups]
    for k in range(ne):
        members[cluster_of[el_a[k]]].append(k)
    for c, g in enumerate(groups):
        cl_el_idx.extend(members[c])
        cl_el_ptr.append(len(cl_el_idx))
        lin = not any(nonlinear[k] for k in members[c])
        lin = lin and not any(crank[i, 3] > 0 or torque_nonlinear[i] for i in g)
        cl_linear.append(1 if lin else 0)
    max_cluster = max([cl_body_ptr[c + 1] - cl_body_ptr[c] for c in range(len(groups))] + [1])
    # linear element constants (k, c, g_a, g_b) for the linear clusters' closed-form step,
    # the torque signal's scale (gears: base_radius_from) and the gear flag (2: backlash)
    el_lin = np.zeros((ne, 6))
    for k, e in enumerate(massless):
        p = el_par[k]
        if el_code[k] == EL_GEAR:
            el_lin[k] = (p[0], p[5], p[6], p[7], p[6], 2.0 if p[4] > 0 else 1.0)
        else:
            el_lin[k] = (p[1] if el_code[k] == EL_CARDAN else p[0],
                         p[2] if el_code[k] == EL_CARDAN else p[1], 1.0, 1.0, 1.0, 0.0)

    return Assembly(
        driveline=d, steps=steps,
        inertia=inertia, damping=damping, fixed=fixed, crank=crank,
        theta0=theta0, omega0=omega0, zsum=zsum, etaz=etaz,
        sh_left=sh_left, sh_right=sh_right, sh_z=sh_z, sh_eta=sh_eta, sh_delay=delay,
        sh_buf_off=buf_off, sh_buf_len=buf_len, sh_base=sh_base, sh_lagrange=sh_lagrange, sh_u0=sh_u0, sh_v0=sh_v0, sh_slope=sh_slope,
        el_code=el_code, el_a=el_a, el_b=el_b, el_par=el_par,
        tq_code=tq_code, tq_body=tq_body, tq_par=tq_par,
        tq_tab_off=tq_tab_off, tq_tab_n=tq_tab_n,
        tab_t=np.array(tab_t, float), tab_v=np.array(tab_v, float),
        tq_harm_off=tq_harm_off, tq_harm_n=tq_harm_n,
        harm_q=np.array(harm_q, float), harm_a=np.array(harm_a, float),
        body_tq_ptr=body_tq_ptr, body_tq_idx=body_tq_idx,
        cl_body_ptr=np.array(cl_body_ptr, np.int64), cl_body_idx=np.array(cl_body_idx, np.int64),
        cl_el_ptr=np.array(cl_el_ptr, np.int64), cl_el_idx=np.array(cl_el_idx, np.int64),
        cl_linear=np.array(cl_linear, np.int8), local_idx=local_idx, max_cluster=max_cluster,
        cluster_of=cluster_of, sh_back=sh_back, sh_weights=sh_weights, el_lin=el_lin,
        block=block, cl_lag=cl_lag, cl_order=cl_order, sh_cl=sh_cl,
    )
