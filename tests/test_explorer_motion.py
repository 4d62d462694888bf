"""explorer.playback.Motion: the batched shaft field of a frame equals the per-shaft path
(Result.twist / shear_stress), which the solver's own tests check against the physics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import solver
from explorer.playback import Motion

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def car():
    d = solver.load(ROOT / "assets" / "car.toml")
    return d, solver.simulate(d, duration=0.2)


@pytest.mark.parametrize("oscillation_only", [False, True])
def test_batched_shafts_equal_the_per_shaft_path(car, oscillation_only: bool) -> None:
    d, r = car
    m = Motion(d, r)
    counts = {s.name: 3 + (k % 4) * 5 for k, s in enumerate(d.shafts)}
    tau = max(s.transit_time for s in d.shafts)
    # before the first transit (initial-state history), inside, at the end, beyond it
    for t in (0.0, 0.3 * tau, 0.0731, 0.2, 0.25):
        angles, stress = m.along_shafts(t, counts, oscillation_only=oscillation_only,
                                        stress=True)
        assert m._field is not None  # the batched path, not the fallback
        for name, n in counts.items():
            ref_a = m.shaft(name, t, n, oscillation_only=oscillation_only)
            ref_s = m.stress(name, t, n)
            assert angles[name].shape == (n,)
            # angles (body angle + twist, a difference of interpolated running integrals)
            # agree to rounding, 1e-12 of their size (measured ~1e-14); stresses are Z (u -
            # v) of two nearly equal interpolated waves, so their rounding (np.interp's
            # against ours) scales with Z |u|: the field's own 1e-12 Z max|u| (measured
            # 1e-14 of it)
            np.testing.assert_allclose(angles[name], ref_a, rtol=0,
                                       atol=1e-12 * max(1.0, np.abs(ref_a).max()))
            np.testing.assert_allclose(stress[name], ref_s, rtol=0, atol=m._field.rounding[1])
    assert 0.0 < m._field.rounding[1] < 1e-6 * m.torque_scale  # far below the colour scale


def test_field_falls_back_without_a_wave_history(car) -> None:
    d, r = car

    class Bare:  # a result without the solver's internals (e.g. a loaded table)
        t = r.t

        def __getitem__(self, name):
            return r[name]

        def twist(self, name, t, n):
            return r.twist(name, t, n)

        def shear_stress(self, name, t, n):
            return r.shear_stress(name, t, n)

    m = Motion(d, Bare())
    counts = {d.shafts[0].name: 5}
    angles, stress = m.along_shafts(0.1, counts, stress=True)
    assert m._field is None
    np.testing.assert_array_equal(angles[d.shafts[0].name], m.shaft(d.shafts[0].name, 0.1, 5))
