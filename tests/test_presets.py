"""The seed paper's two run-ups (issue 3): what its Figs 4-13 report, asserted on the presets.

Each full preset runs once per module (fixtures below, ~15 s of CPU in all at the automatic
step): the locomotive with backlash, the same with both backlashes 0 (the paper's 'no
backlash' comparison), and the car. Every number quoted in a comment was measured with the
solver at its automatic step (locomotive 9.09 us, car 3.70 us; commit 0839ca4 + this file).

Where the step matters (impact peaks), docs/time-step.md measures it: at the automatic step
the window extremes are within 0.03 % of a 1.25 us run and single impact peaks within ~1 %,
so the tolerances below are about the *model* claims, not numerical noise. Thresholds are put
well inside the measured values but far from the value the claim would have if it were false
(a ratio of 1, a count of 0, ...), so each can fail.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ASSETS = os.path.join(os.path.dirname(HERE), "assets")
NO_BACKLASH = {"mesh1.backlash": 0.0, "mesh2.backlash": 0.0}

# locomotive phases (profile in assets/locomotive.toml: ramp 0-0.1 s, cut-off 6.0-6.1 s,
# re-applied 7.0-7.1 s)
STEADY_1 = (0.5, 5.5)     # traction on, start transient decayed; windows clear of the ramps
STEADY_2 = (7.5, 9.5)     # after re-application
RATTLE = (6.1, 7.05)      # traction off: only the drag loads the gears
TIP_IN = (7.0, 7.6)       # re-application impact and its ringing


def _load(sim, name):
    path = os.path.join(ASSETS, f"{name}.toml")
    if not os.path.exists(path):
        pytest.skip(f"assets/{name}.toml not written yet")
    return sim.load(path)


@pytest.fixture(scope="module")
def loco(sim):
    return sim.simulate(_load(sim, "locomotive"))


@pytest.fixture(scope="module")
def loco_nb(sim):
    return sim.simulate(_load(sim, "locomotive").with_changes(NO_BACKLASH))


@pytest.fixture(scope="module")
def car(sim):
    return sim.simulate(_load(sim, "car"))


# --------------------------------------------------------------------------------------
# helpers


def _sel(r, window):
    return (r.t > window[0]) & (r.t <= window[1])


def _moving_mean(x, n):
    """Centred moving mean over n (odd) samples; NaN where the window does not fit."""
    h = n // 2
    c = np.cumsum(np.r_[0.0, x])
    y = np.full(len(x), np.nan)
    y[h:len(x) - h] = (c[2 * h + 1:] - c[:len(x) - 2 * h]) / (2 * h + 1)
    return y


def _pulsation_rms(r, name, window, smooth=0.1):
    """RMS of the torque minus its 0.1 s centred moving mean (the quasi-static part).

    0.1 s spans 1.4 periods of the 13.9 Hz first mode and 10 of the 100 Hz motor ripple, so
    the moving mean keeps only the slow drive torque (traction, drag) and everything that
    vibrates is in the difference.
    """
    x = r[name]
    m = _moving_mean(x, int(round(smooth / r.output_step)) | 1)
    sel = _sel(r, window)
    return float(np.sqrt(np.mean((x - m)[sel] ** 2)))


def _window_max(r, name, window):
    lo, hi = r.envelope(name)
    sel = _sel(r, window)
    return float(np.max(hi[sel])), float(np.min(lo[sel]))


def _onsets(r, mesh, window):
    """Output intervals where mesh contact begins (full-rate envelope zero, then not)."""
    lo, hi = (np.asarray(a) for a in r.envelope(f"{mesh}.torque"))
    gap = (hi == 0.0) & (lo == 0.0)
    k = np.nonzero(gap[:-1] & ~gap[1:])[0] + 1
    k = k[(r.t[k] > window[0]) & (r.t[k] <= window[1])]
    return k, np.where(hi[k] > 0, 1, -1), gap


# --------------------------------------------------------------------------------------
# locomotive (paper Figs 4-7)


def test_locomotive_default_step_and_phases(loco, loco_nb):
    """Sanity of the setting the other tests rely on: the automatic step and the load."""
    # assembly: dt <= T_mesh1/60 = 573.5/60 us, divided into the 100 us output step
    assert loco.time_step == pytest.approx(1e-4 / 11, rel=1e-9)
    for r in (loco, loco_nb):
        mean_on = r.stats("motor_shaft.torque").mean
        # 10 s mean motor-shaft torque 4242 N m (5 kN m minus the rotor's inertia torque
        # and the 1 s of cut-off) -- the motor stays below its 150 rad/s base speed
        assert mean_on == pytest.approx(4242, rel=0.01)
        assert r["motor_rotor.speed"].max() < 150.0


def test_fig4_backlash_raises_motor_shaft_pulsation(loco, loco_nb):
    """Fig. 4: backlash makes the motor-shaft torque's pulsating component grow markedly."""
    name = "motor_shaft.torque"
    after = _pulsation_rms(loco, name, STEADY_2) / _pulsation_rms(loco_nb, name, STEADY_2)
    before = _pulsation_rms(loco, name, STEADY_1) / _pulsation_rms(loco_nb, name, STEADY_1)
    # measured: after re-application 728 vs 261 N m RMS (ratio 2.8); during the first
    # traction phase 454 vs 302 (ratio 1.5). The no-backlash floor is mostly the 100 Hz
    # ripple response (~143 N m at 4-5 s in both runs); the excess with backlash is the
    # 13.9 Hz first mode, kicked by the tooth impacts at start and tip-in. A ratio of 1
    # means no effect: we require 2.0 and 1.25.
    assert after > 2.0, after
    assert before > 1.25, before
    # and the extremes: 6865 vs 5801 N m max (the method note: 7074 with its contact law)
    assert loco.stats(name).max > 1.1 * loco_nb.stats(name).max


def test_fig5_mesh2_is_a_series_of_impacts_with_backlash(loco, loco_nb):
    """Fig. 5: with backlash, the second-stage torque is a series of impact peaks."""
    gs, gs_nb = loco.gear_summary("mesh2"), loco_nb.gear_summary("mesh2")
    # measured: 26 impacts and 4.8 % of the run out of contact (rattle 6.1-7.0 s, start,
    # tip-in); without backlash 1 'impact' (delta crosses 0 at t = 0) and 3e-5 of the time
    assert gs.impacts >= 15
    assert gs.time_out_of_contact > 0.03
    assert gs_nb.impacts <= 2
    assert gs_nb.time_out_of_contact < 1e-3

    # rattle phase: contact comes and goes; between impacts the torque is exactly zero
    k, flank, gap = _onsets(loco, "mesh2", RATTLE)
    sel = _sel(loco, RATTLE)
    # measured: 24 onsets (13 drive flank, 11 coast), in the gap 48 % of the phase
    assert len(k) >= 15 and np.sum(flank == 1) >= 8
    assert 0.3 < np.mean(gap[sel]) < 0.7
    k_nb, _, gap_nb = _onsets(loco_nb, "mesh2", RATTLE)
    assert len(k_nb) == 0 and not gap_nb[_sel(loco_nb, RATTLE)].any()

    # the contact law never pulls: torque >= 0 on the drive flank, <= 0 on the coast flank,
    # exactly 0 in the gap (sampled signal and its contact state)
    x, c = loco["mesh2.torque"], loco["mesh2.contact"]
    assert np.all(x[c == 1] >= 0) and np.all(x[c == -1] <= 0) and np.all(x[c == 0] == 0)

    # the peaks are positive: the largest is on the drive flank, far above the largest
    # coast-flank value (measured 15711 vs -1993 N m)
    st = loco.stats("mesh2.torque")
    assert st.max > 5 * abs(st.min)

    # drive-flank peaks exceed the no-backlash pulsation around the mean (0.1 s moving
    # mean). Tip-in 7.0-7.6 s: peak above the mean 6576 vs 2527 N m (ratio 2.6); start
    # 0.1-0.6 s: 5227 vs 3127 (1.7).
    for window, ratio in ((TIP_IN, 2.0), ((0.1, 0.6), 1.3)):
        peaks = []
        for r in (loco, loco_nb):
            hi = r.envelope("mesh2.torque")[1]
            m = _moving_mean(r["mesh2.torque"], int(round(0.1 / r.output_step)) | 1)
            peaks.append(np.nanmax((hi - m)[_sel(r, window)]))
        assert peaks[0] > ratio * peaks[1], (window, peaks)


def test_fig5_fig7_peaks_against_the_method_note(loco, loco_nb):
    """Absolute peaks: without backlash the model is the note's exactly; with it, not quite."""
    # wave-method.md §10.3, no backlash: mesh2 max 12816 N m, axle 28383 N m (its 2.5 us
    # reference). Measured here at the automatic step: 12816.3 and 28383.5. The two
    # implementations differ in delay interpolation (linear there, Lagrange here), which
    # moves torque histories by ~1e-4: tolerance 0.1 %.
    assert loco_nb.stats("mesh2.torque").max == pytest.approx(12816, rel=1e-3)
    assert loco_nb.stats("axle_disk2_wheels.torque").max == pytest.approx(28383, rel=1e-3)
    # With backlash the note has 16041 / 35202 N m; we measure 15711 / 34338 (converged:
    # 15708 / 34331 at 1.25 us, docs/time-step.md). The 2-2.5 % gap is the contact law: the
    # note ramps the mesh damping in over 5 um of penetration, this solver clips it
    # (ElastoBacklash) -- a different tip-in impact, not a step error. Hold our own value
    # to 1 % (10x the step error at the automatic step) and the note's to 5 %.
    assert loco.stats("mesh2.torque").max == pytest.approx(15708, rel=0.01)
    assert loco.stats("mesh2.torque").max == pytest.approx(16041, rel=0.05)
    assert loco.stats("axle_disk2_wheels.torque").max == pytest.approx(34331, rel=0.01)


def test_fig6_gear2_acceleration_peaks_much_larger_with_backlash(loco, loco_nb):
    """Fig. 6: tooth impacts give the driven gear far larger angular accelerations."""
    acc, acc_nb = np.abs(loco["gear2.acceleration"]), np.abs(loco_nb["gear2.acceleration"])
    for window, ratio in ((RATTLE, 5.0), ((0.0, 0.2), 5.0)):
        a, a_nb = acc[_sel(loco, window)].max(), acc_nb[_sel(loco_nb, window)].max()
        # measured (sampled every 100 us): rattle 359 vs 33 rad/s^2 (11x), start 261 vs
        # 26.5 (10x)
        assert a > ratio * a_nb, (window, a, a_nb)
    # over the whole run 359 vs 176 rad/s^2: in steady traction both runs see the same
    # tooth-mesh stiffness variation (176 rad/s^2), so the overall ratio is only 2
    assert acc.max() > 1.5 * acc_nb.max()


def test_fig7_axle_torque_extremes_larger_with_backlash(loco, loco_nb):
    """Fig. 7: the wheel-side axle torque has larger extremes with backlash."""
    name = "axle_disk2_wheels.torque"
    st, st_nb = loco.stats(name), loco_nb.stats(name)
    # measured: max 34338 vs 28383 N m (+21 %; note: 35202 vs 28383, +24 %)
    assert st.max > 1.12 * st_nb.max
    # after re-application (tip-in window) it is the same picture: 34338 vs 27208, +26 %
    assert _window_max(loco, name, TIP_IN)[0] > 1.15 * _window_max(loco_nb, name, TIP_IN)[0]
    # the means are the same drive: backlash changes the dynamics, not the load (20411 vs
    # 20410 N m)
    assert st.mean == pytest.approx(st_nb.mean, rel=1e-3)


# --------------------------------------------------------------------------------------
# car (paper Figs 8-13)


def test_car_modes_match_the_paper(sim):
    """The car preset's linearised modes: §9.3 / paper 2.1, 58.5 (clutch) and 386.2 Hz."""
    m = sim.solver.modes(_load(sim, "car"), count=8)
    # tuned (assets/car.toml): tyres 9539.1 N m/rad, clutch hub 0.00404 kg m^2. Exact
    # roots (Wittrick-Williams, ~1e-9): 2.10000, 17.098, 58.505, 386.206 Hz
    assert m.frequencies[0] == pytest.approx(2.100, abs=5e-4)
    assert m.frequencies[1] == pytest.approx(17.1, rel=2e-3)
    assert m.frequencies[2] == pytest.approx(58.5, rel=1e-3)
    i = int(np.argmin(abs(m.frequencies - 386.2)))
    assert m.frequencies[i] == pytest.approx(386.2, rel=1e-4)
    # the 'first crankshaft' mode: crank train against the flywheel, node near the flywheel
    # (measured: pulley 1, crank5 +0.10, crank6 -0.14, flywheel -0.37)
    shape = m.shapes[i]
    assert next(iter(m.energy_shares[i])).startswith("journal")
    assert shape.body("crank4") * shape.body("pulley") > 0
    assert shape.body("flywheel") * shape.body("pulley") < 0
    assert abs(shape.body("flywheel")) < 0.5 * abs(shape.body("pulley"))


def test_fig9_journal7_passes_the_first_crankshaft_resonance(car, sim):
    """Fig. 9: the 7th journal torque goes through a severe resonance near 386 Hz."""
    dt = car.output_step
    j7 = car["journal7.torque"]
    rpm = car["flywheel.speed"] * 60 / (2 * np.pi)
    times, freqs, amp = sim.solver.spectrogram(j7, dt, window_length=0.1, overlap=0.75)
    # the 386 Hz band (10 Hz bins) of the spectrogram: its strongest frame is the resonance.
    # (The run's strongest content above 100 Hz overall is the major order 3 approaching the
    # 317 Hz gearbox mode at the end of the run, 5950 rpm: physical, and not Fig. 9's claim.)
    band = amp[:, np.abs(freqs - 386.2) <= 10.0].max(axis=1)
    k_t = int(np.argmax(band))
    rpm_peak = np.interp(times[k_t], car.t, rpm)
    assert rpm_peak == pytest.approx(386.2 * 60 / 4.5, rel=0.05)
    # the order-6 crossing (3860 rpm) is a second, smaller resonance: local maximum of the
    # 386 Hz band between 3500 and 4500 rpm, measured 117 N m at 3815 rpm (shaft end damping
    # eta = 2e-5 s on; without it 417 N m at 3980 rpm)
    rpm_frames = np.interp(times, car.t, rpm)
    early = times < times[k_t] - 0.3
    k6 = int(np.argmax(np.where(early, band, 0.0)))
    assert rpm_frames[k6] == pytest.approx(386.2 * 60 / 6.0, rel=0.05)
    # severe: the resonant frames are far above the run's typical 386 Hz level (median
    # 3.4 N m; peaks 280 and 117 N m, 82x and 34x)
    assert band[k_t] > 20 * np.median(band) and band[k6] > 8 * np.median(band)
    # and the time history shows it: the journal-7 torque max in 3.2-3.6 s (674 N m) is
    # several times its max in 0.5-2.0 s, off resonance (214 N m; 3.2x)
    assert _window_max(car, "journal7.torque", (3.2, 3.6))[0] > 2.5 * _window_max(
        car, "journal7.torque", (0.5, 2.0))[0]
    # the frequency of the resonant response, from a zero-padded spectrum of the passage
    # 3.2-3.6 s (the order-4.5 line sweeps 370-410 Hz there and is amplified most at the
    # mode; measured 388.5 Hz): within 1.5 % of the exact 386.2 Hz root
    sel = (car.t > 3.2) & (car.t <= 3.6)
    f, a = sim.solver.spectrum(j7[sel], dt, nfft=1 << 16)
    w = (f > 300) & (f < 500)
    assert f[w][np.argmax(a[w])] == pytest.approx(386.2, rel=0.015)


def test_fig10_clutch_torque_oscillates_at_the_first_system_frequency(car, sim):
    """Fig. 10: the coupling torque is an attenuated sinusoid at ~2.1 Hz, smaller than Fig. 9."""
    dt = car.output_step
    x = car["clutch.torque"]
    f, a = sim.solver.spectrum(x, dt, nfft=1 << 20)   # 4.2 s: 0.24 Hz bins, zero padded
    low = (f > 0.5) & (f < 50.0)
    f_peak = f[low][np.argmax(a[low])]
    # measured 2.098 Hz; the first mode is 2.100 Hz. Half a bin of the 4.2 s record
    # is 0.12 Hz: tolerance 0.1 Hz
    assert f_peak == pytest.approx(2.1, abs=0.1)
    # dominant: the 2.1 Hz line (44.1 N m) beats everything else between 5 Hz and 1 kHz
    # (largest 1.04 N m) by far: require 10x
    others = (f > 5.0) & (f < 1000.0)
    assert a[low].max() > 10 * a[others].max()
    # attenuated: the swing in the first second is larger than in the last (167 vs 80 N m)
    first, last = _sel(car, (0.1, 1.1)), _sel(car, (3.2, 4.2))
    assert np.ptp(x[first]) > np.ptp(x[last])
    # small extremes compared with journal 7 (measured 181 vs 689 N m)
    assert car.stats("clutch.torque").max < 0.35 * car.stats("journal7.torque").max
