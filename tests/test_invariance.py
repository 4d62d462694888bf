"""The physics does not depend on where the angles start (a rigid rotation of the whole
driveline): a check of the implicit step at large angles, where every mesh deflection is a
small difference of large numbers."""

import numpy as np

import solver
from solver.runner import simulate


def _rigidly_rotated(d, offset):
    """Every body turned by `offset` rad at the motor, through the gear ratios (no twist)."""
    angle = {d.bodies[0].name: offset}
    edges = list(d.edges())
    while len(angle) < len(d.bodies):
        for e in edges:
            ratio = e.base_radius_from / e.base_radius_to if hasattr(e, "base_radius_to") else 1.0
            if e.from_ in angle and e.to not in angle:
                angle[e.to] = angle[e.from_] * ratio
            elif e.to in angle and e.from_ not in angle:
                angle[e.from_] = angle[e.to] / ratio
    return d.with_changes({f"{b}.initial_angle": a for b, a in angle.items()})


def test_locomotive_run_is_the_same_after_a_rigid_rotation_of_1000_rad():
    d = solver.load("assets/locomotive.toml").with_changes(
        {"mesh1.stiffness_variation": 0.0, "mesh2.stiffness_variation": 0.0,
         "simulation.duration": 0.3})
    ref = simulate(d)
    # 1000 rad at the motor: ~6.5e3 rad at the wheels; before the Newton rounding floor was
    # added this run stopped with "the implicit step did not converge" at t = 0.018 s
    rot = simulate(_rigidly_rotated(d, 1000.0))
    for name in ("mesh1.torque", "mesh2.torque", "motor_shaft.torque", "axle_disk2_wheels.torque"):
        scale = np.abs(ref[name]).max()
        # angles near 1e3..1e4 rad carry ~1e-12 rad of rounding; the mesh stiffness (2e9 N/m
        # on ~0.2 m radii) turns that into ~1e-3 N m noise on 1e4 N m: 1e-6 relative is loose
        # enough for rounding and tight enough to catch any real dependence on the offset
        assert np.abs(rot[name] - ref[name]).max() < 1e-6 * scale, name
    assert rot.gear_summary("mesh2").impacts == ref.gear_summary("mesh2").impacts


def test_backlash_free_mesh_counts_no_impacts():
    # with backlash 0 both flanks stay in contact: no tooth impacts, never in a gap (the
    # mesh starts at exactly zero deflection, which must not count as an impact)
    d = solver.load("assets/locomotive.toml").with_changes(
        {"mesh1.backlash": 0.0, "mesh2.backlash": 0.0, "simulation.duration": 0.2})
    r = simulate(d)
    for g in ("mesh1", "mesh2"):
        s = r.gear_summary(g)
        assert s.impacts == 0 and s.time_out_of_contact == 0.0, (g, s)
    # and with backlash the same run does rattle through the take-up
    r2 = simulate(d.with_changes({"mesh1.backlash": 3e-4}))
    assert r2.gear_summary("mesh1").impacts > 0
