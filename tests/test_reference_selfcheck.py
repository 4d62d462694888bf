"""The references checked against each other and against wave-method.md sections 9 and 10.

Nothing here runs the wave solver: these tests make sure the truths used by
test_physics_*.py are themselves right (exact roots vs the published numbers, the lumped
model converging to the exact roots and to the exact step response, closed-form impact vs a
high-accuracy scipy integration, ...).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from reference.analytic import (
    StepResponse,
    cardan_output_angle,
    cardan_ratio,
    clamped_disk_frequencies,
    crank_free_speed,
    crank_inertia,
    free_free_frequencies,
    shaft_constants,
    stop_impact,
)
from reference.lumped import LumpedModel, cardan_angle, slider_crank_derivatives
from solver.model import (
    Body,
    ConstantTorque,
    Coupling,
    Crank,
    Driveline,
    Gear,
    Joint,
    Shaft,
    Spring,
)

STEEL = dict(length=1.0, diameter=0.05, shear_modulus=80e9, density=7850.0)
C = shaft_constants(0.05, 1.0, 80e9, 7850.0)


def two_disk(I1, I2, clamped=False):
    return Driveline(
        name="two_disk",
        bodies=(Body(name="d1", inertia=I1, fixed=clamped), Body(name="d2", inertia=I2)),
        shafts=(Shaft(name="s", from_="d1", to="d2", **STEEL),),
    )


# --------------------------------------------------------------------------------------
# exact roots vs wave-method.md section 9.1


def test_shaft_constants_match_section_9():
    # §9.1 quotes k = 4.909e4, tau = 313.3 us, Z = 15.38, I_s = 4.82e-3 (4 significant digits)
    assert C["k"] == pytest.approx(4.909e4, rel=1e-4)
    assert C["tau"] == pytest.approx(313.3e-6, rel=2e-4)
    assert C["Z"] == pytest.approx(15.38, rel=3e-4)
    assert C["Is"] == pytest.approx(4.82e-3, rel=1e-3)


def test_free_free_roots_match_published():
    f = free_free_frequencies(0.01, 0.02, C["Is"], C["tau"], n=3)
    # published to 3 decimals: tolerance half a unit of the last digit
    np.testing.assert_allclose(f, [415.744, 1705.006, 3249.660], atol=5e-4 + 1e-9)


def test_clamped_disk_roots_match_published():
    f = clamped_disk_frequencies(0.02, C["Is"], C["tau"], n=3)
    np.testing.assert_allclose(f, [239.761, 1634.147, 3211.696], atol=5e-4 + 1e-9)


@pytest.mark.parametrize("r1, r2", [(0.0, 0.0), (1e9, 1e9)])
def test_free_free_limits(r1, r2):
    # no disks: free-free bar, g = n pi; huge disks: clamped-clamped bar, g -> n pi as well,
    # plus one very low mode sqrt(k (1/I1 + 1/I2)) of the two disks on the shaft spring
    Is, tau = C["Is"], C["tau"]
    if r1 == 0.0:
        f = free_free_frequencies(1e-12 * Is, 1e-12 * Is, Is, tau, n=3)
        np.testing.assert_allclose(f * 2 * math.pi * tau, [math.pi, 2 * math.pi, 3 * math.pi], rtol=1e-9)
    else:
        I = r1 * Is
        f = free_free_frequencies(I, I, Is, tau, n=3)
        rigid = math.sqrt(C["k"] * 2 / I) / (2 * math.pi)
        assert f[0] == pytest.approx(rigid, rel=1e-6)
        np.testing.assert_allclose(f[1:] * 2 * math.pi * tau, [math.pi, 2 * math.pi], rtol=1e-6)


def test_roots_are_roots_and_none_missed():
    # every root satisfies the equation, and the count below g_max equals the number of
    # eigenvalues of a fine lumped model below it (no root skipped by the bracketing)
    Is, tau = C["Is"], C["tau"]
    for I1, I2 in [(0.01, 0.02), (0.001, 0.002), (0.0005, 0.05)]:
        f = free_free_frequencies(I1, I2, Is, tau, n=6)
        g = 2 * math.pi * f * tau
        r1, r2 = I1 / Is, I2 / Is
        resid = (r1 + r2) * g * np.cos(g) + (1 - r1 * r2 * g * g) * np.sin(g)
        assert np.all(np.abs(resid) < 1e-9 * (1 + r1 * r2 * g * g))
        lumped = LumpedModel(two_disk(I1, I2), segments=256).frequencies()
        np.testing.assert_allclose(lumped[:6], f, rtol=2e-4)  # N=256 error ~ 3e-5 (mode 3)


# --------------------------------------------------------------------------------------
# lumped frequencies converge to the exact roots as N^-2


@pytest.mark.parametrize(
    "I1, I2, clamped",
    [(0.01, 0.02, False), (0.001, 0.002, False), (0.0005, 0.05, False),
     (None, 0.02, True), (None, 0.002, True), (None, 0.0005, True)],
)
def test_lumped_frequencies_converge_second_order(I1, I2, clamped):
    Is, tau = C["Is"], C["tau"]
    if clamped:
        exact = clamped_disk_frequencies(I2, Is, tau, n=3)
        model = lambda N: two_disk(1.0, I2, clamped=True)  # noqa: E731
    else:
        exact = free_free_frequencies(I1, I2, Is, tau, n=3)
        model = lambda N: two_disk(I1, I2)  # noqa: E731
    errs = []
    for N in (16, 32, 64):
        f = LumpedModel(model(N), segments=N).frequencies()[:3]
        errs.append(np.abs(f - exact) / exact)
    errs = np.array(errs)
    order = np.log2(errs[:-1] / errs[1:])
    # lumped mass: a pure N^-2 error (§10.1, -3.4e-3 at N=4 down to -8.2e-7 at N=256)
    assert np.all(order > 1.9) and np.all(order < 2.1), order
    # Richardson extrapolation removes the N^-2 term: the remainder is O(N^-4)
    f32 = LumpedModel(model(32), segments=32).frequencies()[:3]
    f64 = LumpedModel(model(64), segments=64).frequencies()[:3]
    np.testing.assert_allclose((4 * f64 - f32) / 3, exact, rtol=2e-6)


def test_lumped_frequencies_match_section_10_table():
    # §10.1: lumped mass error -3.4e-3 / -3.2e-2 / -0.11 at N=4, -8.2e-7 / -8.0e-6 / -2.7e-5 at 256
    exact = free_free_frequencies(0.01, 0.02, C["Is"], C["tau"])
    e4 = LumpedModel(two_disk(0.01, 0.02), 4).frequencies()[:3] / exact - 1
    e256 = LumpedModel(two_disk(0.01, 0.02), 256).frequencies()[:3] / exact - 1
    np.testing.assert_allclose(e4, [-3.4e-3, -3.2e-2, -0.11], rtol=0.05)
    np.testing.assert_allclose(e256, [-8.2e-7, -8.0e-6, -2.7e-5], rtol=0.05)


# --------------------------------------------------------------------------------------
# step response


def step_driveline():
    return Driveline(
        name="step",
        bodies=(Body(name="disk", inertia=0.01), Body(name="clamp", inertia=1.0, fixed=True)),
        shafts=(Shaft(name="s", from_="disk", to="clamp", **STEEL),),
        torques=(ConstantTorque(body="disk", torque=100.0),),
    )


def test_step_response_closed_form_properties():
    sr = StepResponse(100.0, 0.01, C["Z"], C["tau"], round_trips=8)
    t = np.linspace(0.0, 8 * C["tau"], 40001)
    # §10.1: peak clamp torque 207.3 N m over 4 round trips
    assert sr.clamp_torque(t).max() == pytest.approx(207.3, abs=0.05)
    # nothing arrives at the clamp before tau, nor at mid-span before tau/2
    assert np.all(sr.clamp_torque(t[t < C["tau"]]) == 0.0)
    assert np.all(sr.torque(t[t < 0.5 * C["tau"]], 0.5) == 0.0)
    # the two expressions of the disk-end torque agree
    np.testing.assert_allclose(sr.torque(t, 0.0), sr.disk_torque(t), atol=1e-10)
    # the disk ODE I w' = M - T(0): w' by differences of the exact w (central, O(h^2) ~ 1e-6
    # of M away from the kinks at multiples of 2 tau, where the second derivative jumps)
    h = t[1] - t[0]
    dw = (sr.speed(t + h) - sr.speed(t - h)) / (2 * h)
    resid = 0.01 * dw - (100.0 - sr.disk_torque(t))
    away = np.abs(((t + 0.5 * C["tau"]) % (2 * C["tau"])) - 0.5 * C["tau"]) > 3 * h
    assert np.abs(resid[away & (t > h)]).max() < 1e-3
    # early times: the disk is alone on a radiation damper, w = M/Z (1 - exp(-Z t / I))
    early = t < 2 * C["tau"]
    np.testing.assert_allclose(
        sr.speed(t[early]), 100.0 / C["Z"] * (1 - np.exp(-C["Z"] / 0.01 * t[early])), atol=1e-12
    )


def test_lumped_step_response_converges_to_exact():
    sr = StepResponse(100.0, 0.01, C["Z"], C["tau"], round_trips=6)
    t = np.linspace(0.0, 8 * C["tau"], 801)
    peak = 207.32  # §10.1 normalisation
    errs = {}
    for N in (16, 32, 64):
        out = LumpedModel(step_driveline(), segments=N).simulate(t, rtol=1e-10)
        errs[N] = np.abs(out["s.torque"] - sr.torque(t, 0.5)).max() / peak
    # §10.1: mid-span 9.1e-3 at N=16, 3.4e-3 at N=64 (slow ~N^-0.7 in max norm: the kink of
    # the wavefront); a wrong exact solution would stall the decrease at its own error
    assert errs[16] > errs[32] > errs[64], errs
    assert errs[16] == pytest.approx(9.1e-3, rel=0.1)
    assert errs[64] == pytest.approx(3.4e-3, rel=0.1)
    # the L2 error converges faster than the max error
    out = LumpedModel(step_driveline(), segments=64).simulate(t, rtol=1e-10)
    l2 = np.sqrt(np.mean((out["s.torque"] - sr.torque(t, 0.5)) ** 2)) / peak
    assert l2 < 1.5e-3


# --------------------------------------------------------------------------------------
# impact on a stop


def _sdof_impact(m, k, c, v0):
    """High-accuracy scipy integration of m p'' = -F(p, p'), F = kp + clip(cp', -kp, kp)."""

    def rhs(t, y):
        p, v = y
        F = k * p + np.clip(c * v, -k * p, k * p) if p > 0 else 0.0
        return [v, -F / m]

    def leave(t, y):
        return y[0]

    leave.terminal, leave.direction = True, -1
    T = math.pi * math.sqrt(m / k)
    sol = solve_ivp(rhs, (0, 4 * T), [0.0, v0], method="DOP853", rtol=1e-12, atol=1e-16,
                    max_step=T / 4000, events=leave, dense_output=True)
    t_end = sol.t_events[0][0]
    ts = np.linspace(0, t_end, 20001)
    p, v = sol.sol(ts)
    F = k * p + np.clip(c * v, -k * p, k * p)
    return sol.y_events[0][0][1], t_end, F.max()


@pytest.mark.parametrize("c", [0.0, 50.0, 200.0, 600.0])
def test_impact_closed_form_vs_scipy(c):
    m, k, v0 = 0.4, 1e8, 0.5
    imp = stop_impact(m, k, c, v0)
    v, dur, peak = _sdof_impact(m, k, c, v0)
    # DOP853 at rtol 1e-12 with steps of T/4000: error ~1e-8 even across the kinks
    assert imp.rebound_speed == pytest.approx(v, rel=1e-6)
    assert imp.duration == pytest.approx(dur, rel=1e-6)
    assert imp.peak_force == pytest.approx(peak, rel=1e-6)
    if c == 0.0:
        assert imp.rebound_speed == pytest.approx(-v0, rel=1e-12)
        assert imp.duration == pytest.approx(math.pi * math.sqrt(m / k), rel=1e-12)
        assert imp.peak_force == pytest.approx(v0 * math.sqrt(k * m), rel=1e-9)
    else:
        assert -v0 < imp.rebound_speed < 0.0


def impact_driveline(c, inertia=1e-3, r=0.05, k=1e8, backlash=1e-4, omega0=10.0):
    return Driveline(
        name="impact",
        bodies=(
            Body(name="mass", inertia=inertia, initial_speed=omega0),
            Body(name="stop", inertia=1.0, fixed=True),
        ),
        gears=(Gear(name="mesh", from_="mass", to="stop", base_radius_from=r, base_radius_to=r,
                    mesh_stiffness=k, backlash=backlash, mesh_damping=c),),
    )


@pytest.mark.parametrize("c", [0.0, 200.0])
def test_lumped_impact_matches_closed_form(c):
    I, r, k, b, w0 = 1e-3, 0.05, 1e8, 1e-4, 10.0
    m, v0 = I / r**2, r * w0
    imp = stop_impact(m, k, c, v0)
    t_contact = 0.5 * b / v0
    t = np.linspace(0.0, t_contact + imp.duration + 0.5 * b / abs(imp.rebound_speed), 4001)
    out = LumpedModel(impact_driveline(c), segments=1).simulate(
        t, rtol=1e-11, max_step=imp.duration / 400)
    assert out["mass.speed"][-1] * r == pytest.approx(imp.rebound_speed, rel=1e-5)
    assert out["mesh.torque"].max() / r == pytest.approx(imp.peak_force, rel=1e-3)  # sampled
    inside = t[out["mesh.contact"] != 0]
    assert inside[0] == pytest.approx(t_contact, abs=2 * (t[1] - t[0]))
    assert inside[-1] - inside[0] == pytest.approx(imp.duration, abs=2 * (t[1] - t[0]))


# --------------------------------------------------------------------------------------
# Cardan joint, crank


@pytest.mark.parametrize("A", [0.0, 0.2, 0.6, 1.1])
def test_cardan_kinematics_two_ways(A):
    theta = np.linspace(-7.0, 20.0, 5001)
    phi_l, dphi_l = cardan_angle(theta, A)
    np.testing.assert_allclose(phi_l, cardan_output_angle(theta, A), atol=1e-12)
    np.testing.assert_allclose(dphi_l, cardan_ratio(theta, A), rtol=1e-12)
    np.testing.assert_allclose(np.tan(phi_l) * math.cos(A), np.tan(theta), rtol=1e-6, atol=1e-9)
    # derivative of phi by differences
    h = 1e-6
    num = (cardan_angle(theta + h, A)[0] - cardan_angle(theta - h, A)[0]) / (2 * h)
    np.testing.assert_allclose(num, dphi_l, rtol=1e-7)


def test_lumped_cardan_follows_kinematic_ratio():
    A, w0 = 0.4, 10.0
    d = Driveline(
        name="cardan",
        bodies=(Body(name="in", inertia=1e6, initial_speed=w0),
                Body(name="out", inertia=1e-3, initial_speed=w0 / math.cos(A))),
        joints=(Joint(name="uj", from_="in", to="out", bend_angle=A, stiffness=1e4, damping=4.0),),
    )
    t = np.linspace(0, 1.0, 2001)
    out = LumpedModel(d).simulate(t, rtol=1e-10)
    ratio = out["out.speed"] / out["in.speed"]
    # output mode sqrt(k/I) = 3162 rad/s >> excitation 2 w0 = 20 rad/s: the quasi-static error
    # is ~ I phi''/k ~ 1e-6 rad, i.e. ~1e-6 relative in speed
    np.testing.assert_allclose(ratio, cardan_ratio(out["in.angle"], A), atol=2e-5)
    assert ratio.max() == pytest.approx(1 / math.cos(A), rel=1e-4)
    assert ratio.min() == pytest.approx(math.cos(A), rel=1e-4)


@pytest.mark.parametrize("lam", [0.0, 0.298, 0.5])
def test_crank_derivatives_two_ways(lam):
    r, m, I0 = 0.0432, 0.55, 0.008
    phi = np.linspace(-4, 10, 3001)
    dx, d2x = slider_crank_derivatives(phi, r, lam)
    np.testing.assert_allclose(I0 + m * dx * dx, crank_inertia(phi, I0, r, m, lam), rtol=1e-13)
    h = 1e-5
    dxp, _ = slider_crank_derivatives(phi + h, r, lam)
    dxm, _ = slider_crank_derivatives(phi - h, r, lam)
    np.testing.assert_allclose((dxp - dxm) / (2 * h), d2x, atol=1e-9 * r)


def test_lumped_crank_free_rotation_conserves_energy():
    cr = Crank(radius=0.0432, reciprocating_mass=0.55, connecting_rod_ratio=0.298, phase=0.3)
    d = Driveline(
        name="crank",
        bodies=(Body(name="crank", inertia=0.008, initial_speed=100.0, crank=cr),
                Body(name="dummy", inertia=1.0)),
        springs=(Spring(name="none", from_="crank", to="dummy", stiffness=0.0),),
    )
    t = np.linspace(0, 0.5, 5001)
    out = LumpedModel(d).simulate(t, rtol=1e-11)
    exact = crank_free_speed(out["crank.angle"], 100.0, 0.008, 0.0432, 0.55, 0.298, phase=0.3)
    np.testing.assert_allclose(out["crank.speed"], exact, rtol=1e-7)
    # the speed really varies (a test of a constant would pass without the crank terms)
    assert out["crank.speed"].max() - out["crank.speed"].min() > 5.0


# --------------------------------------------------------------------------------------
# element laws: limits that must reduce to a linear spring


def _chain(edge_kind, **extra):
    bodies = (Body(name="a", inertia=0.02, initial_speed=3.0), Body(name="b", inertia=0.05))
    shaft = Shaft(name="s", from_="b", to="c", length=0.5, diameter=0.03)
    c_body = Body(name="c", inertia=0.1)
    edges = {}
    if edge_kind == "spring":
        edges["springs"] = (Spring(name="e", from_="a", to="b", stiffness=5e4, damping=2.0),)
    elif edge_kind == "coupling":
        edges["couplings"] = (Coupling(name="e", from_="a", to="b", stiffness=5e4, damping=2.0, **extra),)
    elif edge_kind == "gear":
        edges["gears"] = (Gear(name="e", from_="a", to="b", base_radius_from=0.1, base_radius_to=0.1,
                                mesh_stiffness=5e6, mesh_damping=200.0, **extra),)
    return Driveline(name=edge_kind, bodies=(*bodies, c_body), shafts=(shaft,), **edges)


@pytest.mark.parametrize("kind, extra", [
    ("coupling", {}),
    ("coupling", {"characteristic": "progressive", "reference_twist": 1e6}),
    ("coupling", {"characteristic": "friction", "friction_torque": 0.0}),
    ("gear", {}),
    ("gear", {"teeth_from": 20, "stiffness_variation": 0.0, "backlash": 0.0}),
])
def test_lumped_laws_reduce_to_linear_spring(kind, extra):
    t = np.linspace(0, 0.02, 401)
    ref = LumpedModel(_chain("spring"), segments=4).simulate(t, rtol=1e-10, method="DOP853")
    out = LumpedModel(_chain(kind, **extra), segments=4).simulate(t, rtol=1e-10, method="DOP853")
    # gear with r = 0.1: r^2 k = 5e4 N m/rad, r^2 c = 2 N m s; torque = F r = (r^2 k) d + ...
    scale = np.abs(ref["e.torque"]).max()
    assert scale > 1.0
    np.testing.assert_allclose(out["e.torque"], ref["e.torque"], atol=1e-5 * scale)
    np.testing.assert_allclose(out["s.torque"], ref["s.torque"], atol=1e-5 * np.abs(ref["s.torque"]).max())


def test_lumped_backlash_gap_transmits_nothing():
    # two bodies at the same speed centred in a gap: no contact, no torque, speeds unchanged
    d = Driveline(
        name="gap",
        bodies=(Body(name="a", inertia=0.01, initial_speed=5.0), Body(name="b", inertia=0.02, initial_speed=2.5)),
        gears=(Gear(name="g", from_="a", to="b", base_radius_from=0.05, base_radius_to=0.1,
                    mesh_stiffness=1e8, backlash=1e-3, mesh_damping=500.0),),
    )
    t = np.linspace(0, 0.01, 101)
    out = LumpedModel(d).simulate(t)
    assert np.all(out["g.torque"] == 0.0) and np.all(out["g.contact"] == 0.0)
    np.testing.assert_allclose(out["a.speed"], 5.0, rtol=1e-12)


def test_lumped_end_damping_decays_and_converges():
    # free-free shaft with the paper's end damping: the vibration decays, and the torque
    # history converges with N at first order (the damper sits at x = h/2, §10.3)
    d = Driveline(
        name="eta",
        bodies=(Body(name="d1", inertia=0.01, initial_speed=1.0), Body(name="d2", inertia=0.02)),
        shafts=(Shaft(name="s", from_="d1", to="d2", loss_factor=2e-5, **STEEL),),
    )
    t = np.linspace(0, 0.02, 2001)
    outs = {N: LumpedModel(d, segments=N).simulate(t, rtol=1e-10) for N in (4, 8, 16, 32)}
    T = outs[32]["s.torque"]
    # mode 1 (416 Hz) decays at zeta ~ eta Omega / 2 x (strain fraction) ~ 1e-2: after 8
    # periods of ... 0.02 s the amplitude is below half
    assert np.abs(T[-200:]).max() < 0.5 * np.abs(T[:200]).max()
    # the end damping really acts: eta changes the answer by far more than the N error
    undamped = LumpedModel(d.__class__(name="e0", bodies=d.bodies, shafts=(
        Shaft(name="s", from_="d1", to="d2", **STEEL),)), segments=32).simulate(t, rtol=1e-10)
    diff = [np.sqrt(np.mean((outs[N]["s.torque"] - outs[2 * N]["s.torque"]) ** 2)) for N in (4, 8, 16)]
    effect = np.sqrt(np.mean((T - undamped["s.torque"]) ** 2))
    assert effect > 10 * diff[-1]
    order = np.log2(np.array(diff[:-1]) / np.array(diff[1:]))
    assert np.all(order > 0.8), (diff, order)
