"""An independent lumped-parameter reference for a :class:`solver.model.Driveline`.

Nothing here comes from the wave solver: only the frozen model dataclasses are read. Every
element law is re-written from the docstrings in ``solver/model.py``:

* each shaft is cut into N equal segments (N + 1 nodes, the end nodes being the end bodies);
  lumped mass: each segment's inertia I_s / N is shared half-and-half by its two nodes, each
  segment is a spring of stiffness N k;
* the paper's shaft end damping (``loss_factor`` eta) is a torque
  ``-eta k_e (omega_body - omega_neighbour)``, ``k_e = N k``, on each end body only (no
  reaction on the neighbour node; wave-method.md section 6): it converges to the continuum
  boundary condition T_body = T + eta T' at first order in 1/N and, like the paper's model,
  does not conserve angular momentum exactly;
* bodies: constant inertia plus, for crank bodies, ``m (dx/dphi)^2`` of the exact
  slider-crank, with the ``1/2 I'(theta) omega^2`` term; viscous damping to ground; fixed
  bodies do not move;
* massless elements: Spring, Coupling (linear, progressive, friction), Gear (varying
  stiffness, dead zone, ElastoBacklash contact), Joint (Cardan kinematics + flexibility);
* torques: constant, table, drag, motor, engine.

The equations of motion, one per node, are
``I(theta) omega' = sum of element torques + external torque - d omega - 1/2 I' omega^2``,
integrated by ``scipy.integrate.solve_ivp``.

The right-hand side is vectorised: the linear part (shaft segments, springs, linear couplings,
body damping) is one matrix product; every non-linear element family is evaluated for all its
members at once. All element functions take node arrays of shape (n, k) so that the same code
computes the right-hand side (k = 1) and the output signals over all output times (k = nt).

Usage::

    lumped = LumpedModel(driveline, segments=8)
    out = lumped.simulate(t_eval, rtol=1e-9)
    out["motor_shaft.torque"], out["mesh1.torque"], out["wheels.speed"]

Signal names are the solver's: ``"<shaft>.torque"`` at mid-span (average of the two middle
segments' elastic torques for even N, the middle segment for odd N -- never an end segment,
whose torque sits at x = h/2, see wave-method.md section 10.5), ``"<element>.torque"`` for
springs, couplings, joints and gears (gear: mesh force times base_radius_from),
``"<gear>.contact"``, ``"<body>.angle"``, ``"<body>.speed"``, ``"<body>.acceleration"``.

Initial state: bodies at their initial_angle / initial_speed (fixed bodies at rest); the
interior nodes of a shaft are interpolated linearly between its end bodies (angle and speed),
i.e. a uniformly twisted shaft.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.integrate import solve_ivp

from solver.model import (
    ConstantTorque,
    Coupling,
    DragTorque,
    Driveline,
    EngineTorque,
    Gear,
    Joint,
    MotorTorque,
    Shaft,
    Spring,
    TableTorque,
)

__all__ = ["LumpedModel", "slider_crank_derivatives", "cardan_angle"]


# --------------------------------------------------------------------------------------
# element kinematics, written from the model docstrings


def slider_crank_derivatives(phi, r, lam):
    """dx/dphi and d2x/dphi2 of x(phi) = r cos phi + L sqrt(1 - lam^2 sin^2 phi), L = r/lam.

    Exact (no harmonic truncation). With S = sqrt(1 - lam^2 sin^2 phi) and L lam^2 = r lam:
        x'  = -r sin phi - r lam sin phi cos phi / S
        x'' = -r cos phi - r lam (cos 2phi / S + lam^2 sin^2 phi cos^2 phi / S^3)
    Valid for lam = 0 (pure harmonic motion).
    """
    s, c = np.sin(phi), np.cos(phi)
    S = np.sqrt(1.0 - (lam * s) ** 2)
    dx = -r * s - r * lam * s * c / S
    d2x = -r * c - r * lam * (np.cos(2.0 * phi) / S + lam**2 * (s * c) ** 2 / S**3)
    return dx, d2x


def cardan_angle(theta, bend):
    """Output angle phi(theta) of a Cardan joint, tan phi = tan theta / cos A, and dphi/dtheta.

    Continuous branch: phi = theta + atan2((1 - cA) sin cos, cA cos^2 + sin^2), the second
    argument being > 0 for A < pi/2, so phi - theta is a smooth periodic function.
    dphi/dtheta = cA / (sin^2 theta + cA^2 cos^2 theta) = cA / (1 - sin^2 A cos^2 theta).
    """
    cA = np.cos(bend)
    s, c = np.sin(theta), np.cos(theta)
    phi = theta + np.arctan2((1.0 - cA) * s * c, cA * c * c + s * s)
    dphi = cA / (s * s + (cA * c) ** 2)
    return phi, dphi


def _table(points, t, default=1.0):
    """Linear between points, constant outside (np.interp semantics); `default` if empty."""
    if not points:
        return np.full_like(np.asarray(t, dtype=float), default)
    ts = np.array([p[0] for p in points], dtype=float)
    vs = np.array([p[1] for p in points], dtype=float)
    return np.interp(t, ts, vs)


def _col(values):
    """A parameter list as a column (m, 1), broadcasting against node arrays (m, k)."""
    return np.asarray(values, dtype=float).reshape(-1, 1)


# --------------------------------------------------------------------------------------


@dataclass
class _LinearElement:
    name: str
    i: int
    j: int
    k: float
    c: float


@dataclass
class _ShaftRecord:
    name: str
    nodes: list[int]
    k_segment: float
    middle: list[int] = field(default_factory=list)  # segment indices whose torque is averaged


class LumpedModel:
    """Lumped-mass model of a driveline (see the module docstring).

    Args:
        driveline: the model (solver.model.Driveline).
        segments: segments per shaft; an int, or a dict shaft name -> int (default 8 for the
            shafts not named).
    """

    def __init__(self, driveline: Driveline, segments: int | dict[str, int] = 8):
        self.driveline = d = driveline
        nb = len(d.bodies)
        index = {b.name: i for i, b in enumerate(d.bodies)}
        self.body_index = index
        inertia = [b.inertia for b in d.bodies]
        damping = [b.damping for b in d.bodies]
        theta0 = [b.initial_angle for b in d.bodies]
        omega0 = [0.0 if b.fixed else b.initial_speed for b in d.bodies]
        fixed = [b.fixed for b in d.bodies]

        # ---- shafts: N segments, N - 1 interior nodes
        self.shafts: list[_ShaftRecord] = []
        self.segments_list: list[_LinearElement] = []  # all shaft segments
        self.end_dampers: list[tuple[int, int, float]] = []  # (body, neighbour, c)
        for s in d.shafts:
            n_seg = segments.get(s.name, 8) if isinstance(segments, dict) else int(segments)
            if n_seg < 1:
                raise ValueError("segments must be >= 1")
            a, b = index[s.from_], index[s.to]
            interior = list(range(len(inertia), len(inertia) + n_seg - 1))
            for q, node in enumerate(interior, start=1):
                frac = q / n_seg
                inertia.append(0.0)
                damping.append(0.0)
                theta0.append((1 - frac) * theta0[a] + frac * theta0[b])
                omega0.append((1 - frac) * omega0[a] + frac * omega0[b])
                fixed.append(False)
            nodes = [a, *interior, b]
            m_seg = s.shaft_inertia / n_seg
            k_seg = n_seg * s.stiffness
            rec = _ShaftRecord(s.name, nodes, k_seg)
            for q in range(n_seg):
                inertia[nodes[q]] += 0.5 * m_seg
                inertia[nodes[q + 1]] += 0.5 * m_seg
                # end damping: a torque -eta k_e (omega_body - omega_neighbour), k_e = N k,
                # on the END BODY ONLY (no reaction on the neighbour node): the lumped form
                # of T_body = T + eta dT/dt (wave-method.md section 6). A damper across the
                # end segment (acting on both nodes) would vanish as N grows: in series with
                # the rest of the shaft, its stiffness N k becomes rigid.
                if q == 0:
                    self.end_dampers.append((nodes[0], nodes[1], s.loss_factor * k_seg))
                if q == n_seg - 1:
                    self.end_dampers.append((nodes[-1], nodes[-2], s.loss_factor * k_seg))
                c = 0.0
                rec_index = len(self.segments_list)
                self.segments_list.append(
                    _LinearElement(f"{s.name}[{q}]", nodes[q], nodes[q + 1], k_seg, c)
                )
                if n_seg % 2 == 0 and q in (n_seg // 2 - 1, n_seg // 2):
                    rec.middle.append(rec_index)
                if n_seg % 2 == 1 and q == n_seg // 2:
                    rec.middle.append(rec_index)
            self.shafts.append(rec)

        n = len(inertia)
        self.n = n
        self.n_bodies = nb
        self.inertia = np.array(inertia)
        self.fixed = np.array(fixed, dtype=bool)
        self.theta0 = np.array(theta0)
        self.omega0 = np.array(omega0)
        nonlinear_nodes: set[int] = set()

        # ---- linear massless elements: springs and linear couplings
        self.linear_massless: list[_LinearElement] = []
        for e in d.springs:
            self.linear_massless.append(
                _LinearElement(e.name, index[e.from_], index[e.to], e.stiffness, e.damping)
            )
        nl_couplings = []
        for e in d.couplings:
            if e.characteristic == "linear":
                self.linear_massless.append(
                    _LinearElement(e.name, index[e.from_], index[e.to], e.stiffness, e.damping)
                )
            else:
                nl_couplings.append(e)

        # ---- assemble K and C (torque on the nodes = -K theta - C omega)
        rows, cols, kv, cv = [], [], [], []
        for e in [*self.segments_list, *self.linear_massless]:
            for (p, q, sgn) in ((e.i, e.i, 1.0), (e.j, e.j, 1.0), (e.i, e.j, -1.0), (e.j, e.i, -1.0)):
                rows.append(p)
                cols.append(q)
                kv.append(sgn * e.k)
                cv.append(sgn * e.c)
        rows += list(range(n))
        cols += list(range(n))
        kv += [0.0] * n
        cv += damping
        for body, neighbour, c in self.end_dampers:  # one-sided: row of the body only
            rows += [body, body]
            cols += [body, neighbour]
            kv += [0.0, 0.0]
            cv += [c, -c]
        K = sp.csr_matrix((kv, (rows, cols)), shape=(n, n))
        C = sp.csr_matrix((cv, (rows, cols)), shape=(n, n))
        if n <= 120:  # small systems: dense products are faster than sparse ones
            K, C = K.toarray(), C.toarray()
        self.K, self.C = K, C

        # ---- non-linear couplings
        self.cp_names = [e.name for e in nl_couplings]
        self.cp_i = np.array([index[e.from_] for e in nl_couplings], dtype=int)
        self.cp_j = np.array([index[e.to] for e in nl_couplings], dtype=int)
        self.cp_k = _col([e.stiffness for e in nl_couplings])
        self.cp_c = _col([e.damping for e in nl_couplings])
        self.cp_prog = _col([e.characteristic == "progressive" for e in nl_couplings])
        self.cp_ref = _col([e.reference_twist for e in nl_couplings])
        self.cp_tf = _col(
            [e.friction_torque if e.characteristic == "friction" else 0.0 for e in nl_couplings]
        )
        self.cp_vf = _col([e.friction_speed for e in nl_couplings])
        nonlinear_nodes.update(self.cp_i.tolist() + self.cp_j.tolist())

        # ---- gears
        g = list(d.gears)
        self.gear_names = [e.name for e in g]
        self.g_i = np.array([index[e.from_] for e in g], dtype=int)
        self.g_j = np.array([index[e.to] for e in g], dtype=int)
        self.g_ri = _col([e.base_radius_from for e in g])
        self.g_rj = _col([e.base_radius_to for e in g])
        self.g_k0 = _col([e.mesh_stiffness for e in g])
        self.g_eps = _col([e.stiffness_variation for e in g])
        self.g_z = _col([e.teeth_from for e in g])
        self.g_phase = _col([e.mesh_phase for e in g])
        self.g_half = _col([0.5 * e.backlash for e in g])
        self.g_has_backlash = _col([e.backlash > 0.0 for e in g]).astype(bool)
        self.g_c = _col([e.mesh_damping for e in g])
        nonlinear_nodes.update(self.g_i.tolist() + self.g_j.tolist())

        # ---- Cardan joints
        jt = list(d.joints)
        self.joint_names = [e.name for e in jt]
        self.j_i = np.array([index[e.from_] for e in jt], dtype=int)
        self.j_j = np.array([index[e.to] for e in jt], dtype=int)
        self.j_A = _col([e.bend_angle for e in jt])
        self.j_k = _col([e.stiffness for e in jt])
        self.j_c = _col([e.damping for e in jt])
        nonlinear_nodes.update(self.j_i.tolist() + self.j_j.tolist())

        # scatter matrices (n x m): element forces -> node torques, one product per family
        def scatter(i_idx, w_i, j_idx, w_j):
            S = np.zeros((n, len(i_idx)))
            for q, (i, j) in enumerate(zip(i_idx, j_idx)):
                S[i, q] += w_i[q]
                S[j, q] += w_j[q]
            return S

        ones = np.ones(len(nl_couplings))
        self.cp_scatter = scatter(self.cp_i, -ones, self.cp_j, ones)
        self.g_scatter = scatter(self.g_i, -self.g_ri[:, 0], self.g_j, self.g_rj[:, 0])
        nj = len(jt)
        self.j_scatter_from = scatter(self.j_i, np.ones(nj), self.j_j, np.zeros(nj))
        self.j_scatter_to = scatter(self.j_i, np.zeros(nj), self.j_j, np.ones(nj))

        # ---- crank bodies
        cr = [(i, b.crank) for i, b in enumerate(d.bodies) if b.crank is not None]
        self.cr_idx = np.array([i for i, _ in cr], dtype=int)
        self.cr_r = _col([c.radius for _, c in cr])
        self.cr_m = _col([c.reciprocating_mass for _, c in cr])
        self.cr_lam = _col([c.connecting_rod_ratio for _, c in cr])
        self.cr_phase = _col([c.phase for _, c in cr])
        nonlinear_nodes.update(self.cr_idx.tolist())

        # ---- external torques
        self.torques = []
        for tq in d.torques:
            i = index[tq.body]
            self.torques.append((i, tq))
            if not isinstance(tq, (ConstantTorque, TableTorque)):
                nonlinear_nodes.add(i)
        self.nonlinear_nodes = np.array(sorted(nonlinear_nodes), dtype=int)
        self.nfev = 0

    # ----------------------------------------------------------------------------------
    # the model

    def _node_inertia(self, th):
        """I(theta) and I'(theta), shape (n, k)."""
        I = np.repeat(self.inertia[:, None], th.shape[1], axis=1)
        dI = np.zeros_like(I)
        if self.cr_idx.size:
            phi = th[self.cr_idx] + self.cr_phase
            dx, d2x = slider_crank_derivatives(phi, self.cr_r, self.cr_lam)
            I[self.cr_idx] += self.cr_m * dx * dx
            dI[self.cr_idx] += 2.0 * self.cr_m * dx * d2x
        return I, dI

    def _external(self, t, th, om, tq):
        """Add the external torques to tq (n, k)."""
        for i, e in self.torques:
            w, a = om[i], th[i]
            if isinstance(e, ConstantTorque):
                val = np.full_like(w, e.torque)
            elif isinstance(e, TableTorque):
                val = _table(e.points, t) + 0.0 * w
            elif isinstance(e, DragTorque):
                val = -(e.constant * np.tanh(w / e.regularization_speed) + e.quadratic * w * np.abs(w))
            elif isinstance(e, MotorTorque):
                absw = np.abs(w)
                limit = np.where(absw > e.base_speed, e.base_speed / np.maximum(absw, 1e-300), 1.0)
                val = (
                    _table(e.profile, t)
                    * e.torque
                    * limit
                    * (1.0 + e.ripple * np.sin(2.0 * math.pi * e.ripple_frequency * t))
                )
            elif isinstance(e, EngineTorque):
                series = np.zeros_like(a)
                for q, amp in zip(e.orders, e.amplitudes):
                    series = series + amp * np.sin(q * (a - e.firing_angle))
                val = _table(e.profile, t) * e.mean_torque * (1.0 + series)
            else:  # pragma: no cover - a new kind must be added here
                raise TypeError(f"lumped reference does not know torque {type(e).__name__}")
            tq[i] += val

    def _evaluate(self, t, th, om, want_signals=False):
        """Node accelerations (n, k) and, if asked, the element signals."""
        sig: dict[str, np.ndarray] = {}
        tq = -(self.K @ th) - (self.C @ om)

        # non-linear couplings, d = theta_from - theta_to
        if self.cp_i.size:
            dl = th[self.cp_i] - th[self.cp_j]
            dv = om[self.cp_i] - om[self.cp_j]
            elastic = self.cp_k * dl * np.where(self.cp_prog, 1.0 + (dl / self.cp_ref) ** 2, 1.0)
            T = elastic + self.cp_c * dv + self.cp_tf * np.tanh(dv / self.cp_vf)
            tq += self.cp_scatter @ T  # -T on from, +T on to
            if want_signals:
                sig.update({f"{nm}.torque": T[q] for q, nm in enumerate(self.cp_names)})

        # gear meshes, delta = r_from theta_from - r_to theta_to
        if self.g_i.size:
            thi = th[self.g_i]
            dl = self.g_ri * thi - self.g_rj * th[self.g_j]
            dv = self.g_ri * om[self.g_i] - self.g_rj * om[self.g_j]
            k = self.g_k0 * (1.0 + self.g_eps * np.cos(self.g_z * thi + self.g_phase))
            # dead zone of total width backlash: penetration on the drive flank (delta > b/2)
            # or on the coast flank (delta < -b/2); the elastic force has the flank's sign
            elastic = k * (np.maximum(dl - self.g_half, 0.0) - np.maximum(-dl - self.g_half, 0.0))
            bound = np.abs(elastic)  # = k p, p the penetration (0 in the gap)
            F_bl = elastic + np.clip(self.g_c * dv, -bound, bound)
            F_lin = k * dl + self.g_c * dv  # backlash 0: linear spring-damper
            F = np.where(self.g_has_backlash, F_bl, F_lin)
            tq += self.g_scatter @ F  # -r_from F on from, +r_to F on to
            if want_signals:
                contact = np.where(
                    self.g_has_backlash,
                    np.sign(elastic),
                    np.sign(F_lin),
                )
                for q, nm in enumerate(self.gear_names):
                    sig[f"{nm}.torque"] = F[q] * self.g_ri[q, 0]
                    sig[f"{nm}.contact"] = contact[q]

        # Cardan joints: T = k (phi - theta_to) + c (phi' omega_from - omega_to)
        if self.j_i.size:
            phi, dphi = cardan_angle(th[self.j_i], self.j_A)
            T = self.j_k * (phi - th[self.j_j]) + self.j_c * (dphi * om[self.j_i] - om[self.j_j])
            tq += self.j_scatter_from @ (-dphi * T) + self.j_scatter_to @ T
            if want_signals:
                sig.update({f"{nm}.torque": T[q] for q, nm in enumerate(self.joint_names)})

        self._external(t, th, om, tq)

        I, dI = self._node_inertia(th)
        acc = (tq - 0.5 * dI * om * om) / I
        acc[self.fixed] = 0.0

        if want_signals:
            for e in self.linear_massless:
                sig[f"{e.name}.torque"] = e.k * (th[e.i] - th[e.j]) + e.c * (om[e.i] - om[e.j])
            for s in self.shafts:
                parts = [
                    s.k_segment * (th[self.segments_list[q].i] - th[self.segments_list[q].j])
                    for q in s.middle
                ]
                sig[f"{s.name}.torque"] = sum(parts) / len(parts)
            for b, i in self.body_index.items():
                sig[f"{b}.angle"] = th[i]
                sig[f"{b}.speed"] = om[i]
                sig[f"{b}.acceleration"] = acc[i]
        return acc, sig

    # ----------------------------------------------------------------------------------
    # integration

    def rhs(self, t, y):
        """d/dt [theta, omega] for solve_ivp."""
        self.nfev += 1
        n = self.n
        th = y[:n, None]
        om = y[n:, None]
        acc, _ = self._evaluate(t, th, om)
        return np.concatenate([om[:, 0], acc[:, 0]])

    def jac(self, t, y):
        """Jacobian: exact for the linear part, finite differences for the non-linear nodes."""
        n = self.n
        I, _ = self._node_inertia(y[:n, None])
        inv = np.where(self.fixed, 0.0, 1.0 / I[:, 0])
        K = self.K.toarray() if sp.issparse(self.K) else self.K
        C = self.C.toarray() if sp.issparse(self.C) else self.C
        J = np.zeros((2 * n, 2 * n))
        J[:n, n:] = np.eye(n)
        J[n:, :n] = -inv[:, None] * K
        J[n:, n:] = -inv[:, None] * C
        if self.nonlinear_nodes.size:
            f0 = self.rhs(t, y)
            for col in np.concatenate([self.nonlinear_nodes, self.nonlinear_nodes + n]):
                h = 1e-7 * max(1.0, abs(y[col]))
                if col < n:  # angles: scale by the smallest length scale that matters
                    h = 1e-9 * max(1.0, abs(y[col]))
                yp = y.copy()
                yp[col] += h
                J[:, col] = (self.rhs(t, yp) - f0) / h
        return J

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.theta0, self.omega0])

    def simulate(self, t_eval, method="LSODA", rtol=1e-9, atol=None, max_step=np.inf, **kw):
        """Integrate over [0, t_eval[-1]] and return {signal name: array over t_eval}.

        Args:
            t_eval: output times (increasing, starting at >= 0).
            method: a solve_ivp method; implicit ones (LSODA, BDF, Radau) get the Jacobian.
            rtol, atol: tolerances (atol default: 1e-12 on angles, 1e-10 on speeds).
            max_step: passed to solve_ivp (use it so that short torque events are not
                stepped over).
        """
        t_eval = np.asarray(t_eval, dtype=float)
        n = self.n
        if atol is None:
            atol = np.concatenate([np.full(n, 1e-12), np.full(n, 1e-10)])
        options = dict(method=method, rtol=rtol, atol=atol, t_eval=t_eval, max_step=max_step)
        if method in ("LSODA", "BDF", "Radau"):
            options["jac"] = self.jac
        options.update(kw)
        sol = solve_ivp(self.rhs, (0.0, float(t_eval[-1])), self.initial_state(), **options)
        if not sol.success:
            raise RuntimeError(f"lumped reference failed: {sol.message}")
        self.solution = sol
        th, om = sol.y[:n], sol.y[n:]
        _, sig = self._evaluate(sol.t, th, om, want_signals=True)
        sig["t"] = sol.t
        return {k: np.asarray(v, dtype=float).copy() for k, v in sig.items()}

    # ----------------------------------------------------------------------------------
    # linear analysis (for the frequency self-checks)

    def frequencies(self) -> np.ndarray:
        """Undamped natural frequencies [Hz] of the linear part (rigid-body modes dropped).

        Only meaningful for drivelines whose massless elements are all linear (springs,
        linear couplings) and without cranks; raises otherwise.
        """
        if self.cp_i.size or self.g_i.size or self.j_i.size or self.cr_idx.size:
            raise ValueError("frequencies(): the driveline has non-linear elements")
        free = ~self.fixed
        K = self.K.toarray() if sp.issparse(self.K) else self.K
        K = K[np.ix_(free, free)]
        m = self.inertia[free]
        # symmetric form M^-1/2 K M^-1/2
        s = 1.0 / np.sqrt(m)
        lam = np.linalg.eigvalsh(s[:, None] * K * s[None, :])
        scale = max(abs(lam).max(), 1.0)
        lam = lam[lam > 1e-9 * scale]
        return np.sqrt(lam) / (2.0 * math.pi)
