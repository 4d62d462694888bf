"""3D layout of a driveline (explorer.geometry): pure functions, no browser.

For every preset in assets/ and for random branched trees: nothing overlaps, gear wheels
mesh on parallel axes at centre distance = sum of the pitch radii, every element is drawn
exactly once, shafts have their real length between their bodies' faces.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import solver
from explorer import geometry as G
from solver.model import Body, Coupling, Driveline, Gear, Joint, Shaft, Spring

ASSETS = sorted((Path(__file__).resolve().parent.parent / "assets").glob("*.toml"))


def check_layout(d: Driveline, *, allow_stretched: bool = False,
                 allow_crowded: bool = False) -> G.Layout:
    lay = G.layout(d)
    # every element drawn exactly once
    names = lay.element_names()
    assert len(names) == len(set(names))
    expected = [b.name for b in d.bodies] + [e.name for e in d.edges()]
    assert sorted(names) == sorted(expected)
    assert set(lay.shafts) == {s.name for s in d.shafts}
    assert set(lay.gears) == {g.name for g in d.gears}
    assert set(lay.connectors) == {e.name for e in (*d.springs, *d.couplings, *d.joints)}
    # nothing overlaps (elements meeting at a body and meshing wheels excepted), except
    # elements the layout flags as crowded (no free place found)
    if allow_crowded:
        pairs = [p for p in G.overlapping_pairs(lay) if not set(p) & set(lay.crowded)]
    else:
        assert lay.crowded == ()
        pairs = G.overlapping_pairs(lay)
    assert pairs == []
    # gears: parallel axes, same plane, centre distance = sum of pitch radii
    for g in d.gears:
        gg = lay.gears[g.name]
        rf, rt = g.base_radius_from / math.cos(math.radians(20)), g.base_radius_to / math.cos(
            math.radians(20))
        assert gg.wheel_from.pitch_radius == pytest.approx(rf, rel=1e-12)
        assert gg.wheel_to.pitch_radius == pytest.approx(rt, rel=1e-12)
        assert gg.centre_distance == pytest.approx(rf + rt, rel=1e-9)
        cf, ct = np.asarray(gg.wheel_from.centre), np.asarray(gg.wheel_to.centre)
        assert np.linalg.norm(ct - cf) == pytest.approx(rf + rt, rel=1e-9)
        assert cf[0] == pytest.approx(ct[0], abs=1e-12)  # same plane, axes along x
        assert lay.bodies[g.from_].sign == -lay.bodies[g.to].sign  # wheels counter-rotate
        assert gg.wheel_from.teeth >= 6 and gg.wheel_to.teeth >= 6
    for b in lay.bodies.values():
        assert b.axis == (1.0, 0.0, 0.0)
        assert b.radius > 0 and b.width > 0
    # shafts: real length, from face to face of their bodies
    for s in d.shafts:
        sg = lay.shafts[s.name]
        assert sg.radius == pytest.approx(s.diameter / 2)
        if not sg.stretched:
            assert sg.drawn_length == pytest.approx(s.length, rel=1e-9)
        else:
            assert allow_stretched
        for body, end, sgn in ((s.from_, sg.start, 1), (s.to, sg.end, -1)):
            bg = lay.bodies[body]
            if bg.kind == "gear":
                continue
            dx = abs(end[0] - bg.position[0])
            lateral = float(np.linalg.norm(np.subtract(end[1:], bg.position[1:])))
            on_face = dx == pytest.approx(bg.width / 2, rel=1e-9) and lateral < 1e-12
            on_rim = dx < 1e-12 and lateral == pytest.approx(bg.radius, rel=1e-9)  # branch
            assert on_face or on_rim, (s.name, body)
    assert_compact(d, lay)
    return lay


def assert_compact(d: Driveline, lay: G.Layout) -> None:
    """The drawing is not spread out: its largest side is at most 3x the sum of the sizes
    of what is drawn. Connected pieces at their real sizes stay within 1x (each adds at most
    its own size); a stretched or crowded edge reaches just past everything placed so far.
    Measured: at most 0.97x over 2100 random trees (stretched and crowded ones included);
    the crowded fallback used to put a body ~1e10 m away, where float64 no longer resolves
    its radius (shaft ends off its rim)."""
    scale = sum(s.length for s in d.shafts)
    scale += sum(2 * b.radius + b.width for b in lay.bodies.values())
    scale += sum(g.centre_distance for g in lay.gears.values())
    scale += sum(float(np.linalg.norm(np.subtract(c.end, c.start)))
                 for c in lay.connectors.values())
    lo, hi = lay.bounds()
    assert float(np.max(hi - lo)) <= 3.0 * scale, (hi - lo, scale)


@pytest.mark.parametrize("path", ASSETS, ids=lambda p: p.stem)
def test_presets(path):
    d = solver.load(path)
    lay = check_layout(d)
    assert not any(s.stretched for s in lay.shafts.values())
    assert lay.loops == () and lay.crowded == ()


def test_locomotive_two_stage_gearbox_is_offset():
    lay = G.layout(solver.load(ASSETS[0].parent / "locomotive.toml"))
    m1, m2 = lay.gears["mesh1"], lay.gears["mesh2"]
    # each stage steps the axis over by its centre distance: the wheelset is not coaxial
    # with the motor
    motor = np.asarray(lay.bodies["motor_rotor"].position)
    wheels = np.asarray(lay.bodies["wheels_vehicle"].position)
    lateral = np.linalg.norm((wheels - motor)[1:])
    assert lateral == pytest.approx(m1.centre_distance + m2.centre_distance, rel=1e-9)
    assert (m1.wheel_from.teeth, m1.wheel_to.teeth) == (23, 51)
    assert (m2.wheel_from.teeth, m2.wheel_to.teeth) == (21, 46)
    assert lay.bodies["wheels_vehicle"].kind == "vehicle"
    assert lay.bodies["motor_rotor"].radius == 0.3  # the radius drawing key


def test_car_kinds_and_estimated_teeth():
    lay = G.layout(solver.load(ASSETS[0].parent / "car.toml"))
    assert lay.bodies["vehicle"].kind == "vehicle"
    assert lay.bodies["crank3"].kind == "crank"
    assert lay.bodies["crank3"].crank_radius == pytest.approx(0.0432)
    assert lay.connectors["clutch"].kind == "coupling"
    assert lay.connectors["tyres"].kind == "spring"
    fd = lay.gears["final_drive"]
    assert fd.teeth_estimated and fd.wheel_to.teeth == round(13 * 0.091 / 0.025)
    assert not lay.gears["stage1"].teeth_estimated
    # a body drawn from its inertia: I = 1/2 rho pi r^4 w with w = 0.25 r
    b = lay.bodies["flywheel"]
    assert 0.5 * 7850 * math.pi * b.radius**4 * b.width == pytest.approx(0.12, rel=1e-9)


def test_teeth_interleave_at_rest():
    """At zero angle a tooth of the driving wheel sits in a gap of the driven one."""
    for name in ("locomotive", "car"):
        lay = G.layout(solver.load(ASSETS[0].parent / f"{name}.toml"))
        for g in lay.gears.values():
            u = np.asarray(g.direction)
            phi_u = math.atan2(u[2], u[1])
            wf, wt = g.wheel_from, g.wheel_to

            def nearest(w, phi, offset):  # angle of the tooth (offset 0) or gap nearest phi
                p = 2 * math.pi / w.teeth
                k = round((phi - w.phase - offset) / p)
                return w.phase + offset + k * p

            a = nearest(wf, phi_u, 0.0)
            tooth = np.asarray(wf.centre) + wf.pitch_radius * np.array([0, math.cos(a), math.sin(a)])
            b = nearest(wt, phi_u + math.pi, math.pi / wt.teeth)
            gap = np.asarray(wt.centre) + wt.pitch_radius * np.array([0, math.cos(b), math.sin(b)])
            # on the pitch circles both points are within half a pitch of the pitch point
            assert np.linalg.norm(tooth - gap) < 1e-3 * wf.module, (name, g.name)


def test_pick_finds_the_body_under_a_ray():
    lay = G.layout(solver.load(ASSETS[0].parent / "locomotive.toml"))
    for name in ("motor_rotor", "brake_disk1", "gear2"):
        c = np.asarray(lay.bodies[name].position)
        assert G.pick(lay, c + (0.0, -10.0, 0.0), (0.0, 1.0, 0.0)) == name
    s = lay.shafts["axle_disk1_disk2"]
    mid = (np.asarray(s.start) + s.end) / 2
    assert G.pick(lay, mid + (0.0, 0.0, 5.0), (0.0, 0.0, -1.0)) == s.name
    assert G.pick(lay, (0.0, 0.0, 50.0), (0.0, 0.0, 1.0)) is None


def test_disconnected_components_side_by_side():
    bodies = tuple(Body(n, 0.1) for n in "abcd")
    d = Driveline("two", bodies=bodies, shafts=(Shaft("s1", "a", "b", 0.3, 0.03),
                                                Shaft("s2", "c", "d", 0.3, 0.03)))
    check_layout(d)


def test_loop_is_drawn_once():
    bodies = tuple(Body(n, 0.05) for n in "abc")
    d = Driveline("loop", bodies=bodies,
                  shafts=(Shaft("s1", "a", "b", 0.3, 0.03), Shaft("s2", "b", "c", 0.3, 0.03)),
                  springs=(Spring("k", "c", "a", 1e3),))
    lay = G.layout(d)
    assert len(lay.loops) == 1  # one edge closes the loop, drawn between placed bodies
    assert sorted(lay.element_names()) == sorted(["a", "b", "c", "s1", "s2", "k"])


def test_crowded_body_is_drawn_just_beyond_the_rest():
    """b1 hangs below a small drum between two big neighbours (b4 above, b10 beside): no free
    place for b5 on it. The fallback puts b5 just beyond everything drawn (found by
    hypothesis: it used to be ~1e10 m away, its connector end no longer on its rim)."""
    d = Driveline("crowded", bodies=(Body("b0", 1.5439, radius=0.03), Body("b1", 1.0),
                                     Body("b4", 3.1623), Body("b5", 1.0),
                                     Body("b10", 0.0915, radius=0.5974)),
                  springs=(Spring("e5", "b5", "b1", 1e4), Spring("e10", "b10", "b0", 1e4)),
                  couplings=(Coupling("e4", "b0", "b4", 1e4),),
                  joints=(Joint("e1", "b1", "b0", 0.1, 1e4),))
    lay = check_layout(d, allow_crowded=True)
    assert lay.crowded == ("b5", "e5")
    # e5 leaves b1's rim and ends on b5's rim (the body's centre one radius further out)
    c = lay.connectors["e5"]
    b1, b5 = lay.bodies["b1"], lay.bodies["b5"]
    end_b1, end_b5 = (c.end, c.start) if c.from_ == "b5" else (c.start, c.end)
    assert np.linalg.norm(np.subtract(end_b1, b1.position)) == pytest.approx(b1.radius,
                                                                             rel=1e-9)
    assert np.linalg.norm(np.subtract(end_b5, b5.position)) == pytest.approx(b5.radius,
                                                                             rel=1e-9)
    # b5 itself is clear of everything (only e5 crosses its neighbours near b1)
    assert not [p for p in G.overlapping_pairs(lay) if "b5" in p]


# --------------------------------------------------------------------------------------
# random branched trees


@st.composite
def trees(draw, kinds=("shaft", "shaft", "coupling", "gear"), max_degree=3,
          one_mesh_per_body=True, radii=False):
    """Random trees: a driveline-like family by default (branch points of degree <= 3,
    each body in at most one gear mesh, shafts 0.1-1.5 m, bodies sized from inertia)."""
    n = draw(st.integers(2, 14))
    bodies = []
    for i in range(n):
        inertia = 10 ** draw(st.floats(-3, 1.5))
        radius = draw(st.one_of(st.none(), st.floats(0.03, 0.6))) if radii else None
        bodies.append(Body(f"b{i}", inertia, radius=radius))
    shafts, springs, couplings, gears, joints = [], [], [], [], []
    degree, geared = [0] * n, set()
    for i in range(1, n):
        parents = [j for j in range(i) if degree[j] < max_degree] or [i - 1]
        parent = draw(st.sampled_from(parents))
        degree[parent] += 1
        degree[i] += 1
        kind = draw(st.sampled_from(kinds))
        if kind == "gear" and one_mesh_per_body and parent in geared:
            kind = "shaft"
        a, b = (f"b{parent}", f"b{i}") if draw(st.booleans()) else (f"b{i}", f"b{parent}")
        name = f"e{i}"
        if kind == "shaft":
            shafts.append(Shaft(name, a, b, draw(st.floats(0.1, 1.5)), draw(st.floats(0.01, 0.1))))
        elif kind == "spring":
            springs.append(Spring(name, a, b, 1e4))
        elif kind == "coupling":
            couplings.append(Coupling(name, a, b, 1e4))
        elif kind == "joint":
            joints.append(Joint(name, a, b, 0.1, 1e4))
        else:
            geared |= {parent, i}
            gears.append(Gear(name, a, b, draw(st.floats(0.02, 0.3)), draw(st.floats(0.02, 0.3)),
                              1e8, teeth_from=draw(st.integers(1, 60))))
    return Driveline("tree", bodies=tuple(bodies), shafts=tuple(shafts), springs=tuple(springs),
                     couplings=tuple(couplings), gears=tuple(gears), joints=tuple(joints))


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trees())
def test_random_branched_trees(d):
    """No overlaps, except around elements the layout itself flags as crowded (it found no
    free place; rare: a few trees in a few hundred, never a preset)."""
    lay = check_layout(d, allow_stretched=True, allow_crowded=True)
    assert lay.loops == ()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trees(kinds=("shaft", "spring", "coupling", "gear", "joint"), max_degree=6,
             one_mesh_per_body=False, radii=True))
def test_any_tree_is_drawn_once_with_exact_meshes(d):
    """Any tree (short connectors, big drawing radii, hubs of degree 6, compound gears): every
    element drawn once, meshes at the exact centre distance. Overlaps are possible here (a
    small body hemmed in by big neighbours), about 1 tree in 100; not asserted."""
    lay = G.layout(d)
    assert sorted(lay.element_names()) == sorted(
        [b.name for b in d.bodies] + [e.name for e in d.edges()])
    assert_compact(d, lay)
    for g in d.gears:
        gg = lay.gears[g.name]
        assert gg.centre_distance == pytest.approx(
            (g.base_radius_from + g.base_radius_to) / math.cos(math.radians(20)), rel=1e-9)
