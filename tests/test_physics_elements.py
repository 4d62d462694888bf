"""Issue 3: each non-linear element against an independent truth.

* a single mass hitting a backlash stop and rebounding (closed form, reference.analytic);
* the Cardan velocity ratio;
* a crank's inertia variation (free rotation conserves 1/2 I(theta) w^2);
* a small geared chain with backlash and varying mesh stiffness vs the scipy lumped model.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from reference.analytic import cardan_ratio, crank_free_speed, stop_impact
from reference.lumped import LumpedModel

# --------------------------------------------------------------------------------------
# single mass on a backlash stop


def impact_toml(c, dt, duration, I=1e-3, r=0.05, k=1e8, b=1e-4, w0=10.0):
    return f"""
name = "impact"
[simulation]
duration = {duration!r}
time_step = {dt!r}
output_step = {dt!r}

[[bodies]]
name = "mass"
inertia = {I!r}
initial_speed = {w0!r}

[[bodies]]
name = "stop"
inertia = 1.0
fixed = true

[[gears]]
name = "mesh"
from = "mass"
to = "stop"
base_radius_from = {r!r}
base_radius_to = {r!r}
mesh_stiffness = {k!r}
backlash = {b!r}
mesh_damping = {c!r}
"""


@pytest.mark.parametrize("c", [0.0, 200.0, 600.0])
def test_single_mass_backlash_impact(sim, c):
    I, r, k, b, w0 = 1e-3, 0.05, 1e8, 1e-4, 10.0
    m, v0 = I / r**2, r * w0  # line of action: 0.4 kg, 0.5 m/s
    imp = stop_impact(m, k, c, v0)
    T_m = 2 * math.pi * math.sqrt(m / k)  # 0.40 ms
    dt = T_m / 200
    t_contact = 0.5 * b / v0
    duration = t_contact + imp.duration + 0.5 * b / abs(imp.rebound_speed)  # back mid-gap
    res = sim.simulate(sim.loads(impact_toml(c, dt, duration)))
    # §10.4 without event location: at dt = T_m/120 median peak error 0.05 %, worst ~1.6 %;
    # here T_m/200 on a single clean impact: 1 % on rebound speed and peak, contact times
    # within 2 dt + 1 %
    v = res["mass.speed"][-1] * r
    assert v == pytest.approx(imp.rebound_speed, rel=1e-2), (v, imp.rebound_speed)
    peak = res["mesh.torque"].max() / r
    assert peak == pytest.approx(imp.peak_force, rel=1e-2), (peak, imp.peak_force)
    assert res["mesh.torque"].min() >= -1e-9 * imp.peak_force  # never tensile
    contact = res["mesh.contact"]
    t_in = res.t[contact != 0]
    assert np.all(contact[contact != 0] == 1)  # drive flank only
    assert t_in[0] == pytest.approx(t_contact, abs=2 * dt)
    assert t_in[-1] - t_in[0] == pytest.approx(imp.duration, abs=2 * dt + 0.01 * imp.duration)
    if c == 0.0:  # elastic: the body leaves with its arrival speed reversed
        assert v == pytest.approx(-v0, rel=1e-2)


# --------------------------------------------------------------------------------------
# Cardan joint


def test_cardan_velocity_ratio(sim):
    A, w0 = 0.4, 10.0
    text = f"""
name = "cardan"
[simulation]
duration = 1.0
time_step = 1e-5
output_step = 1e-4

[[bodies]]
name = "in"
inertia = 1.0e6
initial_speed = {w0!r}

[[bodies]]
name = "out"
inertia = 1.0e-3
initial_speed = {w0 / math.cos(A)!r}

[[joints]]
name = "uj"
from = "in"
to = "out"
bend_angle = {A!r}
stiffness = 1.0e4
damping = 4.0
"""
    r = sim.simulate(sim.loads(text))
    ratio = r["out.speed"] / r["in.speed"]
    # output mode sqrt(k/I) = 3162 rad/s >> excitation 2 w0 = 20 rad/s: quasi-static error
    # ~1e-6 relative; the trapezoid adds (3162 * 1e-5)^2 / 12 ~ 1e-4 of the (tiny) transient
    np.testing.assert_allclose(ratio, cardan_ratio(r["in.angle"], A), atol=1e-4)
    assert ratio.max() == pytest.approx(1 / math.cos(A), rel=2e-4)
    assert ratio.min() == pytest.approx(math.cos(A), rel=2e-4)
    # and the same run in the lumped reference (full dynamics, not only the kinematic ratio)
    ref = LumpedModel(sim.loads(text)).simulate(r.t, rtol=1e-10)
    np.testing.assert_allclose(r["out.speed"], ref["out.speed"], rtol=1e-4)
    np.testing.assert_allclose(r["uj.torque"], ref["uj.torque"], atol=1e-3 * np.abs(ref["uj.torque"]).max() + 1e-9)


# --------------------------------------------------------------------------------------
# crank


def crank_toml(dt, duration=0.5, w0=100.0, phase=0.3, torque=None):
    extra = ""
    if torque is not None:
        extra = f"""
[[torques]]
body = "crank"
kind = "engine"
mean_torque = {torque!r}
orders = [0.5, 1.0, 1.5]
amplitudes = [2.0, 2.2, 2.0]
firing_angle = 0.5
"""
    return f"""
name = "crank"
[simulation]
duration = {duration!r}
time_step = {dt!r}
output_step = 1e-4

[[bodies]]
name = "crank"
inertia = 0.008
initial_speed = {w0!r}
crank = {{ radius = 0.0432, reciprocating_mass = 0.55, connecting_rod_ratio = 0.298, phase = {phase!r} }}

[[bodies]]
name = "dummy"
inertia = 1.0

[[springs]]
name = "none"
from = "crank"
to = "dummy"
stiffness = 0.0
""" + extra


def test_crank_free_rotation_conserves_energy(sim):
    r = sim.simulate(sim.loads(crank_toml(1e-5)))
    exact = crank_free_speed(r["crank.angle"], 100.0, 0.008, 0.0432, 0.55, 0.298, phase=0.3)
    # trapezoid on the 2nd-order inertia variation: ~ (2 w dt)^2 / 12 ~ 3e-7 relative; 1e-4
    # leaves margin, while a missing 1/2 I' w^2 term is a ~6 % error
    np.testing.assert_allclose(r["crank.speed"], exact, rtol=1e-4)
    assert np.ptp(r["crank.speed"]) > 5.0


def test_crank_with_engine_torque_matches_lumped(sim):
    text = crank_toml(1e-5, duration=0.3, torque=20.0)
    r = sim.simulate(sim.loads(text))
    ref = LumpedModel(sim.loads(text)).simulate(r.t, rtol=1e-11)
    # both integrate the same ODE; trapezoid error ~1e-7 relative per revolution, grows ~t
    np.testing.assert_allclose(r["crank.speed"], ref["crank.speed"], rtol=1e-4)
    np.testing.assert_allclose(r["crank.angle"], ref["crank.angle"], rtol=1e-5, atol=1e-6)


# --------------------------------------------------------------------------------------
# geared chain with backlash vs the lumped reference


GEARED = """
name = "geared"
[simulation]
duration = {duration!r}
time_step = {dt!r}
output_step = 1e-5

[[bodies]]
name = "motor"
inertia = 0.05

[[bodies]]
name = "pinion"
inertia = 0.002

[[bodies]]
name = "wheel"
inertia = 0.01

[[bodies]]
name = "load"
inertia = 0.5

[[shafts]]
name = "input"
from = "motor"
to = "pinion"
length = 0.3
diameter = 0.03

[[shafts]]
name = "output"
from = "wheel"
to = "load"
length = 0.4
diameter = 0.04

[[gears]]
name = "mesh"
from = "pinion"
to = "wheel"
base_radius_from = 0.03
base_radius_to = 0.06
mesh_stiffness = 2.0e8
stiffness_variation = {eps!r}
teeth_from = 20
backlash = {backlash!r}
mesh_damping = 2.0e3

[[torques]]
body = "motor"
kind = "table"
points = [[0.0, 0.0], [0.005, 40.0], [0.02, 40.0], [0.022, -30.0], [0.03, -30.0], [0.032, 40.0]]

[[torques]]
body = "load"
kind = "drag"
constant = 2.0
quadratic = 0.01
"""


def _rel_l2(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b**2)))


@pytest.mark.slow
def test_geared_chain_with_backlash_matches_lumped(sim):
    # mesh mode: sqrt(k (r1^2/I1 + r2^2/I2)) = 1.27e4 rad/s, T_m = 0.49 ms; dt = T_m / 240
    # (§10.4: ~0.01 % median, < 0.5 % worst per-impact peak error at T_m/240). No end damping
    # here (tested in test_physics_linear), so the lumped model converges at second order.
    text = GEARED.format(duration=0.035, dt=2e-6, eps=0.1, backlash=1e-4)
    d = sim.loads(text)
    r = sim.simulate(d)
    refs = {N: LumpedModel(d, segments=N).simulate(r.t, rtol=1e-9) for N in (4, 8)}
    ref = refs[8]
    # the run does separate the teeth and hit both flanks (the backlash law is exercised)
    assert np.any(ref["mesh.contact"] == 0) and np.any(ref["mesh.contact"] == -1)
    np.testing.assert_array_equal(np.unique(r["mesh.contact"]), [-1, 0, 1])
    for name in ("mesh.torque", "input.torque", "output.torque"):
        a, b = r[name], ref[name]
        e4, e8 = _rel_l2(a, refs[4][name]), _rel_l2(a, b)
        # lumped N=4 vs N=8 differ by 0.8 % (mesh) / 0.3 % (shafts) in L2 here: the wave
        # solution must be within 2 % of N=8 and closer to N=8 than to N=4 (the lumped model
        # converges towards it); peaks within 1 % (issue 3's "matched accuracy")
        assert e8 < 2e-2 and e8 < e4, f"{name}: relative L2 vs N=4 {e4:.3g}, vs N=8 {e8:.3g}"
        assert a.max() == pytest.approx(b.max(), rel=1e-2), f"{name}: max {a.max()} vs {b.max()}"
        assert a.min() == pytest.approx(b.min(), rel=1e-2), f"{name}: min {a.min()} vs {b.min()}"
