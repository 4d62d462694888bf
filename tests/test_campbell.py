"""Campbell diagram data (solver.campbell) against hand-computed crossings."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from solver.campbell_diagram import Excitation, campbell, excitation_orders
from solver.errors import DrivelineError
from solver.modal import modes
from solver.model import Body, Driveline, EngineTorque, Gear, MotorTorque, Shaft, Spring

ASSETS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "assets")


def geared() -> Driveline:
    """engine (2 cylinders, 360 deg apart) -> shaft -> pinion z 20 -> wheel (ratio 3) -> load."""
    bodies = (Body("engine", 0.2), Body("pinion", 0.01), Body("wheel", 0.05), Body("load", 1.0))
    shafts = (Shaft("s1", "engine", "pinion", length=0.4, diameter=0.03),)
    gears = (Gear("mesh", "pinion", "wheel", base_radius_from=0.02, base_radius_to=0.06,
                  mesh_stiffness=1e9, teeth_from=20),)
    springs = (Spring("k", "wheel", "load", stiffness=5e4),)
    torques = (
        EngineTorque(body="engine", mean_torque=10, orders=(0.5, 1.0, 2.0), amplitudes=(1, 1, 1),
                     firing_angle=0.0, name="c1"),
        EngineTorque(body="engine", mean_torque=10, orders=(0.5, 1.0, 2.0), amplitudes=(1, 1, 1),
                     firing_angle=2 * math.pi, name="c2"),
        MotorTorque(body="load", torque=1.0, base_speed=10.0, ripple=0.1, ripple_frequency=50.0,
                    name="m"),
    )
    return Driveline(name="geared", bodies=bodies, shafts=shafts, gears=gears, springs=springs,
                     torques=torques)


def test_excitation_orders_follow_the_gear_ratio():
    d = geared()
    eo = excitation_orders(d, "engine")
    orders = {e.label: e for e in eo.orders}
    assert orders["engine order 0.5"].order == 0.5
    # two cylinders 720/2 = 360 deg apart: orders 1 and 2 add in phase, 0.5 cancels
    assert orders["engine order 1"].in_phase == pytest.approx(1.0)
    assert orders["engine order 0.5"].in_phase == pytest.approx(0.0, abs=1e-12)
    assert orders["tooth mesh mesh (z = 20)"].order == 20.0  # pinion turns with the engine
    # relative to the load (3x slower): every order x 3
    eo2 = excitation_orders(d, "load")
    by = {e.label.split(" (x")[0]: e.order for e in eo2.orders}
    assert by["engine order 2"] == pytest.approx(6.0)
    assert by["tooth mesh mesh (z = 20)"] == pytest.approx(60.0)
    assert [f.frequency for f in eo.fixed] == [50.0]


def test_crossings_are_where_order_lines_meet_natural_frequencies():
    d = geared()
    speeds = np.linspace(10.0, 2000.0, 100)
    c = campbell(d, "engine", speeds, [1.0, 20.0])
    fn = modes(d, max_frequency=20 * 2000 / (2 * math.pi) * 1.1).frequencies
    np.testing.assert_allclose(c.frequencies, fn, rtol=1e-12)
    expected = sorted((2 * math.pi * f / q, q, k) for q in (1.0, 20.0) for k, f in enumerate(fn)
                      if 10.0 <= 2 * math.pi * f / q <= 2000.0)
    got = [(x.speed, x.order, x.mode) for x in c.crossings]
    assert len(got) == len(expected) > 0
    for (w, q, k), (w2, q2, k2) in zip(expected, got):
        assert (q, k) == (q2, k2) and w == pytest.approx(w2, rel=1e-12)
    for x in c.crossings:
        # defining property: order x speed / 2 pi equals the natural frequency
        assert x.order * x.speed / (2 * math.pi) == pytest.approx(x.frequency, rel=1e-12)
        assert x.rpm == pytest.approx(x.speed * 60 / (2 * math.pi))
        order, mode, f, w, rpm = x
    assert c.lines.shape == (2, 100)
    np.testing.assert_allclose(c.lines[1], 20 * speeds / (2 * math.pi))


def test_default_orders_include_fixed_ripple():
    c = campbell(geared(), "engine", np.linspace(10.0, 500.0, 10))
    assert len(c.fixed) == 1
    fx, k, fn, det = c.fixed[0]
    assert fx.frequency == 50.0 and det == pytest.approx(50.0 / fn - 1)
    assert "fixed 50 Hz" in c.table()


def test_bad_input():
    d = geared()
    with pytest.raises(DrivelineError):
        campbell(d, "nobody", [1.0, 2.0], [1.0])
    with pytest.raises(DrivelineError):
        campbell(d, "engine", [1.0, 2.0], [-1.0])
    with pytest.raises(DrivelineError):
        campbell(d, "engine", [], [1.0])


def test_car_orders_cross_the_crankshaft_mode_where_the_note_says():
    path = os.path.join(ASSETS, "car.toml")
    if not os.path.exists(path):
        pytest.skip("assets/car.toml not written yet")
    import solver

    d = solver.load(path)
    rpm = np.linspace(1000, 6000, 11)
    c = campbell(d, d.bodies[0].name if "flywheel" not in [b.name for b in d.bodies] else "flywheel",
                 rpm * 2 * math.pi / 60, [Excitation(4.5, "4.5", ""), Excitation(6.0, "6", "")])
    near = {x.order: x.rpm for x in c.crossings if abs(x.frequency - 386.2) < 2.0}
    # wave-method.md §9.3: orders 4.5 and 6 cross 386 Hz at about 5150 and 3860 rpm (printed
    # to 3 digits; 386.2 Hz x 60 / q exactly is 5149 and 3862 rpm)
    assert near[4.5] == pytest.approx(5150, abs=10)
    assert near[6.0] == pytest.approx(3860, abs=10)
