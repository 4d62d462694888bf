"""Exact natural frequencies, mode shapes and modal damping of the linearised hybrid model.

Method (see docs/modal.md):

* **Linearisation.** Bodies keep their inertia; a crank body uses its exact mean inertia
  ``I0 + mean over a revolution of m (dx/dphi)^2``. Springs and couplings act with their
  linear stiffness ``k`` (a progressive coupling at zero twist; a friction coupling without
  its dry friction). Gear meshes act with their mean mesh stiffness on the line of action,
  backlash closed: ``delta = r_from theta_from - r_to theta_to``. A Cardan joint is taken at
  its mean speed ratio, which is exactly 1 over a revolution (``mean dphi/dtheta = 1``), so it
  is a torsional spring ``k`` between its two bodies. Fixed bodies are removed (clamped).
  External torques (motor, drag, engine) are ignored.
* **Shafts are exact.** Each shaft enters through its dynamic stiffness matrix (end torques
  from end angles at frequency Omega, g = Omega l / a)::

      D = (G J / l) g / sin g [[cos g, -1], [-1, cos g]]

  so the system matrix ``D(Omega) = K - Omega^2 M + sum_shafts D_s(Omega)`` is exact for the
  continuous model; no shaft discretisation.
* **Roots without misses: Wittrick-Williams.** The number of natural frequencies below Omega
  is ``J(Omega) = J0(Omega) + s(D(Omega))``: J0 counts the clamped-clamped modes of each
  shaft below Omega (``n pi < Omega tau``), s the negative eigenvalues of the symmetric
  D(Omega) (Sylvester inertia, computed on a diagonally scaled congruent matrix). Bisection
  on J isolates every root, repeated or close ones included (a jump of J by 2 within a
  relative width of 1e-13 is reported as a double root). An isolated root is then polished
  with Brent's method on the eigenvalue of D that changes sign, between the shafts' poles,
  to a relative 1e-14.
* **Mode shapes** are the null space (SVD) of D at the root; along a shaft
  ``theta(x) = [theta_L sin(g (1 - x/l)) + theta_R sin(g x/l)] / sin g``. Repeated roots get
  mass-orthogonal shapes. Each shape is normalised to max |angle| = 1 over bodies and shafts
  (largest entry positive).
* **Modal damping: first-order perturbation (energy method).** With the undamped mode,
  ``zeta = (energy dissipated per cycle) / (4 pi U)``, U the modal strain energy. Viscous
  dampers c on a relative motion delta (body-to-ground ``damping``, spring/coupling/joint
  ``damping``, gear ``mesh_damping``) give ``Omega c delta^2 / (4 U)``; the shaft end damping
  ``T_body = T + eta dT/dt`` (paper's c l, wave-method.md §6) gives, exactly for the
  continuous shaft mode, ``eta Omega (U_s - K_s) / (2 U)`` with U_s, K_s the shaft's strain
  and kinetic energy (quasi-statically ``eta Omega / 2`` times the shaft's strain share).
  Valid for light damping (zeta << 1); modal coupling through damping is ignored; gear meshes
  are damped as if always in contact.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import DrivelineError
from .model import Coupling, Driveline, Gear, Joint, Spring

__all__ = ["Modes", "ModeShape", "modes", "crank_mean_inertia", "speed_ratios", "add_cli_command"]

_REL_TOL = 1e-14  # root polishing tolerance (relative)
_MULTIPLE_WIDTH = 1e-13  # a count jump of >= 2 inside this relative width: repeated root
_POLE_OFFSET = 1e-12  # relative offset at which the count is probed beside a shaft pole


# --------------------------------------------------------------------------------------
# linearised model


def crank_mean_inertia(body) -> float:
    """Mean inertia [kg m^2] of a body over one revolution: I0 + mean of m (dx/dphi)^2.

    For a slider crank x = r cos phi + L sqrt(1 - lambda^2 sin^2 phi), so
    dx/dphi = -r sin phi (1 + lambda cos phi / sqrt(1 - lambda^2 sin^2 phi)); the mean over
    phi is evaluated by the trapezoidal rule on 512 points (spectrally exact for this smooth
    periodic integrand); it is close to m r^2 (1/2 + lambda^2/8).
    """
    c = body.crank
    if c is None:
        return float(body.inertia)
    phi = np.linspace(0.0, 2.0 * np.pi, 512, endpoint=False)
    lam = c.connecting_rod_ratio
    s, co = np.sin(phi), np.cos(phi)
    dx = -c.radius * s * (1.0 + lam * co / np.sqrt(1.0 - lam * lam * s * s))
    return float(body.inertia + c.reciprocating_mass * np.mean(dx * dx))


@dataclass
class _Massless:
    name: str
    kind: str
    ia: int  # dof index or -1 (fixed)
    ib: int
    ga: float  # delta = ga theta_a - gb theta_b
    gb: float
    k: float
    c: float


@dataclass
class _ShaftTerm:
    name: str
    il: int
    ir: int
    k: float
    tau: float
    eta: float
    inertia: float
    length: float


class _Linear:
    """The linearised driveline assembled on the free (non-fixed) bodies."""

    def __init__(self, d: Driveline) -> None:
        self.d = d
        self.names = [b.name for b in d.bodies]
        idx = {b.name: i for i, b in enumerate(d.bodies)}
        self.dof = np.full(len(d.bodies), -1, dtype=int)
        n = 0
        for i, b in enumerate(d.bodies):
            if not b.fixed:
                self.dof[i] = n
                n += 1
        self.n = n
        self.inertia = np.zeros(n)
        self.body_damping = np.zeros(n)
        for i, b in enumerate(d.bodies):
            if self.dof[i] >= 0:
                self.inertia[self.dof[i]] = crank_mean_inertia(b)
                self.body_damping[self.dof[i]] = b.damping

        def dof_of(name: str, element: str) -> int:
            if name not in idx:
                raise DrivelineError(f"refers to unknown body {name!r}", element=element)
            return int(self.dof[idx[name]])

        self.massless: list[_Massless] = []
        for e in d.massless():
            el = f"{e.KIND} '{e.name}'"
            ia, ib = dof_of(e.from_, el), dof_of(e.to, el)
            if isinstance(e, Gear):
                m = _Massless(e.name, "gear", ia, ib, e.base_radius_from, e.base_radius_to,
                              e.mesh_stiffness, e.mesh_damping)
            elif isinstance(e, (Spring, Coupling, Joint)):
                m = _Massless(e.name, type(e).__name__.lower(), ia, ib, 1.0, 1.0,
                              e.stiffness, e.damping)
            else:  # pragma: no cover - model has no other kinds
                raise DrivelineError(f"unsupported element kind {type(e).__name__}", element=el)
            self.massless.append(m)
        self.shafts: list[_ShaftTerm] = []
        for s in d.shafts:
            el = f"shafts '{s.name}'"
            self.shafts.append(_ShaftTerm(s.name, dof_of(s.from_, el), dof_of(s.to, el),
                                          s.stiffness, s.transit_time, s.loss_factor,
                                          s.shaft_inertia, s.length))

        # static stiffness of the massless elements and damping matrix
        K = np.zeros((n, n))
        C = np.diag(self.body_damping.copy())
        for m in self.massless:
            v = self._vec(m)
            K += m.k * np.outer(v, v)
            C += m.c * np.outer(v, v)
        self.K = K
        self.C = C
        self.tau = np.array([s.tau for s in self.shafts])
        self.ks = np.array([s.k for s in self.shafts])
        il = np.array([s.il for s in self.shafts], dtype=int)
        ir = np.array([s.ir for s in self.shafts], dtype=int)
        # flat scatter targets for the shaft terms: (diag-left, diag-right, off, off)
        nn = max(n, 1)
        self._sh_diag_l = np.where(il >= 0)[0]
        self._sh_diag_r = np.where(ir >= 0)[0]
        both = np.where((il >= 0) & (ir >= 0))[0]
        self._sh_off = both
        self._flat_l = il[self._sh_diag_l] * (nn + 1)
        self._flat_r = ir[self._sh_diag_r] * (nn + 1)
        self._flat_lr = il[both] * nn + ir[both]
        self._flat_rl = ir[both] * nn + il[both]
        # static diagonal used for scaling (shaft k included)
        K0 = K.copy()
        for s in self.shafts:
            if s.il >= 0:
                K0[s.il, s.il] += s.k
            if s.ir >= 0:
                K0[s.ir, s.ir] += s.k
        self.K0diag = np.diag(K0).copy()

    def _vec(self, m: _Massless) -> np.ndarray:
        v = np.zeros(self.n)
        if m.ia >= 0:
            v[m.ia] += m.ga
        if m.ib >= 0:
            v[m.ib] -= m.gb
        return v

    # -- dynamic stiffness ---------------------------------------------------------------
    def shaft_coefficients(self, omega: float) -> tuple[np.ndarray, np.ndarray]:
        """(k g cos g / sin g, k g / sin g) of every shaft, with the static limits at g = 0."""
        g = omega * self.tau
        small = np.abs(g) < 1e-6
        gs = np.where(small, 1.0, g)
        sg = np.sin(gs)
        ratio = np.where(small, 1.0 + g * g / 6.0, gs / sg)
        diag = self.ks * np.where(small, 1.0 - g * g / 3.0, gs * np.cos(gs) / sg)
        off = self.ks * ratio
        return diag, off

    def D(self, omega: float) -> np.ndarray:
        n = self.n
        A = self.K - (omega * omega) * np.diag(self.inertia)
        if len(self.shafts):
            diag, off = self.shaft_coefficients(omega)
            flat = A.reshape(-1)
            np.add.at(flat, self._flat_l, diag[self._sh_diag_l])
            np.add.at(flat, self._flat_r, diag[self._sh_diag_r])
            np.subtract.at(flat, self._flat_lr, off[self._sh_off])
            np.subtract.at(flat, self._flat_rl, off[self._sh_off])
        return A

    def scaled(self, omega: float) -> tuple[np.ndarray, np.ndarray]:
        """(S D S, S): a congruent, diagonally scaled D (same inertia, O(1) entries)."""
        A = self.D(omega)
        w = np.abs(np.diag(A)) + self.K0diag + omega * omega * self.inertia
        w = np.where(w > 0, w, 1.0)
        S = 1.0 / np.sqrt(w)
        return A * S[:, None] * S[None, :], S

    def J0(self, omega: float) -> int:
        """Clamped-clamped shaft modes strictly below omega."""
        if not len(self.shafts):
            return 0
        x = omega * self.tau / math.pi
        return int(np.sum(np.maximum(np.ceil(x) - 1.0, 0.0)))

    def negatives(self, omega: float) -> int:
        if self.n == 0:
            return 0
        A, _ = self.scaled(omega)
        return int(np.sum(np.linalg.eigvalsh(A) < 0.0))

    def count(self, omega: float) -> int:
        """Wittrick-Williams: natural frequencies (rigid-body modes included) below omega."""
        return self.J0(omega) + self.negatives(omega)

    def poles_in(self, lo: float, hi: float) -> list[float]:
        out = []
        for tau in self.tau:
            n0 = math.floor(lo * tau / math.pi) + 1
            while n0 * math.pi / tau < hi:
                p = n0 * math.pi / tau
                if p > lo:
                    out.append(p)
                n0 += 1
        return sorted(out)


# --------------------------------------------------------------------------------------
# rigid-body motion and speed ratios


def _rigid_components(d: Driveline) -> tuple[list[dict[int, float]], list[set[int]]]:
    """Free rigid-body motions: list of {body index: angle ratio}, and the locked components.

    Bodies joined by any element with nonzero stiffness turn together at fixed ratios
    (shafts, springs, couplings, joints: 1; gears: r_from theta_from = r_to theta_to).
    A component containing a fixed body, or whose loops have inconsistent ratios, has no
    rigid-body motion.
    """
    idx = {b.name: i for i, b in enumerate(d.bodies)}
    nb = len(d.bodies)
    adj: list[list[tuple[int, float]]] = [[] for _ in range(nb)]  # (neighbour, ratio nb/this)
    for e in d.edges():
        a, b = idx.get(e.from_), idx.get(e.to)
        if a is None or b is None:
            continue
        if isinstance(e, Gear):
            ratio = e.base_radius_from / e.base_radius_to  # theta_to / theta_from
        else:
            if isinstance(e, (Spring, Coupling)) and e.stiffness == 0.0:
                continue
            ratio = 1.0
        adj[a].append((b, ratio))
        adj[b].append((a, 1.0 / ratio))
    seen = [False] * nb
    free: list[dict[int, float]] = []
    locked: list[set[int]] = []
    for start in range(nb):
        if seen[start]:
            continue
        comp = {start: 1.0}
        seen[start] = True
        stack = [start]
        consistent = True
        while stack:
            i = stack.pop()
            for j, r in adj[i]:
                val = comp[i] * r
                if j in comp:
                    if abs(comp[j] - val) > 1e-9 * max(abs(val), abs(comp[j])):
                        consistent = False
                else:
                    comp[j] = val
                    seen[j] = True
                    stack.append(j)
        if consistent and not any(d.bodies[i].fixed for i in comp):
            free.append(comp)
        else:
            locked.append(set(comp))
    return free, locked


def speed_ratios(d: Driveline, body: str) -> dict[str, float]:
    """Speed of every body rigidly geared to `body`, per unit speed of `body`.

    Follows the gear radii along the graph (equivalent-rotation convention, all positive).
    Bodies not connected to `body` are absent.

    Raises:
        DrivelineError: `body` is unknown or cannot turn (fixed, or locked by its loops).
    """
    i0 = d.body_index(body)
    free, _ = _rigid_components(d)
    for comp in free:
        if i0 in comp:
            ref = comp[i0]
            return {d.bodies[i].name: r / ref for i, r in comp.items()}
    raise DrivelineError(
        f"body {body!r} cannot turn freely (it is fixed, or clamped or locked through its "
        "connections), so speed ratios relative to it are undefined"
    )


# --------------------------------------------------------------------------------------
# results


@dataclass(frozen=True)
class ModeShape:
    """One mode shape, normalised to max |angle| = 1 (bodies and shafts), largest positive.

    Attributes:
        frequency: natural frequency [Hz] (0 for a rigid-body mode).
        bodies: angle of every body, by body index (fixed bodies 0).
        body_names: names in the same order.
    """

    frequency: float
    bodies: np.ndarray
    body_names: tuple[str, ...]
    _shafts: dict[str, tuple[float, float, float, float, float]] = field(repr=False)
    # name -> (theta_L, theta_R, g, pole amplitude, length)

    def body(self, name: str) -> float:
        """Angle of body `name`."""
        try:
            return float(self.bodies[self.body_names.index(name)])
        except ValueError:
            raise DrivelineError(f"no body named {name!r}") from None

    def body_angles(self) -> dict[str, float]:
        """{body name: angle}."""
        return {n: float(a) for n, a in zip(self.body_names, self.bodies)}

    def shaft(self, name: str, n: int = 33) -> tuple[np.ndarray, np.ndarray]:
        """(x [m] from the from_ end, angle) at n points along shaft `name`."""
        if name not in self._shafts:
            raise DrivelineError(f"no shaft named {name!r}; shafts: {', '.join(self._shafts)}")
        length = self._shafts[name][4]
        x = np.linspace(0.0, length, n)
        return x, self.shaft_angle(name, x / length)

    def shaft_angle(self, name: str, xi: np.ndarray | float) -> np.ndarray:
        """Angle at relative positions xi = x / l (0..1) of shaft `name`."""
        tl, tr, g, amp, _ = self._shafts[name]
        xi = np.asarray(xi, dtype=float)
        return _shaft_profile(tl, tr, g, amp, xi)


def _shaft_profile(tl: float, tr: float, g: float, amp: float, xi: np.ndarray) -> np.ndarray:
    if amp != 0.0:  # root on this shaft's clamped-clamped pole: ends at rest
        return amp * np.sin(g * xi)
    if abs(g) < 1e-6:
        return tl * (1.0 - xi) + tr * xi
    return (tl * np.sin(g * (1.0 - xi)) + tr * np.sin(g * xi)) / math.sin(g)


def _interior_peak(tl: float, tr: float, g: float, amp: float) -> float:
    """Signed value of largest magnitude of the shaft profile on 0 <= x/l <= 1 (exact).

    theta(xi) = P cos(g xi) + Q sin(g xi) = R cos(g xi - phi), P = tl,
    Q = (tr - tl cos g) / sin g: the peak is +-R where g xi = phi + n pi lies inside [0, g].
    """
    if amp != 0.0:
        return amp if g >= math.pi / 2 else amp * math.sin(g)
    best = tl if abs(tl) >= abs(tr) else tr
    if abs(g) < 1e-6:
        return best
    P, Q = tl, (tr - tl * math.cos(g)) / math.sin(g)
    R, phi = math.hypot(P, Q), math.atan2(Q, P)
    n = math.ceil(-phi / math.pi)  # smallest n with phi + n pi >= 0
    if phi + n * math.pi <= g:
        return R * (1.0 if n % 2 == 0 else -1.0)
    return best


def _shaft_energy_forms(g: float) -> tuple[float, float, float, float]:
    """Dimensionless strain (C, E) and mass (A, B) integrals of the exact shaft shape.

    U = 1/2 k g^2/sin^2 g (C tl^2 + C tr^2 - 2 E tl tr)
    T/Omega^2 = 1/2 I_s / sin^2 g (A tl^2 + A tr^2 + 2 B tl tr)
    """
    if abs(g) < 1e-4:  # series (linear shape): U = 1/2 k (tl - tr)^2, T = I_s/6 (tl^2+tl tr+tr^2)
        return (1.0, 1.0, 1.0 / 3.0, 1.0 / 6.0)  # flagged by caller
    s2 = math.sin(2 * g)
    A = 0.5 - s2 / (4 * g)
    B = (math.sin(g) - g * math.cos(g)) / (2 * g)
    C = 0.5 + s2 / (4 * g)
    E = (g * math.cos(g) + math.sin(g)) / (2 * g)
    return C, E, A, B


def _shaft_energies(k: float, inertia: float, tl: float, tr: float, g: float, amp: float,
                    omega: float) -> tuple[float, float]:
    """(max strain energy, max kinetic energy) of a shaft in a mode."""
    if amp != 0.0:
        return 0.25 * k * g * g * amp * amp, 0.25 * omega * omega * inertia * amp * amp
    if abs(g) < 1e-4:
        return 0.5 * k * (tl - tr) ** 2, 0.5 * omega**2 * inertia * (tl * tl + tl * tr + tr * tr) / 3.0
    C, E, A, B = _shaft_energy_forms(g)
    s = math.sin(g)
    u = 0.5 * k * g * g / (s * s) * (C * tl * tl + C * tr * tr - 2 * E * tl * tr)
    t = 0.5 * omega * omega * inertia / (s * s) * (A * tl * tl + A * tr * tr + 2 * B * tl * tr)
    return u, t


@dataclass(frozen=True)
class Modes:
    """Natural frequencies and mode shapes of the linearised hybrid model.

    Attributes:
        frequencies: natural frequencies [Hz], ascending, rigid-body modes excluded.
        shapes: a :class:`ModeShape` per frequency.
        damping_ratios: modal damping estimate per mode (first-order perturbation, see the
            module docstring).
        energy_shares: per mode, {element name: share of the modal strain energy}, largest
            first (shafts, springs, couplings, gears, joints).
        kinetic_shares: per mode, {body or shaft name: share of the modal kinetic energy}.
        rigid_body_modes: number of rigid-body (0 Hz) modes.
        rigid_shapes: their shapes (angle ratios of the bodies that turn together).
    """

    frequencies: np.ndarray
    shapes: tuple[ModeShape, ...]
    damping_ratios: np.ndarray
    energy_shares: tuple[dict[str, float], ...]
    kinetic_shares: tuple[dict[str, float], ...]
    rigid_body_modes: int
    rigid_shapes: tuple[ModeShape, ...]
    driveline_name: str = ""

    def __len__(self) -> int:
        return len(self.frequencies)

    @property
    def angular_frequencies(self) -> np.ndarray:
        """Natural frequencies [rad/s]."""
        return 2.0 * np.pi * self.frequencies

    def dominant(self, mode: int) -> tuple[str, float]:
        """(element with the largest strain-energy share, share) of mode `mode` (0-based)."""
        shares = self.energy_shares[mode]
        if not shares:
            return ("", 0.0)
        name = next(iter(shares))
        return name, shares[name]

    def hint(self, mode: int) -> str:
        """Text like 'journal7 (strain 63 %)'."""
        name, share = self.dominant(mode)
        return f"{name} (strain {100 * share:.0f} %)" if name else ""

    def table(self) -> str:
        """A text table: mode, frequency [Hz], damping ratio, largest strain-energy share."""
        lines = [f"{'mode':>4}  {'frequency [Hz]':>14}  {'damping ratio':>13}  largest strain energy"]
        for i, f in enumerate(self.frequencies):
            lines.append(
                f"{i + 1:>4}  {f:>14.4f}  {self.damping_ratios[i]:>13.5f}  {self.hint(i)}"
            )
        if self.rigid_body_modes:
            lines.append(f"(+ {self.rigid_body_modes} rigid-body mode"
                         f"{'s' if self.rigid_body_modes > 1 else ''} at 0 Hz)")
        return "\n".join(lines)


# --------------------------------------------------------------------------------------
# root finding


def _brent(f, a: float, b: float, fa: float, fb: float, rtol: float, maxiter: int = 200) -> float:
    """Brent's method on a bracket [a, b] with f(a) f(b) <= 0."""
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    c, fc = a, fa
    d = e = b - a
    for _ in range(maxiter):
        if fb * fc > 0:
            c, fc = a, fa
            d = e = b - a
        if abs(fc) < abs(fb):
            a, b, c = b, c, b
            fa, fb, fc = fb, fc, fb
        tol = 2.0 * 2.2e-16 * abs(b) + 0.5 * rtol * abs(b)
        m = 0.5 * (c - b)
        if abs(m) <= tol or fb == 0.0:
            return b
        if abs(e) >= tol and abs(fa) > abs(fb):
            s = fb / fa
            if a == c:
                p, q = 2.0 * m * s, 1.0 - s
            else:
                q, r = fa / fc, fb / fc
                p = s * (2.0 * m * q * (q - r) - (b - a) * (r - 1.0))
                q = (q - 1.0) * (r - 1.0) * (s - 1.0)
            if p > 0:
                q = -q
            else:
                p = -p
            if 2.0 * p < min(3.0 * m * q - abs(tol * q), abs(e * q)):
                e, d = d, p / q
            else:
                d = e = m
        else:
            d = e = m
        a, fa = b, fb
        b += d if abs(d) > tol else math.copysign(tol, m)
        fb = f(b)
    return b


class _RootFinder:
    def __init__(self, lin: _Linear) -> None:
        self.lin = lin
        self.evals = 0
        self.pole_roots: set[float] = set()

    def count(self, omega: float) -> int:
        self.evals += 1
        return self.lin.count(omega)

    def _eig(self, omega: float, s: int) -> float:
        self.evals += 1
        A, _ = self.lin.scaled(omega)
        return float(np.linalg.eigvalsh(A)[s])

    def refine(self, lo: float, hi: float, jlo: int) -> float:
        """The single root in (lo, hi], J(lo) = jlo, J(hi) = jlo + 1."""
        lin = self.lin
        while True:
            poles = lin.poles_in(lo, hi)
            if not poles:
                break
            p = poles[0]
            below = p * (1.0 - _POLE_OFFSET)
            if below > lo and self.count(below) > jlo:
                hi = below
                continue
            above = p * (1.0 + _POLE_OFFSET)
            if above >= hi or self.count(above) > jlo:
                self.pole_roots.add(p)
                return p  # root on the pole (a shaft mode whose ends are at rest)
            lo = above
        s = jlo - lin.J0(lo)  # eigenvalue index that turns negative in (lo, hi]
        fa = self._eig(lo, s) if lo > 0 else 1.0
        fb = self._eig(hi, s)
        if fa < 0 or fb > 0:  # numerical trouble: fall back to bisection on the count
            for _ in range(200):
                if hi - lo <= _REL_TOL * hi:
                    break
                mid = 0.5 * (lo + hi)
                if self.count(mid) > jlo:
                    hi = mid
                else:
                    lo = mid
            return 0.5 * (lo + hi)
        return _brent(lambda w: self._eig(w, s), lo, hi, fa, fb, _REL_TOL)

    def roots(self, lo: float, jlo: int, hi: float, jhi: int, wanted: int) -> list[float]:
        """Ascending roots with count index jlo+1 .. min(jhi, wanted) in (lo, hi]."""
        out: list[float] = []
        stack = [(lo, jlo, hi, jhi)]
        while stack:
            a, ja, b, jb = stack.pop()
            if jb == ja or ja >= wanted:
                continue
            if jb - ja == 1:
                out.append(self.refine(a, b, ja))
                continue
            if b - a <= _MULTIPLE_WIDTH * b:
                out.extend([0.5 * (a + b)] * (min(jb, wanted) - ja))
                continue
            m = 0.5 * (a + b)
            jm = self.count(m)
            stack.append((m, jm, b, jb))  # processed after the left half
            stack.append((a, ja, m, jm))
        out.sort()
        return out[: max(wanted - jlo, 0)]


# --------------------------------------------------------------------------------------
# main entry


def modes(driveline: Driveline, count: int = 10, *, max_frequency: float | None = None) -> Modes:
    """Natural frequencies, mode shapes and damping estimates of the linearised driveline.

    Args:
        driveline: the model.
        count: number of elastic (non-zero) modes wanted, lowest first.
        max_frequency: if given [Hz], return every mode below it instead (count ignored).

    Returns:
        :class:`Modes`. A lumped model (no shafts) has finitely many modes: fewer than
        `count` may be returned.

    Raises:
        DrivelineError: nothing can vibrate (no free body), or bad arguments.
    """
    if max_frequency is None and (not isinstance(count, (int, np.integer)) or count < 0):
        raise DrivelineError(f"modes: count = {count!r}: must be an integer >= 0")
    if max_frequency is not None and not (max_frequency > 0 and math.isfinite(max_frequency)):
        raise DrivelineError(f"modes: max_frequency = {max_frequency!r}: must be > 0 [Hz]")
    lin = _Linear(driveline)
    free, _ = _rigid_components(driveline)
    rigid = len(free)
    finder = _RootFinder(lin)
    finite_total = lin.n if not lin.shafts else None  # lumped: n natural frequencies in all

    if max_frequency is not None:
        hi = 2.0 * math.pi * max_frequency
        jhi = finder.count(hi)
        wanted = jhi
    else:
        wanted = rigid + int(count)
        if finite_total is not None:
            wanted = min(wanted, finite_total)
        hi = 2.0 * math.pi * 1.0
        jhi = finder.count(hi)
        it = 0
        while jhi < wanted:
            hi *= 2.0
            jhi = finder.count(hi)
            it += 1
            if it > 200:
                raise DrivelineError("modes: could not bracket the requested natural frequencies")
    roots = finder.roots(0.0, rigid, hi, jhi, wanted) if wanted > rigid else []
    omegas = np.array(roots, dtype=float)

    shapes, shares, kshares, zetas = _shapes(lin, omegas, finder.pole_roots)
    rigid_shapes = tuple(_rigid_shape(driveline, comp) for comp in free)
    return Modes(
        frequencies=omegas / (2.0 * math.pi),
        shapes=tuple(shapes),
        damping_ratios=np.array(zetas, dtype=float),
        energy_shares=tuple(shares),
        kinetic_shares=tuple(kshares),
        rigid_body_modes=rigid,
        rigid_shapes=rigid_shapes,
        driveline_name=driveline.name,
    )


def _rigid_shape(d: Driveline, comp: dict[int, float]) -> ModeShape:
    ang = np.zeros(len(d.bodies))
    for i, r in comp.items():
        ang[i] = r
    scale = np.max(np.abs(ang))
    ang /= scale
    names = tuple(b.name for b in d.bodies)
    sh = {}
    for s in d.shafts:
        il, ir = names.index(s.from_), names.index(s.to)
        sh[s.name] = (float(ang[il]), float(ang[ir]), 0.0, 0.0, s.length)
    return ModeShape(0.0, ang, names, sh)


def _groups(omegas: np.ndarray) -> list[list[int]]:
    groups: list[list[int]] = []
    for i, w in enumerate(omegas):
        if groups and abs(w - omegas[groups[-1][-1]]) <= 1e-9 * w:
            groups[-1].append(i)
        else:
            groups.append([i])
    return groups


def _shapes(lin: _Linear, omegas: np.ndarray, pole_roots: set[float]):
    d = lin.d
    names = tuple(lin.names)
    shapes: list[ModeShape | None] = [None] * len(omegas)
    shares: list[dict[str, float]] = [{}] * len(omegas)
    kshares: list[dict[str, float]] = [{}] * len(omegas)
    zetas = [0.0] * len(omegas)
    for grp in _groups(omegas):
        w = float(np.mean(omegas[grp]))
        m = len(grp)
        vecs: list[tuple[np.ndarray, dict[int, float]]] = []  # (dof vector, pole amplitudes)
        on_pole = [i for i, s in enumerate(lin.shafts)
                   if any(abs(p - w) <= 1e-9 * w for p in pole_roots)
                   and abs(math.sin(w * s.tau)) < 1e-6]
        if on_pole:
            # shafts on their clamped-clamped pole: body angles at rest, one mode per shaft
            for i in on_pole[:m]:
                vecs.append((np.zeros(lin.n), {i: 1.0}))
        if len(vecs) < m and lin.n:
            A, S = lin.scaled(w)
            _, sv, vt = np.linalg.svd(A)
            for j in range(m - len(vecs)):
                v = vt[-1 - j] * S
                vecs.append((v, {}))
        # mass-orthogonalise repeated shapes (Gram-Schmidt in the modal-mass inner product)
        ortho: list[tuple[np.ndarray, dict[int, float]]] = []
        for v, amps in vecs:
            for u, uamps in ortho:
                if amps or uamps:
                    continue
                c = _mass_product(lin, w, v, u) / _mass_product(lin, w, u, u)
                v = v - c * u
            ortho.append((v, amps))
        for gi, (v, amps) in zip(grp, ortho):
            shapes[gi], shares[gi], kshares[gi], zetas[gi] = _one_shape(lin, w, v, amps, names, d)
    return shapes, shares, kshares, zetas


def _end_angles(lin: _Linear, v: np.ndarray, s: _ShaftTerm) -> tuple[float, float]:
    tl = float(v[s.il]) if s.il >= 0 else 0.0
    tr = float(v[s.ir]) if s.ir >= 0 else 0.0
    return tl, tr


def _mass_product(lin: _Linear, w: float, v: np.ndarray, u: np.ndarray) -> float:
    """Modal-mass inner product sum I v u + sum_shafts int rho J v(x) u(x) dx."""
    total = float(np.sum(lin.inertia * v * u))
    for s in lin.shafts:
        g = w * s.tau
        vl, vr = _end_angles(lin, v, s)
        ul, ur = _end_angles(lin, u, s)
        if abs(g) < 1e-4:
            total += s.inertia * (vl * ul / 3 + vr * ur / 3 + (vl * ur + vr * ul) / 6)
            continue
        _, _, A, B = _shaft_energy_forms(g)
        sg2 = math.sin(g) ** 2
        total += s.inertia / sg2 * (A * vl * ul + A * vr * ur + B * (vl * ur + vr * ul))
    return total


def _one_shape(lin: _Linear, w: float, v: np.ndarray, amps: dict[int, float],
               names: tuple[str, ...], d: Driveline):
    # normalise: max |angle| over bodies and shaft interiors = 1, largest positive
    peak, peak_val = 0.0, 1.0
    for x in v:
        if abs(x) > peak:
            peak, peak_val = abs(x), x
    for i, s in enumerate(lin.shafts):
        tl, tr = _end_angles(lin, v, s)
        val = _interior_peak(tl, tr, w * s.tau, amps.get(i, 0.0))
        if abs(val) > peak * (1 + 1e-12):
            peak, peak_val = abs(val), val
    v = v / peak_val
    amps = {i: a / peak_val for i, a in amps.items()}

    angles = np.zeros(len(names))
    for i in range(len(names)):
        if lin.dof[i] >= 0:
            angles[i] = v[lin.dof[i]]
    shaft_data = {}
    strain: dict[str, float] = {}
    kinetic: dict[str, float] = {}
    loss = 0.0  # energy dissipated per cycle / (2 pi) ... accumulate Omega-weighted terms
    for i, s in enumerate(lin.shafts):
        tl, tr = _end_angles(lin, v, s)
        g = w * s.tau
        a = amps.get(i, 0.0)
        shaft_data[s.name] = (tl, tr, g, a, s.length)
        u_s, t_s = _shaft_energies(s.k, s.inertia, tl, tr, g, a, w)
        strain[s.name] = u_s
        kinetic[s.name] = t_s
        loss += 2.0 * s.eta * w * (u_s - t_s)  # per cycle: 2 pi eta Omega (U - T); /pi below
    for m in lin.massless:
        vec = lin._vec(m)
        delta = float(vec @ v)
        strain[m.name] = strain.get(m.name, 0.0) + 0.5 * m.k * delta * delta
        loss += m.c * w * delta * delta  # per cycle: pi c Omega delta^2
    for i, b in enumerate(d.bodies):
        j = lin.dof[i]
        if j >= 0:
            kinetic[b.name] = kinetic.get(b.name, 0.0) + 0.5 * w * w * lin.inertia[j] * v[j] ** 2
            loss += lin.body_damping[j] * w * v[j] ** 2
    u_total = sum(strain.values())
    t_total = sum(kinetic.values())
    zeta = (math.pi * loss) / (4.0 * math.pi * u_total) if u_total > 0 else 0.0
    shares = {k: val / u_total for k, val in sorted(strain.items(), key=lambda kv: -kv[1])} \
        if u_total > 0 else {}
    kshares = {k: val / t_total for k, val in sorted(kinetic.items(), key=lambda kv: -kv[1])} \
        if t_total > 0 else {}
    shape = ModeShape(w / (2.0 * math.pi), angles, names, shaft_data)
    return shape, shares, kshares, zeta


# --------------------------------------------------------------------------------------
# CLI


def add_cli_command(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``modes FILE.toml [--count N]`` on an argparse subparsers object."""
    p = subparsers.add_parser(
        "modes",
        help="natural frequencies, damping ratios and strain-energy hints of a driveline",
        description="Exact natural frequencies of the linearised driveline (shafts as "
        "continuous elements, gear meshes at mean stiffness with backlash closed).",
    )
    p.add_argument("file", help="driveline file (.toml)")
    p.add_argument("--count", type=int, default=10, help="number of modes (default 10)")
    p.add_argument("--max-frequency", type=float, default=None,
                   help="list every mode below this frequency [Hz] instead")
    p.add_argument("--set", action="append", metavar="NAME.FIELD=VALUE",
                   help="change a field first, e.g. --set mesh1.backlash=0 (repeatable)")
    p.set_defaults(func=run_cli, handler=run_cli)
    return p


def run_cli(args: argparse.Namespace) -> int:
    """Handler of the ``modes`` subcommand; DrivelineError propagates to the CLI."""
    sets = getattr(args, "set", None)
    try:
        from .cli import _load  # the CLI's loader applies --set like `run` and `check`
    except ImportError:  # pragma: no cover - CLI not present
        from .fileformat import load

        d = load(args.file)
        if sets:
            raise DrivelineError("--set needs solver.cli")
    else:
        d = _load(args.file, sets)
    if args.count is not None and args.count < 0:
        raise DrivelineError(f"--count = {args.count}: must be >= 0")
    m = modes(d, count=args.count, max_frequency=args.max_frequency)
    print(f"{d.name}: natural frequencies of the linearised model")
    print(m.table())
    return 0
