"""Exact solutions used as truth by the physics tests (no solver code, no time stepping).

* :func:`free_free_frequencies`, :func:`clamped_disk_frequencies`: roots of the exact
  frequency equations of a uniform shaft with end disks, found by bracketing on a fine grid
  (the functions used are continuous -- no tan poles -- so every simple root is a sign change).
* :class:`StepResponse`: the exact d'Alembert solution for a step torque on a disk at x = 0
  of a uniform shaft clamped at x = l, built piece by piece per round trip in closed form.
* :func:`stop_impact`: a single mass hitting a linear (optionally damped, ElastoBacklash)
  stop, closed form per contact phase.
* :func:`cardan_ratio`, :func:`cardan_output_angle`: Cardan joint kinematics.
* :func:`crank_inertia`, :func:`crank_free_speed`: slider-crank inertia (derivative by
  complex step, independent of the hand-derived formula in :mod:`reference.lumped`) and the
  energy-conserving free rotation of a lone crank body.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import Polynomial
from scipy.optimize import brentq, minimize_scalar

# --------------------------------------------------------------------------------------
# natural frequencies


def _roots(fun, n, dg=1e-3, g0=1e-6):
    """The first n positive roots of a continuous function by sign changes on a fine grid.

    dg = 1e-3 is far below the smallest root spacing of these Sturm-Liouville problems
    (roots interlace with n pi / 2 spacing, O(1)), so no pair of roots can hide in one cell.
    """
    roots: list[float] = []
    lo = g0
    while len(roots) < n:
        g = np.arange(lo, lo + 50.0, dg)
        f = fun(g)
        idx = np.nonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0)[0]
        for i in idx:
            roots.append(brentq(fun, g[i], g[i + 1], xtol=1e-15, rtol=1e-15, maxiter=200))
            if len(roots) == n:
                break
        lo = g[-1]
    return np.array(sorted(roots)[:n])


def free_free_frequencies(I1, I2, Is, tau, n=3):
    """First n non-zero natural frequencies [Hz] of a free-free shaft with end disks.

    (r1 + r2) g cos g + (1 - r1 r2 g^2) sin g = 0,  g = Omega l / a = Omega tau,
    r_i = I_i / I_s.
    """
    r1, r2 = I1 / Is, I2 / Is

    def f(g):
        return (r1 + r2) * g * np.cos(g) + (1.0 - r1 * r2 * g * g) * np.sin(g)

    return _roots(f, n) / (2.0 * math.pi * tau)


def clamped_disk_frequencies(I2, Is, tau, n=3):
    """First n natural frequencies [Hz] of a shaft clamped at one end with a disk I2 at the other.

    g tan g = I_s / I_2, written without poles as g sin g - (I_s/I_2) cos g = 0.
    """
    beta = Is / I2

    def f(g):
        return g * np.sin(g) - beta * np.cos(g)

    return _roots(f, n) / (2.0 * math.pi * tau)


# --------------------------------------------------------------------------------------
# step torque on a disk at x = 0, clamp at x = l


class StepResponse:
    """Exact response of a disk I at x = 0 of a uniform shaft (impedance Z, transit time tau)
    clamped at x = l, all at rest, to a torque M applied from t = 0+.

    Derivation (wave-method.md section 2): at the disk, ``I w' = M - Z (w - 2 v_in)``, the
    departing wave is ``u = w - v_in``; the clamp (w = 0) reflects ``v = -u`` so
    ``v_in(t) = -u(t - 2 tau)``. On round trip n, with local time s = t - 2 n tau in
    [0, 2 tau), ``v_n(s) = -u_{n-1}(s)`` (v_0 = 0), and the disk ODE
    ``w' + alpha w = M/I + 2 alpha v_n(s)`` (alpha = Z / I) with w continuous is solved in closed
    form: if ``v_n = a_n + e^{-alpha s} Q_n(s)`` (Q_n a polynomial) then
    ``w_n = M/Z + 2 a_n + e^{-alpha s} P_n(s)`` with ``P_n = 2 alpha int_0^s Q_n + C_n`` and
    C_n fixed by w_n(0) = w_{n-1}(2 tau). The polynomials are exact (degree n); no time step.

    Torques (positive when the disk end drives the clamp end):
        T(0, t)     = Z (w - 2 v_in)
        T(l, t)     = 2 Z u(t - tau)
        T(l/2, t)   = Z (u(t - tau/2) + u(t - 3 tau/2))
        T(x, t)     = Z (u(t - x/a) + u(t - (2 l - x)/a)),  u = 0 for t < 0.
    """

    def __init__(self, M, I, Z, tau, round_trips=8):
        self.M, self.I, self.Z, self.tau = float(M), float(I), float(Z), float(tau)
        self.alpha = alpha = Z / I
        self.period = 2.0 * tau
        zero = Polynomial([0.0])
        # pieces per round trip: (constant, polynomial multiplying exp(-alpha s))
        self.w_pieces: list[tuple[float, Polynomial]] = []
        self.u_pieces: list[tuple[float, Polynomial]] = []
        self.v_pieces: list[tuple[float, Polynomial]] = []
        a_n, Q_n = 0.0, zero  # v_0 = 0
        w_start = 0.0
        for _ in range(round_trips + 2):
            b = M / Z + 2.0 * a_n
            P = (2.0 * alpha * Q_n).integ()  # P(0) = 0 ...
            P = P + (w_start - b)  # ... then w(0) = b + P(0) = w_start
            self.w_pieces.append((b, P))
            self.v_pieces.append((a_n, Q_n))
            u_const, u_poly = b - a_n, P - Q_n
            self.u_pieces.append((u_const, u_poly))
            w_start = b + math.exp(-alpha * self.period) * P(self.period)
            a_n, Q_n = -u_const, -u_poly

    def _eval(self, pieces, t):
        t = np.asarray(t, dtype=float)
        out = np.zeros_like(t)
        n = np.floor(t / self.period).astype(int)
        if n.max(initial=0) >= len(pieces):
            raise ValueError("t beyond the round trips prepared; raise round_trips")
        for k in np.unique(n[n >= 0]):
            sel = n == k
            s = t[sel] - k * self.period
            const, poly = pieces[k]
            out[sel] = const + np.exp(-self.alpha * s) * poly(s)
        return out  # zero for t < 0

    def speed(self, t):
        """Disk speed w(t) [rad/s]."""
        return self._eval(self.w_pieces, t)

    def departing(self, t):
        """Wave u(t) leaving the disk end (zero for t < 0)."""
        return self._eval(self.u_pieces, t)

    def arriving(self, t):
        """Wave v_in(t) arriving at the disk end."""
        return self._eval(self.v_pieces, t)

    def torque(self, t, x_over_l):
        """Shaft torque at x = x_over_l * l [N m]."""
        t = np.asarray(t, dtype=float)
        xi = float(x_over_l)
        return self.Z * (self.departing(t - xi * self.tau) + self.departing(t - (2.0 - xi) * self.tau))

    def clamp_torque(self, t):
        return self.torque(t, 1.0)

    def disk_torque(self, t):
        """T(0, t) = Z (w - 2 v_in), equal to torque(t, 0)."""
        return self.Z * (self.speed(t) - 2.0 * self.arriving(t))


# --------------------------------------------------------------------------------------
# single mass on a (damped) stop: the ElastoBacklash contact law


@dataclass(frozen=True)
class Impact:
    """Result of :func:`stop_impact` (line-of-action units: m, m/s, N)."""

    rebound_speed: float  # speed after separation (negative: moving away)
    duration: float  # contact duration [s]
    peak_force: float  # largest contact force [N]
    phases: tuple[float, float, float]  # durations of the three phases [s]


def stop_impact(m, k, c, v0):
    """A mass m arriving with speed v0 > 0 at a stop F = k p + clip(c p', -k p, k p), p >= 0.

    Closed form, three phases (all exact):
      1. c p' > k p: the clipped damping adds k p, so m p'' = -2 k p; p = v0/w1 sin(w1 t),
         w1 = sqrt(2k/m), until tan(w1 t1) = c w1 / k (zero length if c = 0);
      2. |c p'| <= k p: linear damped oscillator m p'' + c p' + k p = 0 (underdamped), until
         c p' + k p = 0 (found by brentq on the closed form);
      3. c p' < -k p: the force is 0, the mass leaves at constant speed; p -> 0 after p3/|v3|.
    The undamped stop gives rebound -v0, duration pi sqrt(m/k), peak v0 sqrt(k m).
    """
    if v0 <= 0:
        raise ValueError("v0 must be > 0 (moving towards the stop)")
    w1 = math.sqrt(2.0 * k / m)
    t1 = math.atan(c * w1 / k) / w1
    p1 = v0 / w1 * math.sin(w1 * t1)
    v1 = v0 * math.cos(w1 * t1)
    peak1 = 2.0 * k * p1  # force 2 k p grows monotonically in phase 1 (p increasing)

    wn = math.sqrt(k / m)
    zeta = c / (2.0 * math.sqrt(k * m))
    if zeta >= 1.0:
        raise NotImplementedError("overdamped stop not covered")
    sig = zeta * wn
    wd = wn * math.sqrt(1.0 - zeta * zeta)
    A, B = p1, (v1 + sig * p1) / wd

    def p(s):
        return np.exp(-sig * s) * (A * np.cos(wd * s) + B * np.sin(wd * s))

    def dp(s):
        return np.exp(-sig * s) * (
            (-sig * A + wd * B) * np.cos(wd * s) + (-sig * B - wd * A) * np.sin(wd * s)
        )

    def g(s):
        return c * dp(s) + k * p(s)

    # first root of g after 0 (g(0) = 2 k p1 >= 0; if p1 = 0 (c = 0) g starts at 0+)
    grid = np.linspace(0.0, 2.0 * math.pi / wd, 20001)[1:]
    vals = g(grid)
    i = int(np.argmax(vals <= 0.0))
    if vals[i] > 0.0:
        raise RuntimeError("phase 2 did not end within one damped period")
    lo = grid[i - 1] if i > 0 else grid[0] * 1e-6
    t2 = brentq(g, lo, grid[i], xtol=1e-16, rtol=1e-15)
    p3, v3 = float(p(t2)), float(dp(t2))
    t3 = p3 / abs(v3)
    # peak force of phase 2: F = k p + c p'
    res = minimize_scalar(
        lambda s: -(k * p(s) + c * dp(s)), bounds=(0.0, t2), method="bounded",
        options={"xatol": 1e-14 * max(t2, 1e-30)},
    )
    peak2 = max(-float(res.fun), 2.0 * k * p1)
    return Impact(v3, t1 + t2 + t3, max(peak1, peak2), (t1, t2, t3))


# --------------------------------------------------------------------------------------
# Cardan joint


def cardan_ratio(theta_in, bend_angle):
    """omega_out / omega_in = cos A / (1 - sin^2 A cos^2 theta_in)."""
    return math.cos(bend_angle) / (1.0 - math.sin(bend_angle) ** 2 * np.cos(theta_in) ** 2)


def cardan_output_angle(theta_in, bend_angle):
    """phi with tan phi = tan theta / cos A on the branch continuous with phi(0) = 0.

    Computed as atan2(sin theta, cos A cos theta) unwrapped along theta (sorted input
    assumed increasing), independent of the closed form in reference.lumped.
    """
    theta_in = np.asarray(theta_in, dtype=float)
    raw = np.arctan2(np.sin(theta_in), math.cos(bend_angle) * np.cos(theta_in))
    # put each value on the branch nearest to theta itself
    return raw + 2.0 * math.pi * np.round((theta_in - raw) / (2.0 * math.pi))


# --------------------------------------------------------------------------------------
# slider crank


def piston_position(phi, r, lam):
    """x(phi) = r cos phi + L sqrt(1 - lam^2 sin^2 phi), L = r / lam (complex-safe)."""
    if lam == 0.0:
        return r * np.cos(phi)
    L = r / lam
    return r * np.cos(phi) + L * np.sqrt(1.0 - lam**2 * np.sin(phi) ** 2)


def crank_inertia(theta, inertia, radius, mass, lam, phase=0.0):
    """I(theta) = I0 + m (dx/dphi)^2, dx/dphi by complex step (exact to rounding)."""
    phi = np.asarray(theta, dtype=float) + phase
    h = 1e-30
    dx = np.imag(piston_position(phi + 1j * h, radius, lam)) / h
    return inertia + mass * dx * dx


def crank_free_speed(theta, omega0, inertia, radius, mass, lam, phase=0.0, theta0=0.0):
    """Speed of a lone crank body with no torque: kinetic energy 1/2 I(theta) w^2 is conserved,
    so w(theta) = w0 sqrt(I(theta0) / I(theta))."""
    I0 = crank_inertia(theta0, inertia, radius, mass, lam, phase)
    return omega0 * np.sqrt(I0 / crank_inertia(theta, inertia, radius, mass, lam, phase))


# --------------------------------------------------------------------------------------
# helpers for shafts


def shaft_constants(diameter, length, shear_modulus, density, bore=0.0):
    """k, tau, Z, I_s of a uniform circular shaft (wave-method.md section 1)."""
    J = math.pi * (diameter**4 - bore**4) / 32.0
    a = math.sqrt(shear_modulus / density)
    k = shear_modulus * J / length
    tau = length / a
    return {"J": J, "a": a, "k": k, "tau": tau, "Z": k * tau, "Is": k * tau * tau}
