"""Issue 2, "Checks that must pass": the wave solver against truths that are not the solver.

* free vibration: FFT peaks vs the exact roots of the frequency equations;
* step torque on a disk, far end clamped: exact d'Alembert solution, error ~ dt^2;
* a 3-body 2-shaft chain with a spring: the independent lumped model converges to it;
* energy balance on every preset in assets/ (and kinetic energy / external work recomputed
  independently from the outputs).
"""

from __future__ import annotations

import glob
import math
import os

import numpy as np
import pytest

from reference.analytic import (
    StepResponse,
    clamped_disk_frequencies,
    crank_inertia,
    free_free_frequencies,
    shaft_constants,
)
from reference.lumped import LumpedModel

SH = dict(d=0.05, l=1.0, G=80e9, rho=7850.0)
C = shaft_constants(SH["d"], SH["l"], SH["G"], SH["rho"])
TAU, Z, IS = C["tau"], C["Z"], C["Is"]


def two_disk_toml(I1, I2, clamped, duration, dt, kick_speed=1.0):
    kicked = "d2" if clamped else "d1"
    return f"""
name = "two_disk_test"
[simulation]
duration = {duration!r}
time_step = {dt!r}
output_step = {dt!r}

[[bodies]]
name = "d1"
inertia = {I1!r}
fixed = {"true" if clamped else "false"}
initial_speed = {kick_speed if kicked == "d1" else 0.0!r}

[[bodies]]
name = "d2"
inertia = {I2!r}
initial_speed = {kick_speed if kicked == "d2" else 0.0!r}

[[shafts]]
name = "shaft"
from = "d1"
to = "d2"
length = {SH["l"]!r}
diameter = {SH["d"]!r}
shear_modulus = {SH["G"]!r}
density = {SH["rho"]!r}
"""


def hann_spectrum(x, dt):
    """One-sided Hann-windowed amplitude spectrum (numpy only: not the solver's spectrum)."""
    x = np.asarray(x, float) - np.mean(x)
    w = np.hanning(len(x))
    amp = np.abs(np.fft.rfft(x * w)) * 2.0 / w.sum()
    return np.fft.rfftfreq(len(x), dt), amp


def test_public_entry_points_stay_callable(sim):
    # docs/api.md: solver.simulate(d, ...) is a function, on every access (the lazy loader
    # must not let the submodule solver.simulate shadow it once imported)
    import solver

    for _ in range(3):
        assert callable(solver.simulate), f"solver.simulate is {solver.simulate!r}"
        assert callable(solver.loads) and callable(solver.load)


# --------------------------------------------------------------------------------------
# free vibration


FREE_CASES = [
    # (I1, I2, clamped): r_i = I_i / I_s with I_s = 4.82e-3
    (0.01, 0.02, False),  # §9.1 benchmark, r = 2.1 / 4.2
    (0.001, 0.002, False),  # disks lighter than the shaft, r = 0.21 / 0.42
    (0.0005, 0.05, False),  # one light, one heavy
    (1.0, 0.02, True),  # clamped-disk §9.1: 239.761, 1634.147, 3211.696 Hz
    (1.0, 0.002, True),  # disk lighter than the shaft
    (1.0, 0.0005, True),  # disk ten times lighter than the shaft
]


@pytest.mark.parametrize("I1, I2, clamped", FREE_CASES)
def test_free_vibration_peaks_match_exact_roots(sim, I1, I2, clamped):
    # FFT resolution df = 1 Hz. tau/dt = 64, an integer: the delays are exact and the only
    # frequency error is the trapezoid's warped body inertia, -(Omega dt)^2/12 x (kinetic
    # fraction of the bodies) (wave-method.md §4): at tau/64 and f < 5 kHz that is < 0.6 Hz
    # even with all the kinetic energy in the disks (at tau/16 it reaches ~2 Hz for the light
    # disks, more than df: the step must be chosen for the frequency claim, not vice versa).
    duration, dt = 1.0, TAU / 64
    d = sim.loads(two_disk_toml(I1, I2, clamped, duration, dt))
    r = sim.simulate(d)
    if clamped:
        exact = clamped_disk_frequencies(I2, IS, TAU, n=3)
        x = r["d2.speed"]  # the free disk moves in every mode (no node at the disk)
    else:
        exact = free_free_frequencies(I1, I2, IS, TAU, n=3)
        x = r["d1.speed"]  # the kicked disk: never a node of a free-free mode
    f, amp = hann_spectrum(x, r.output_step)
    df = f[1] - f[0]
    assert df <= 1.01
    for fk in exact:
        win = (f > 0.9 * fk) & (f < 1.1 * fk)  # windows of the 3 roots do not overlap
        i = np.flatnonzero(win)[np.argmax(amp[win])]
        # a real resonance peak, not the max of a flat floor
        assert amp[i] > 30.0 * np.median(amp[win]), (fk, amp[i], np.median(amp[win]))
        # the requirement: better than the FFT resolution
        assert abs(f[i] - fk) <= df, f"peak at {f[i]:.3f} Hz, exact {fk:.3f} Hz (df {df:.3f})"
        # sub-bin: parabolic interpolation of log amplitude (Hann bias < 0.05 bin for an
        # isolated peak) plus the trapezoid's shift (< 0.6 Hz, above) stays below df/2... only
        # when the shift is small; require 0.75 df
        a, b, c = np.log(amp[i - 1 : i + 2])
        fi = f[i] + 0.5 * (a - c) / (a - 2 * b + c) * df
        assert abs(fi - fk) <= 0.75 * df, f"interpolated peak {fi:.3f} Hz vs exact {fk:.3f} Hz"


# --------------------------------------------------------------------------------------
# step response with a clamp


def step_toml(dt, duration, M=100.0, I=0.01):
    return f"""
name = "step"
[simulation]
duration = {duration!r}
time_step = {dt!r}
output_step = {dt!r}

[[bodies]]
name = "disk"
inertia = {I!r}

[[bodies]]
name = "clamp"
inertia = 1.0
fixed = true

[[shafts]]
name = "shaft"
from = "disk"
to = "clamp"
length = {SH["l"]!r}
diameter = {SH["d"]!r}
shear_modulus = {SH["G"]!r}
density = {SH["rho"]!r}

[[torques]]
body = "disk"
kind = "constant"
torque = {M!r}
"""


PEAK = 207.32  # peak clamp torque over 4 round trips (exact, §10.1)


def _step_errors(sim, steps_per_transit):
    sr = StepResponse(100.0, 0.01, Z, TAU, round_trips=6)
    out = {}
    for m in steps_per_transit:
        dt = TAU / m
        r = sim.simulate(sim.loads(step_toml(dt, 8 * TAU + 0.5 * dt)))
        t = r.t
        keep = t <= 8 * TAU  # 4 round trips
        clamp = r.torque_at("shaft", SH["l"])[keep]
        mid = r["shaft.torque"][keep]
        out[m] = (
            np.abs(clamp - sr.clamp_torque(t[keep])).max() / PEAK,
            np.abs(mid - sr.torque(t[keep], 0.5)).max() / PEAK,
            t[keep],
            clamp,
        )
    return out


def test_step_response_clamp_and_midspan_second_order(sim):
    # integer tau/dt: the delays are exact, the only error is the trapezoid on the disk.
    errs = _step_errors(sim, (16, 32, 64))
    e_clamp = np.array([errs[m][0] for m in (16, 32, 64)])
    e_mid = np.array([errs[m][1] for m in (16, 32, 64)])
    order_clamp = np.log2(e_clamp[:-1] / e_clamp[1:])
    order_mid = np.log2(e_mid[:-1] / e_mid[1:])
    msg = f"clamp errors {e_clamp}, orders {order_clamp}; mid-span errors {e_mid}, orders {order_mid}"
    # claimed: second order (trapezoid). 1.7 leaves room for pre-asymptotic effects only.
    assert np.all(order_clamp > 1.7) and np.all(order_mid > 1.7), msg
    # size: the reference implementation measured 2.9e-4 (tau/16) and 1.8e-5 (tau/64); a
    # second-order scheme with the same error constant within a factor 3 passes
    assert e_clamp[0] < 1e-3 and e_clamp[-1] < 6e-5, msg
    # causality: nothing reaches the clamp before tau (delays exact for integer tau/dt)
    t, clamp = errs[16][2], errs[16][3]
    assert np.abs(clamp[t < TAU * (1 - 1e-9)]).max() <= 1e-9 * PEAK


def test_step_response_fractional_delay_converges(sim):
    # tau/dt = m + 1/2: the delays are interpolated (the solver's documented treatment).
    # Claims tested:
    # * at fixed times away from the wavefront kinks (the slope of u jumps by M/I at each
    #   departure instant 2 k tau; windows of 0.25 tau after each arrival at x excluded --
    #   a fixed physical window, not a number of samples) the error is second order;
    # * next to a kink an interpolated delay errs by O(dt): linear interpolation at mu = 1/2
    #   gives Z (M/I) dt / 4 (0.37 % of the peak at tau/15.5); the max norm must stay within
    #   twice that estimate and still fall at least as dt^0.9.
    # (tau/15.5 is left out: there the 0.25 tau window is 4 samples, shorter than the ~10-sample
    # alternating tail the solver leaves after a kink, so that pair is pre-asymptotic)
    ms = (31.5, 63.5, 127.5)
    sr = StepResponse(100.0, 0.01, Z, TAU, round_trips=6)
    e_far, e_max, blip = [], [], []
    for m in ms:
        dt = TAU / m
        r = sim.simulate(sim.loads(step_toml(dt, 8 * TAU + 0.5 * dt)))
        t = r.t[r.t <= 8 * TAU]
        worst_far, worst = 0.0, 0.0
        for xi, got in ((1.0, r.torque_at("shaft", SH["l"])), (0.5, r["shaft.torque"])):
            got = got[: t.size]
            err = np.abs(got - sr.torque(t, xi)) / PEAK
            kinks = np.concatenate([2 * k * TAU + np.array([xi, 2 - xi]) * TAU for k in range(5)])
            since = t[:, None] - kinks[None, :]
            # a 4-point Lagrange stencil reaches 2 samples ahead of the kink on each pass
            # through a delay line, and the kink has passed up to 4 delay lines by 8 tau:
            # exclude 8 samples before each kink as "next to it"
            near = np.any((since > -8 * dt) & (since < 0.25 * TAU), axis=1)
            worst_far = max(worst_far, err[~near].max())
            worst = max(worst, err.max())
        e_far.append(worst_far)
        e_max.append(worst)
        blip.append(Z * (100.0 / 0.01) * dt / 4 / PEAK)
    e_far, e_max = np.array(e_far), np.array(e_max)
    o_far, o_max = np.log2(e_far[:-1] / e_far[1:]), np.log2(e_max[:-1] / e_max[1:])
    msg = (f"away from kinks: {e_far} (orders {o_far}); max norm: {e_max} (orders {o_max}); "
           f"linear-interpolation blip estimate {np.array(blip)}")
    assert np.all(o_far > 1.7), msg
    assert e_far[0] < 5e-4, msg  # the exact-delay bound at tau/16 is 1e-3; tau/31.5 -> 1/4
    assert np.all(o_max > 0.9) and np.all(e_max <= 2.0 * np.array(blip)), msg


# --------------------------------------------------------------------------------------
# lumped model -> wave solution on a 3-body, 2-shaft chain with a spring


CHAIN = """
name = "chain3"
[simulation]
duration = {duration!r}
time_step = {dt!r}
output_step = {out!r}

[[bodies]]
name = "motor"
inertia = 0.05

[[bodies]]
name = "mid"
inertia = 0.01

[[bodies]]
name = "load"
inertia = 0.2

[[bodies]]
name = "ground"
inertia = 1.0
fixed = true

[[shafts]]
name = "s1"
from = "motor"
to = "mid"
length = 0.6
diameter = 0.04
loss_factor = {eta1!r}

[[shafts]]
name = "s2"
from = "mid"
to = "load"
length = 0.8
diameter = 0.05

[[springs]]
name = "spring"
from = "load"
to = "ground"
stiffness = 2.0e4
damping = 10.0

[[torques]]
body = "motor"
kind = "table"
points = [[0.0, 0.0], [0.002, 50.0], [0.012, 50.0], [0.014, -20.0]]
"""


def _rel_l2(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b**2)))


def _chain_errors(sim, eta1, Ns):
    duration, out = 0.02, 2e-5
    dt = 0.5e-6  # tau1 = 187 us: tau/dt ~ 374; wave error ~1e-7, far below the lumped errors
    text = CHAIN.format(duration=duration, dt=dt, out=out, eta1=eta1)
    d = sim.loads(text)
    r = sim.simulate(d)
    names = ("s1.torque", "s2.torque", "spring.torque", "mid.speed")
    errs = {}
    for N in Ns:
        ref = LumpedModel(d, segments=N).simulate(r.t, rtol=1e-10)
        errs[N] = {n: _rel_l2(ref[n], r[n]) for n in names}
    return errs


@pytest.mark.slow
def test_lumped_converges_to_wave_solution_on_chain(sim):
    Ns = (2, 4, 8, 16)
    errs = _chain_errors(sim, 0.0, Ns)
    for name in errs[Ns[0]]:
        e = np.array([errs[N][name] for N in Ns])
        order = np.log2(e[:-1] / e[1:])
        msg = f"{name}: relative L2 errors {dict(zip(Ns, e))}, orders {order}"
        # lumped mass converges as N^-2 for smooth content (§10.3, eta = 0: second order);
        # the ramps of the table have kinks, so ask for a clear, monotone decrease (> 1.5)
        assert np.all(order > 1.5), msg
        assert e[-1] < 5e-3, msg


@pytest.mark.slow
def test_lumped_converges_with_end_damping(sim):
    # with the paper's end damping the lumped representation (on the end segment, at x = h/2)
    # converges only at first order (§10.3): ask for a monotone decrease of order > 0.7
    Ns = (2, 4, 8)
    errs = _chain_errors(sim, 2e-5, Ns)  # the paper's / locomotive's eta
    for name in errs[Ns[0]]:
        e = np.array([errs[N][name] for N in Ns])
        order = np.log2(e[:-1] / e[1:])
        assert np.all(order > 0.7), f"{name}: errors {dict(zip(Ns, e))}, orders {order}"


# --------------------------------------------------------------------------------------
# energy balance on every preset


ASSETS = sorted(glob.glob(os.path.join(os.path.dirname(__file__), "..", "assets", "*.toml")))


@pytest.mark.parametrize("path", ASSETS, ids=[os.path.basename(p) for p in ASSETS])
def test_energy_balance_on_presets(sim, path):
    d = sim.load(path)
    duration = min(d.simulation.duration, 0.2)
    dt = sim.simulate(d, duration=1e-3).time_step  # the automatic step of this preset
    r = sim.simulate(d, duration=duration, output_step=dt)  # full rate: work recomputable
    e = r.energy
    for key in ("work", "kinetic", "residual"):
        assert key in e, f"energy has no {key!r}: keys {sorted(e)}"
    scale = max(np.abs(e["work"]).max(), np.abs(e["stored"]).max(), 1e-12)
    # The balance is exact for the trapezoid with exact delays; a fractional delay with linear
    # interpolation dissipates numerically, |H|^2 = 1 - 2 mu (1 - mu)(1 - cos W dt) per transit
    # (§5), i.e. < 1e-3 of the stored energy over these short windows at tau/dt >= 8 (measured
    # 8e-4 on two_disk_shaft, 1e-9 on the others). 2e-3 is above that and far below any missing
    # term (a forgotten damping, end-damping or parametric term is a percent-level effect).
    assert np.abs(e["residual"]).max() <= 2e-3 * scale, (
        f"max |residual| {np.abs(e['residual']).max():.4g} J vs scale {scale:.4g} J")
    # kinetic energy of the bodies, recomputed from the speed signals and the model
    kin = np.zeros_like(r.t)
    for b in d.bodies:
        if b.fixed:
            continue
        I = b.inertia
        if b.crank is not None:
            c = b.crank
            I = crank_inertia(r[f"{b.name}.angle"], b.inertia, c.radius, c.reciprocating_mass,
                              c.connecting_rod_ratio, c.phase)
        kin = kin + 0.5 * I * r[f"{b.name}.speed"] ** 2
    np.testing.assert_allclose(e["kinetic"], kin, rtol=1e-9, atol=1e-12 * max(kin.max(), 1.0))
    # external work recomputed with the lumped reference's (independent) torque laws,
    # integrated by the trapezoid at the integration step (what the trapezoid itself does for
    # omega-linear steps); differences come only from the torque's variation inside a step
    lm = LumpedModel(d, segments=1)
    nb = len(d.bodies)
    th = np.zeros((lm.n, r.t.size))
    om = np.zeros((lm.n, r.t.size))
    for i, b in enumerate(d.bodies):
        th[i], om[i] = r[f"{b.name}.angle"], r[f"{b.name}.speed"]
    tq = np.zeros_like(th)
    lm._external(r.t, th, om, tq)
    power = (tq[:nb] * om[:nb]).sum(axis=0)
    work = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(r.t))])
    wscale = max(np.abs(work).max(), 1e-12)
    assert np.abs(e["work"] - e["work"][0] - work).max() <= 2e-4 * wscale, (
        f"work: solver {e['work'][-1]:.6g} J, recomputed {work[-1]:.6g} J")
