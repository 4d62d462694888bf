"""Exact modal analysis (solver.modal) against truth.

Truth used here, none of it from solver code:
* the exact frequency equations of a uniform shaft with end disks, solved in this file by
  brentq on sign-change brackets;
* the peer library opentorsion (finite elements, consistent mass), converging to our values
  as its element count grows;
* generalized eigenvalues (scipy.linalg.eigh) of lumped models, and a consistent-mass finite
  element model written here, Richardson-extrapolated, for branched and looped topologies;
* symmetry (repeated roots), mass orthogonality and the Rayleigh energy balance of exact modes.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from scipy.linalg import eigh
from scipy.sparse import csc_matrix
from scipy.sparse.linalg import eigsh
from scipy.optimize import brentq

from solver.errors import DrivelineError
from solver.modal import _Linear, _mass_product, crank_mean_inertia, modes, speed_ratios
from solver.model import Body, Coupling, Crank, Driveline, EngineTorque, Gear, Joint, Shaft, Spring

HERE = os.path.dirname(os.path.abspath(__file__))
ASSETS = os.path.join(os.path.dirname(HERE), "assets")

# §9.1 shaft: d = 50 mm, l = 1 m, G = 80 GPa, rho = 7850
D_, L_, G_, RHO_ = 0.05, 1.0, 80e9, 7850.0


def _shaft(name="s", a="d1", b="d2", **kw):
    kw.setdefault("length", L_)
    kw.setdefault("diameter", D_)
    kw.setdefault("shear_modulus", G_)
    kw.setdefault("density", RHO_)
    return Shaft(name, a, b, **kw)


def two_disk(i1: float, i2: float, clamp1: bool = False) -> Driveline:
    return Driveline(
        name="two_disk",
        bodies=(Body("d1", i1, fixed=clamp1), Body("d2", i2)),
        shafts=(_shaft(),),
    )


# --------------------------------------------------------------------------------------
# independent solution of the exact frequency equations


def _bracketed_roots(fun, n: int, dg: float = 1e-3) -> list[float]:
    """First n positive roots of a smooth function: sign changes on a grid, then brentq.

    dg = 1e-3 in g is far below the root spacing (>= ~pi/2 apart beyond the first root, and
    the first root is > 0.05 for every case below), so no two roots share a grid cell.
    """
    roots: list[float] = []
    lo = 1e-4
    while len(roots) < n:
        g = np.arange(lo, lo + 20.0, dg)
        f = fun(g)
        for i in np.nonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0)[0]:
            roots.append(brentq(fun, g[i], g[i + 1], xtol=1e-15, rtol=1e-15))
        lo = g[-1]
    return roots[:n]


def _shaft_props():
    s = _shaft()
    return s.shaft_inertia, s.transit_time


def exact_free_free(i1: float, i2: float, n: int = 3) -> np.ndarray:
    i_s, tau = _shaft_props()
    r1, r2 = i1 / i_s, i2 / i_s
    g = _bracketed_roots(lambda g: (r1 + r2) * g * np.cos(g) + (1 - r1 * r2 * g * g) * np.sin(g), n)
    return np.array(g) / (2 * math.pi * tau)


def exact_clamped_disk(i2: float, n: int = 3) -> np.ndarray:
    """Disk i2 at the free end, other end clamped: g tan g = I_s / I_2 (written without poles)."""
    i_s, tau = _shaft_props()
    q = i_s / i2
    g = _bracketed_roots(lambda g: g * np.sin(g) - q * np.cos(g), n)
    return np.array(g) / (2 * math.pi * tau)


def test_exact_equations_reproduce_the_published_values():
    # wave-method.md §9.1 prints 3 decimals: agreement to 5e-4 Hz checks the test's own solver
    np.testing.assert_allclose(exact_free_free(0.01, 0.02), [415.744, 1705.006, 3249.660], atol=6e-4)
    np.testing.assert_allclose(exact_clamped_disk(0.02), [239.761, 1634.147, 3211.696], atol=6e-4)


@pytest.mark.parametrize(
    "i1,i2",
    [(0.01, 0.02), (0.001, 0.0005), (0.1, 0.002), (2e-4, 3.0), (1.0, 1.0)],
    # I_s = 4.82e-3: includes disks lighter than the shaft (r = 0.2, 0.1, 0.04) and heavy ones
)
def test_free_free_against_exact_equation(i1, i2):
    m = modes(two_disk(i1, i2), count=6)
    assert m.rigid_body_modes == 1
    exact = exact_free_free(i1, i2, 6)
    # both are solved to ~1e-14; 1e-9 is the bound and leaves a wide margin
    np.testing.assert_allclose(m.frequencies, exact, rtol=1e-9)


@pytest.mark.parametrize("i2", [0.02, 0.01, 0.001, 2e-4, 5.0])
def test_clamped_disk_against_exact_equation(i2):
    m = modes(two_disk(0.01, i2, clamp1=True), count=6)
    assert m.rigid_body_modes == 0
    np.testing.assert_allclose(m.frequencies, exact_clamped_disk(i2, 6), rtol=1e-9)


def test_mode_shape_along_a_clamped_disk_shaft():
    # exact shape of the clamped(x=0)-disk(x=l) mode: theta(x) = sin(g x / l), maximal at the
    # disk for the first mode (g < pi/2)
    m = modes(two_disk(0.01, 0.02, clamp1=True), count=2)
    i_s, tau = _shaft_props()
    for k in range(2):
        g = 2 * math.pi * m.frequencies[k] * tau
        x, th = m.shapes[k].shaft("s", 41)
        ref = np.sin(g * x / L_) / (1.0 if g > math.pi / 2 else math.sin(g))  # exact max 1
        np.testing.assert_allclose(th, ref, atol=1e-9)
        assert np.max(np.abs(th)) <= 1.0 + 1e-12
        peak = m.shapes[k].shaft_angle("s", min(1.0, math.pi / (2 * g)))  # exact maximum
        assert float(peak) == pytest.approx(1.0, abs=1e-12)
        assert m.shapes[k].body("d1") == 0.0
    assert m.shapes[0].body("d2") == pytest.approx(1.0)


# --------------------------------------------------------------------------------------
# repeated and close roots


def test_repeated_roots_of_a_symmetric_star_are_both_found():
    # three identical branches on a free hub: the antisymmetric subspace is 2-dimensional, so
    # every frequency at which the hub stands still is a double root; those are the
    # clamped-disk frequencies of one branch (g tan g = I_s / I_disk).
    idisk = 0.02
    bodies = [Body("hub", 0.05)] + [Body(f"disk{i}", idisk) for i in range(3)]
    shafts = [_shaft(f"s{i}", "hub", f"disk{i}") for i in range(3)]
    d = Driveline(name="star", bodies=tuple(bodies), shafts=tuple(shafts))
    m = modes(d, count=9)
    exact = exact_clamped_disk(idisk, 3)
    for f in exact:
        hits = np.nonzero(np.abs(m.frequencies - f) <= 1e-9 * f)[0]
        assert len(hits) == 2, (f, m.frequencies)
        # the two shapes leave the hub at rest and are mass-orthogonal
        lin = _Linear(d)
        v = [np.array([m.shapes[h].bodies[i] for i in range(4)]) for h in hits]
        assert abs(v[0][0]) < 1e-9 and abs(v[1][0]) < 1e-9
        w = 2 * math.pi * f
        cross = _mass_product(lin, w, v[0], v[1])
        assert abs(cross) < 1e-9 * math.sqrt(_mass_product(lin, w, v[0], v[0]) * _mass_product(lin, w, v[1], v[1]))


def test_two_identical_branches_on_a_fixed_hub_give_a_double_root():
    bodies = (Body("hub", 1.0, fixed=True), Body("a", 0.02), Body("b", 0.02))
    shafts = (_shaft("sa", "hub", "a"), _shaft("sb", "hub", "b"))
    m = modes(Driveline(name="twins", bodies=bodies, shafts=shafts), count=6)
    exact = exact_clamped_disk(0.02, 3)
    np.testing.assert_allclose(m.frequencies, np.repeat(exact, 2), rtol=1e-9)


def test_close_roots_are_separated():
    # two decoupled branches whose disks differ by 1e-8 relative: frequencies ~2.5e-9 apart
    # (well above the 1e-13 bisection width), each must match its own exact equation
    eps = 1e-8
    bodies = (Body("hub", 1.0, fixed=True), Body("a", 0.02), Body("b", 0.02 * (1 + eps)))
    shafts = (_shaft("sa", "hub", "a"), _shaft("sb", "hub", "b"))
    m = modes(Driveline(name="close", bodies=bodies, shafts=shafts), count=4)
    ea, eb = exact_clamped_disk(0.02, 2), exact_clamped_disk(0.02 * (1 + eps), 2)
    expected = np.sort(np.concatenate([ea, eb]))
    assert expected[1] - expected[0] > 1e-9 * expected[0]
    np.testing.assert_allclose(m.frequencies, expected, rtol=3e-12)


def test_root_on_a_shaft_pole():
    # a shaft clamped at both ends: its modes sin(n pi x/l) sit exactly on the poles of the
    # dynamic stiffness; Wittrick-Williams counts them through J0
    bodies = (Body("w1", 1.0, fixed=True), Body("w2", 1.0, fixed=True), Body("d", 0.01))
    shafts = (_shaft("cc", "w1", "w2"), _shaft("free", "w2", "d"))
    m = modes(Driveline(name="pole", bodies=bodies, shafts=shafts), count=5)
    i_s, tau = _shaft_props()
    cc = np.arange(1, 6) / (2 * tau)  # n pi / tau in Hz
    exact = np.sort(np.concatenate([cc, exact_clamped_disk(0.01, 5)]))[:5]
    np.testing.assert_allclose(m.frequencies, exact, rtol=1e-9)
    k = int(np.argmin(np.abs(m.frequencies - cc[0])))
    x, th = m.shapes[k].shaft("cc", 5)
    np.testing.assert_allclose(th, [0, math.sqrt(0.5), 1, math.sqrt(0.5), 0], atol=1e-12)


# --------------------------------------------------------------------------------------
# lumped, branched and looped models against generalized eigenvalues / finite elements


def _dense(d: Driveline):
    lin = _Linear(d)
    return lin.K, np.diag(lin.inertia)


def test_lumped_geared_loop_against_eigh():
    # a loop: a -> b by a gear (ratio 2), b -> c spring, c -> a by a gear of ratio 1/2:
    # consistent ratios, so one rigid-body mode; plus a Cardan joint branch
    bodies = tuple(Body(n, i) for n, i in [("a", 0.3), ("b", 0.7), ("c", 0.2), ("e", 0.05)])
    gears = (
        Gear("g1", "a", "b", base_radius_from=0.05, base_radius_to=0.1, mesh_stiffness=2e7),
        Gear("g2", "c", "a", base_radius_from=0.1, base_radius_to=0.05, mesh_stiffness=5e7),
    )
    springs = (Spring("k", "b", "c", stiffness=3e4),)
    joints = (Joint("j", "a", "e", bend_angle=0.2, stiffness=1e4),)
    d = Driveline(name="loop", bodies=bodies, gears=gears, springs=springs, joints=joints)
    m = modes(d, count=10)
    assert m.rigid_body_modes == 1
    K, M = _dense(d)
    w2 = eigh(K, M, eigvals_only=True)
    ref = np.sqrt(np.abs(w2[1:])) / (2 * math.pi)
    assert len(m) == 3  # 4 bodies, 1 rigid-body mode: finitely many modes
    np.testing.assert_allclose(m.frequencies, ref, rtol=1e-10)


def test_locked_gear_loop_has_no_rigid_body_mode():
    bodies = (Body("a", 0.3), Body("b", 0.7))
    gears = (Gear("g1", "a", "b", base_radius_from=0.05, base_radius_to=0.1, mesh_stiffness=2e7),)
    springs = (Spring("k", "a", "b", stiffness=3e4),)  # ratio 1 against the gear's 2: locked
    m = modes(Driveline(name="locked", bodies=bodies, gears=gears, springs=springs), count=5)
    assert m.rigid_body_modes == 0
    assert len(m) == 2


def _fe_frequencies(d: Driveline, n_el: int, count: int) -> np.ndarray:
    """Consistent-mass finite elements, n_el per shaft, on top of the lumped K and M."""
    lin = _Linear(d)
    n = lin.n + sum(n_el - 1 for _ in lin.shafts)
    K = np.zeros((n, n))
    M = np.zeros((n, n))
    K[: lin.n, : lin.n] = lin.K
    M[: lin.n, : lin.n] = np.diag(lin.inertia)
    nxt = lin.n
    for s in lin.shafts:
        nodes = [s.il] + list(range(nxt, nxt + n_el - 1)) + [s.ir]
        nxt += n_el - 1
        ke = s.k * n_el
        me = s.inertia / n_el / 6.0
        for a, b in zip(nodes[:-1], nodes[1:]):
            for (i, j, kv, mv) in [(a, a, ke, 2 * me), (b, b, ke, 2 * me), (a, b, -ke, me), (b, a, -ke, me)]:
                if i >= 0 and j >= 0:
                    K[i, j] += kv
                    M[i, j] += mv
    # shift-invert Lanczos about a small negative shift (K - sigma M is then positive
    # definite): the lowest eigenvalues come out accurate relative to themselves. A dense
    # eigh carries round-off eps * lambda_max, which for stiff meshes on light shaft elements
    # reached 1.6e-7 of the lowest mode (numpy 2.4 / scipy 1.17 OpenBLAS).
    sigma = -(2 * math.pi * 10.0) ** 2
    w2 = np.sort(eigsh(csc_matrix(K), k=count + 2, M=csc_matrix(M), sigma=sigma, which="LM",
                       return_eigenvectors=False))
    f = np.sqrt(np.abs(w2)) / (2 * math.pi)
    return f[f > 1.0][:count]  # drop the rigid-body mode


def test_branched_looped_shafts_against_extrapolated_finite_elements():
    # a tree with a loop closed by shafts and a gear: hub drives two shafts that meet again at
    # a gear wheel (loop), a third branch carries a disk
    bodies = (Body("motor", 0.05), Body("hub", 0.01), Body("p", 0.004), Body("q", 0.003),
              Body("wheel", 0.02), Body("out", 0.2), Body("side", 0.002))
    shafts = (
        _shaft("m_h", "motor", "hub", length=0.3, diameter=0.03),
        _shaft("h_p", "hub", "p", length=0.5, diameter=0.025),
        _shaft("h_q", "hub", "q", length=0.4, diameter=0.02),
        _shaft("w_o", "wheel", "out", length=0.8, diameter=0.04),
        _shaft("h_s", "hub", "side", length=0.2, diameter=0.015),
    )
    gears = (
        Gear("gp", "p", "wheel", base_radius_from=0.03, base_radius_to=0.09, mesh_stiffness=5e8),
        Gear("gq", "q", "wheel", base_radius_from=0.03, base_radius_to=0.09, mesh_stiffness=4e8),
    )
    d = Driveline(name="loop_shafts", bodies=bodies, shafts=shafts, gears=gears)
    m = modes(d, count=8)
    assert m.rigid_body_modes == 1
    f1, f2 = _fe_frequencies(d, 200, 8), _fe_frequencies(d, 400, 8)
    rich = (4 * f2 - f1) / 3  # consistent mass: error ~ c h^2 + O(h^4)
    # at 200/400 elements the h^4 remainder after extrapolation is < 1e-9 relative for these
    # modes (Omega tau / N < 0.02; 1e-10 measured) and the shift-invert eigenvalues carry no
    # eps * lambda_max round-off: hence 1e-9. Raw FE error at N = 400 is ~1e-6.
    np.testing.assert_allclose(m.frequencies, rich, rtol=1e-9)
    assert np.max(np.abs(f2 / m.frequencies - 1)) > 1e-8  # the FE model alone is not that close


# --------------------------------------------------------------------------------------
# peer library: opentorsion


def geared_three_shafts() -> Driveline:
    """motor -s1- g1 = g2 -s2- g3 = g4 -s3- load, two rigid-ish gear stages."""
    bodies = (Body("motor", 0.2), Body("g1", 0.01), Body("g2", 0.03), Body("g3", 0.005),
              Body("g4", 0.04), Body("load", 0.5))
    shafts = (
        Shaft("s1", "motor", "g1", length=0.5, diameter=0.03, shear_modulus=80e9, density=8000),
        Shaft("s2", "g2", "g3", length=0.4, diameter=0.04, shear_modulus=80e9, density=8000),
        Shaft("s3", "g4", "load", length=0.8, diameter=0.05, shear_modulus=80e9, density=8000),
    )
    # opentorsion's gears are rigid: a mesh stiffness of 1e15 N/m makes ours rigid to
    # k_shaft / (k_mesh r^2) < 1e-7 relative frequency
    gears = (
        Gear("m1", "g1", "g2", base_radius_from=0.04, base_radius_to=0.1, mesh_stiffness=1e15),
        Gear("m2", "g3", "g4", base_radius_from=0.05, base_radius_to=0.12, mesh_stiffness=1e15),
    )
    return Driveline(name="geared3", bodies=bodies, shafts=shafts, gears=gears)


def _opentorsion_frequencies(n_el: int, count: int) -> np.ndarray:
    ot = pytest.importorskip("opentorsion")
    # node numbering: shaft i's nodes; gear bodies sit at shaft end nodes
    shafts, disks = [], []
    node = 0
    ends = []
    for (l_mm, d_mm) in [(500, 30), (400, 40), (800, 50)]:
        start = node
        for e in range(n_el):
            # lengths in mm; given L/odl the element mass is rho J L / 6 per consistent-mass
            # entry, i.e. total rho J L (we do NOT give I, which would put 6 I in the model)
            shafts.append(ot.Shaft(node, node + 1, L=l_mm / n_el, odl=d_mm, G=80e9, rho=8000))
            node += 1
        ends.append((start, node))
        node += 1  # next shaft starts on a new node (the driven gear)
    (m0, g1n), (g2n, g3n), (g4n, loadn) = ends
    disks = [ot.Disk(m0, 0.2), ot.Disk(loadn, 0.5)]
    # rigid gears: constraint R_parent theta_parent + R theta_child = 0 (direction reversed,
    # which does not change frequencies)
    g1 = ot.Gear(g1n, 0.01, 40)
    g2 = ot.Gear(g2n, 0.03, 100, parent=g1)
    g3 = ot.Gear(g3n, 0.005, 50)
    g4 = ot.Gear(g4n, 0.04, 120, parent=g3)
    asm = ot.Assembly(shafts, disk_elements=disks, gear_elements=[g1, g2, g3, g4])
    wn, _, _ = asm.modal_analysis()
    wn = np.sort(np.asarray(wn))[::2]  # every eigenvalue appears as a +-i omega pair [rad/s]
    f = wn / (2 * math.pi)
    return f[f > 1e-2][:count]  # drop the rigid-body mode (numerically ~1e-6 rad/s)


def test_opentorsion_converges_to_exact_frequencies():
    count = 5
    ours = modes(geared_three_shafts(), count=count).frequencies
    errors = {}
    for n_el in (5, 20, 100):
        f = _opentorsion_frequencies(n_el, count)
        errors[n_el] = np.max(np.abs(f / ours - 1))
    # consistent mass overestimates frequencies with error ~ N^-2: 5 -> 20 -> 100 elements
    # should reduce the error by ~16 and ~25. If our values were off by delta the errors would
    # stall at delta instead. Ratios within +-40 % of the N^-2 prediction.
    assert errors[5] > errors[20] > errors[100]
    assert 16 * 0.6 < errors[5] / errors[20] < 16 * 1.4, errors
    assert 25 * 0.6 < errors[20] / errors[100] < 25 * 1.4, errors
    assert errors[100] < 1e-4, errors
    print("opentorsion max relative frequency error (5, 20, 100 elements):", errors)


# --------------------------------------------------------------------------------------
# energy, orthogonality, damping


def car_like() -> Driveline:
    """The §9.3 car built in Python (when assets/car.toml is absent)."""
    g = 81e9
    dj = (32 * 1.123e6 * 0.095 / (math.pi * g)) ** 0.25  # journal diameter for k_j = 1.123e6
    crank = Crank(radius=0.0432, reciprocating_mass=0.55, connecting_rod_ratio=0.298)
    bodies = [Body("pulley", 0.02)]
    bodies += [Body(f"crank{c + 1}", 0.008, crank=crank) for c in range(6)]
    bodies += [Body(n, i) for n, i in [("flywheel", 0.12), ("clutch_hub", 0.005),
               ("gb_pinion1", 0.0015), ("gb_gear1", 0.004), ("gb_pinion2", 0.001),
               ("gb_gear2", 0.008), ("fd_pinion", 0.003), ("crown", 0.05), ("wheels", 2.0),
               ("vehicle", 136.5)]]
    chain = ["pulley"] + [f"crank{c + 1}" for c in range(6)] + ["flywheel"]
    shafts = [Shaft(f"journal{i + 1}", chain[i], chain[i + 1], length=0.095, diameter=dj)
              for i in range(7)]
    shafts += [
        Shaft("input_shaft", "clutch_hub", "gb_pinion1", length=0.22, diameter=0.028),
        Shaft("countershaft", "gb_gear1", "gb_pinion2", length=0.15, diameter=0.035),
        Shaft("propeller", "gb_gear2", "fd_pinion", length=1.4, diameter=0.075, bore=0.069),
        Shaft("side_shafts", "crown", "wheels", length=0.5, diameter=0.026 * 2**0.25),
    ]
    gears = (
        Gear("stage1", "gb_pinion1", "gb_gear1", base_radius_from=0.0223,
             base_radius_to=0.0223 * 31 / 21, mesh_stiffness=4.4e7, teeth_from=21, mesh_damping=30.0),
        Gear("stage2", "gb_pinion2", "gb_gear2", base_radius_from=0.02,
             base_radius_to=0.02 * 34 / 13, mesh_stiffness=4.4e8, teeth_from=13, mesh_damping=100.0),
        Gear("final_drive", "fd_pinion", "crown", base_radius_from=0.03,
             base_radius_to=0.03 * 3.64, mesh_stiffness=4e8, teeth_from=11, mesh_damping=200.0),
    )
    couplings = (Coupling("clutch", "flywheel", "clutch_hub", stiffness=1200, damping=1,
                          characteristic="friction", friction_torque=8.0),)
    springs = (Spring("tyres", "wheels", "vehicle", stiffness=9543, damping=60),)
    orders = tuple(0.5 * q for q in range(1, 13))
    amps = (2.0, 2.2, 2.0, 1.7, 1.4, 1.1, 0.85, 0.65, 0.5, 0.38, 0.28, 0.2)
    torques = tuple(
        EngineTorque(body=f"crank{cyl + 1}", mean_torque=20.0, orders=orders, amplitudes=amps,
                     firing_angle=slot * 2 * math.pi / 3, name=f"gas{cyl + 1}")
        for slot, cyl in enumerate([0, 4, 2, 5, 1, 3])
    )
    return Driveline(name="car_like", bodies=tuple(bodies), shafts=tuple(shafts),
                     couplings=couplings, gears=gears, springs=springs, torques=torques)


def test_modes_are_mass_orthogonal_and_balance_energy():
    d = car_like()
    m = modes(d, count=10)
    lin = _Linear(d)
    vecs = []
    for s in m.shapes:
        vecs.append(np.array([s.bodies[i] for i in range(len(d.bodies)) if lin.dof[i] >= 0]))
    # exact modes of the conservative continuous model are orthogonal in the kinetic form
    # sum_bodies I phi_i phi_j + sum_shafts int rho J phi_i(x) phi_j(x) dx, each mode with its
    # own shaft shapes; integrals by Simpson on 2001 points (error << 1e-10 here)
    xi = np.linspace(0.0, 1.0, 2001)
    wts = np.ones_like(xi)
    wts[1:-1:2], wts[2:-1:2] = 4.0, 2.0
    wts *= (xi[1] - xi[0]) / 3.0

    def kin(a, b):
        sa, sb = m.shapes[a], m.shapes[b]
        tot = sum(lin.inertia[lin.dof[i]] * sa.bodies[i] * sb.bodies[i]
                  for i in range(len(d.bodies)) if lin.dof[i] >= 0)
        for s in d.shafts:
            tot += s.shaft_inertia * np.sum(wts * sa.shaft_angle(s.name, xi) * sb.shaft_angle(s.name, xi))
        return tot

    for i in range(len(m)):
        for j in range(i + 1, len(m)):
            assert abs(kin(i, j)) < 1e-8 * math.sqrt(kin(i, i) * kin(j, j)), (i, j)
    for k, w in enumerate(m.angular_frequencies):
        u = sum(m.energy_shares[k].values())
        assert u == pytest.approx(1.0, rel=1e-12)
        # Rayleigh: max strain energy = Omega^2 x (1/2 modal mass), exact for a true mode
        mm = _mass_product(lin, w, vecs[k], vecs[k])
        strain = _strain(lin, d, m, k)
        assert strain == pytest.approx(0.5 * w * w * mm, rel=1e-8)


def _strain(lin, d, m, k):
    from solver.modal import _shaft_energies

    w = m.angular_frequencies[k]
    shape = m.shapes[k]
    total = 0.0
    for s in lin.shafts:
        tl, tr, g, amp, _ = shape._shafts[s.name]
        total += _shaft_energies(s.k, s.inertia, tl, tr, g, amp, w)[0]
    v = np.array([shape.bodies[i] for i in range(len(d.bodies)) if lin.dof[i] >= 0])
    for e in lin.massless:
        total += 0.5 * e.k * float(lin._vec(e) @ v) ** 2
    return total


def test_damping_estimate_matches_a_damped_lumped_eigenproblem():
    # light viscous damping on a lumped chain: the first-order estimate zeta = phi^T C phi /
    # (2 Omega m) must agree with the exact complex eigenvalues to O(zeta^2)
    bodies = (Body("a", 0.5, damping=0.4), Body("b", 0.2), Body("c", 0.3, damping=0.2))
    springs = (Spring("ab", "a", "b", stiffness=2e4, damping=1.5),
               Spring("bc", "b", "c", stiffness=1e4, damping=0.5))
    d = Driveline(name="damped", bodies=bodies, springs=springs)
    m = modes(d, count=3)
    lin = _Linear(d)
    n = lin.n
    M, K, C = np.diag(lin.inertia), lin.K, lin.C
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag > 1e-6]
    lam = lam[np.argsort(np.abs(lam))]
    zeta = -lam.real / np.abs(lam)
    assert np.all(zeta < 0.03)
    np.testing.assert_allclose(m.damping_ratios, zeta, rtol=0.02)  # O(zeta) relative


def test_shaft_end_damping_quasi_static_limit():
    # a soft disk-heavy system: the shaft mode is quasi-static, so zeta ~ eta Omega / 2 x share
    eta = 1e-4
    d = Driveline(name="eta", bodies=(Body("d1", 5.0, fixed=True), Body("d2", 5.0)),
                  shafts=(_shaft(loss_factor=eta),))
    m = modes(d, count=1)
    w = m.angular_frequencies[0]
    assert m.damping_ratios[0] == pytest.approx(eta * w / 2, rel=1e-3)  # T_s/U_s ~ I_s/3I = 3e-4
    # exact for the shape sin(g x/l): zeta = eta Omega/2 (1 - T_s/U_s), with
    # T_s/U_s = (1/2 - sin 2g/4g) / (1/2 + sin 2g/4g) (dissipated power -eta Omega^2 (U_s - T_s))
    g = w * _shaft().transit_time
    q = (0.5 - math.sin(2 * g) / (4 * g)) / (0.5 + math.sin(2 * g) / (4 * g))
    assert m.damping_ratios[0] == pytest.approx(eta * w / 2 * (1 - q), rel=1e-10)


def test_crank_mean_inertia():
    b = Body("c", 0.008, crank=Crank(radius=0.0432, reciprocating_mass=0.55, connecting_rod_ratio=0.298))
    approx = 0.008 + 0.55 * 0.0432**2 * (0.5 + 0.298**2 / 8)
    # the lambda^2/8 formula truncates a series in lambda^4 (~1e-3 relative of the mass term)
    assert crank_mean_inertia(b) == pytest.approx(approx, rel=2e-4)
    # independent quadrature of m (dx/dphi)^2 by finite differences of x(phi)
    phi = np.linspace(0, 2 * np.pi, 20001)
    r, lam = 0.0432, 0.298
    x = r * np.cos(phi) + (r / lam) * np.sqrt(1 - lam**2 * np.sin(phi) ** 2)
    dx = np.gradient(x, phi)
    ref = 0.008 + 0.55 * np.trapezoid(dx**2, phi) / (2 * np.pi)
    assert crank_mean_inertia(b) == pytest.approx(ref, rel=1e-6)


def test_speed_ratios_follow_the_gear_radii():
    r = speed_ratios(car_like(), "flywheel")
    assert r["vehicle"] == pytest.approx(1 / (31 / 21 * 34 / 13 * 3.64), rel=1e-12)
    assert r["pulley"] == 1.0
    with pytest.raises(DrivelineError):
        speed_ratios(two_disk(0.01, 0.02, clamp1=True), "d2")


def test_count_and_bad_arguments():
    with pytest.raises(DrivelineError):
        modes(two_disk(0.01, 0.02), count=-1)
    m = modes(two_disk(0.01, 0.02), max_frequency=2000.0)
    assert len(m) == 2
    assert modes(two_disk(0.01, 0.02), count=0).frequencies.size == 0


# --------------------------------------------------------------------------------------
# presets


def _preset(name):
    path = os.path.join(ASSETS, f"{name}.toml")
    if not os.path.exists(path):
        pytest.skip(f"assets/{name}.toml not written yet")
    import solver

    return solver.load(path)


def test_locomotive_preset_frequencies():
    d = _preset("locomotive")
    m = modes(d, count=9)
    # wave-method.md §9.2 (lumped N=16, printed to 3-4 digits): lumped N=16 error is
    # ~1e-4..1e-3; the issue asks ~1 %. We hold 0.5 %.
    ref = [13.9, 98.7, 251, 270, 459, 553, 758, 1677, 1786]
    np.testing.assert_allclose(m.frequencies, ref, rtol=5e-3)
    assert m.rigid_body_modes == 1


def test_car_preset_frequencies():
    d = _preset("car")
    m = modes(d, count=8)
    assert m.frequencies[0] == pytest.approx(2.100, rel=5e-3)  # first system mode
    crank = [f for f, s in zip(m.frequencies, m.energy_shares)
             if next(iter(s)).startswith("journal")]
    assert crank and crank[0] == pytest.approx(386.2, rel=5e-3)  # first crankshaft mode


def test_car_like_model_frequencies_and_speed():
    # the Python-built §9.3 car: same targets (preset choices like the clutch hub inertia and
    # gear radii not in the note shift the middle modes, not these two)
    m = modes(car_like(), count=8)
    assert m.frequencies[0] == pytest.approx(2.100, rel=5e-3)
    crank = [f for f, s in zip(m.frequencies, m.energy_shares)
             if next(iter(s)).startswith("journal")]
    assert crank[0] == pytest.approx(386.2, rel=5e-3)


# --------------------------------------------------------------------------------------
# free vibration simulated by the wave kernel: FFT peaks at the modes


def _simulate_or_skip():
    # import the function from its module: once the submodule solver.simulate is imported,
    # the package attribute solver.simulate is the module, not the function
    try:
        from solver.runner import simulate

        return simulate
    except (ImportError, AttributeError) as exc:
        pytest.skip(f"solver.simulate not available yet: {exc}")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["two_disk_shaft", "locomotive", "car"])
def test_free_vibration_fft_peaks_are_modes(name):
    """Free vibration of each preset, linearised exactly as modes() assumes, by the wave kernel.

    Backlash, mesh stiffness variation, dry friction, progressive stiffening, torques and all
    damping are removed; cranks get their constant mean inertia (in a short free vibration a
    crank hardly turns, so a kept crank stays at I(theta_0): a 1.75 Hz shift of the 386 Hz
    mode was seen -- physics, not modes()). Random initial speeds excite every mode. Output
    at the full integration rate: sampled at the default 10 kHz, shaft modes near 10-60 kHz
    alias into 0-2 kHz (seen on the car).
    """
    import dataclasses

    simulate = _simulate_or_skip()
    from solver.spectral import spectrum

    d = _preset(name)
    changes = {f"{g.name}.backlash": 0.0 for g in d.gears}
    changes.update({f"{g.name}.stiffness_variation": 0.0 for g in d.gears})
    d = d.with_changes(changes) if changes else d
    rng = np.random.default_rng(1)
    R = dataclasses.replace
    d = R(
        d,
        bodies=tuple(R(b, initial_speed=float(rng.normal()), initial_angle=0.0, damping=0.0,
                       inertia=crank_mean_inertia(b), crank=None) for b in d.bodies),
        shafts=tuple(R(s, loss_factor=0.0) for s in d.shafts),
        springs=tuple(R(s, damping=0.0) for s in d.springs),
        couplings=tuple(R(c, characteristic="linear", damping=0.0) for c in d.couplings),
        gears=tuple(R(g, mesh_damping=0.0) for g in d.gears),
        joints=tuple(R(j, damping=0.0) for j in d.joints),
        torques=(),
    )
    fmax = 2000.0
    m = modes(d, max_frequency=fmax)
    duration = 1.0 if name != "two_disk_shaft" else 0.2
    h = simulate(d, duration=1e-3).time_step  # the automatic step
    r = simulate(d, duration=duration, time_step=h, output_step=h)
    amp = None
    for e in d.edges():  # torques carry no rigid-body drift
        f, a = spectrum(r[f"{e.name}.torque"], r.output_step)
        a = a / a.max()
        amp = a if amp is None else np.maximum(amp, a)
    df = f[1] - f[0]

    def tol(freq):
        # FFT resolution (Hann main lobe: peak within 1.5 bins) plus the trapezoid's
        # frequency warping of the kernel, at most (Omega dt)^2 / 12 relative (wave-method §4)
        return 1.5 * df + freq * (2 * np.pi * freq * h) ** 2 / 12

    peaks = [f[i] for i in range(3, len(amp) - 1)  # first bins: leakage of DC, not a mode
             if amp[i] > amp[i - 1] and amp[i] >= amp[i + 1] and amp[i] > 1e-2 and f[i] < fmax]
    assert peaks
    for p in peaks:
        assert np.min(np.abs(m.frequencies - p)) <= tol(p), (p, m.frequencies)
    # and conversely every mode in range shows up as a local maximum (above 1e-4)
    weak = [f[i] for i in range(3, len(amp) - 1)
            if amp[i] > amp[i - 1] and amp[i] >= amp[i + 1] and amp[i] > 1e-4]
    for fm in m.frequencies:
        if 3 * df < fm < fmax:
            assert np.min(np.abs(np.array(weak) - fm)) <= tol(fm), (fm, weak)


# --------------------------------------------------------------------------------------
# command line


def test_cli_modes_table(capsys):
    cli = pytest.importorskip("solver.cli")
    path = os.path.join(ASSETS, "two_disk_shaft.toml")
    if not os.path.exists(path):
        pytest.skip("assets/two_disk_shaft.toml not written yet")
    assert cli.main(["modes", path, "--count", "3"]) == 0
    out = capsys.readouterr().out
    assert "415.74" in out and "1705.00" in out and "3249.66" in out
    assert "strain 100 %" in out and "rigid-body" in out
    # --set works like run/check; a bad one is a one-line error with status 2
    assert cli.main(["modes", path, "--count", "1", "--set", "disk1.inertia=0.02"]) == 0
    assert cli.main(["modes", path, "--set", "nobody.inertia=1"]) == 2
    assert "error:" in capsys.readouterr().err
