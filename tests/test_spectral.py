"""Spectra, spectrograms and order maps (solver.spectral) against known signals."""

from __future__ import annotations

import numpy as np
import pytest

from solver.errors import DrivelineError
from solver.spectral import get_window, order_map, spectrogram, spectrum


@pytest.mark.parametrize("window", ["hann", "hamming", "blackman", "flattop", "rectangular"])
def test_sinusoid_on_a_bin_gives_its_amplitude(window):
    dt, n = 1e-3, 2000  # 0.5 Hz bins: 50 Hz and 123.5 Hz fall on bins
    t = np.arange(n) * dt
    x = 3.0 * np.sin(2 * np.pi * 50 * t) + 0.7 * np.cos(2 * np.pi * 123.5 * t + 0.3) + 5.0
    f, a = spectrum(x, dt, window=window, detrend="mean")
    assert f[1] - f[0] == pytest.approx(1 / (n * dt))
    # coherent-gain correction is exact on a bin and these periodic windows leak nothing
    # between on-bin tones 147 bins apart: round-off only
    assert a[np.argmin(np.abs(f - 50))] == pytest.approx(3.0, rel=1e-9)
    assert a[np.argmin(np.abs(f - 123.5))] == pytest.approx(0.7, rel=1e-9)
    assert a[0] < 1e-9  # mean removed: no DC
    # a linear detrend also removes the tiny projection of the sinusoid on t (~1e-5 here)
    _, al = spectrum(x, dt, window=window)
    assert al[np.argmin(np.abs(f - 50))] == pytest.approx(3.0, rel=1e-4)


def test_flattop_between_bins_and_hann_scalloping():
    dt, n = 1e-3, 2000
    t = np.arange(n) * dt
    x = 2.0 * np.sin(2 * np.pi * 50.25 * t)  # exactly half a bin off
    _, a = spectrum(x, dt, window="flattop")
    assert a.max() == pytest.approx(2.0, rel=2e-3)  # flat top: < 0.1 % scalloping (+ leakage)
    _, ah = spectrum(x, dt, window="hann")
    # Hann half-bin scalloping loss is 1.42 dB: factor 0.8488
    assert ah.max() == pytest.approx(2.0 * 0.8488, rel=3e-3)


def test_detrend_options_and_dc():
    dt, n = 0.01, 1000
    t = np.arange(n) * dt
    ramp = 10 + 4 * t
    _, a_lin = spectrum(ramp, dt)
    assert np.max(a_lin) < 1e-9
    f, a_none = spectrum(np.full(n, 2.5), dt, detrend=False, window="rectangular")
    assert a_none[0] == pytest.approx(2.5)  # DC counted once
    _, a_mean = spectrum(ramp, dt, detrend="mean")
    assert np.max(a_mean) > 1.0  # the ramp leaks when only the mean is removed
    with pytest.raises(DrivelineError):
        spectrum(ramp, dt, detrend="quadratic")


def test_nyquist_and_padding():
    dt, n = 1.0, 8
    x = np.cos(np.pi * np.arange(n))  # at Nyquist, amplitude 1
    f, a = spectrum(x, dt, window="rectangular", detrend=False)
    assert f[-1] == 0.5 and a[-1] == pytest.approx(1.0)
    f2, a2 = spectrum(x, dt, window="rectangular", detrend=False, nfft=32)
    assert len(f2) == 17
    with pytest.raises(DrivelineError):
        spectrum(x, dt, nfft=4)


def test_windows_are_periodic():
    w = get_window("hann", 8)
    assert w[0] == 0 and w[4] == pytest.approx(1.0)
    with pytest.raises(DrivelineError):
        get_window("kaiser", 8)


def test_bad_input():
    with pytest.raises(DrivelineError):
        spectrum([1.0, 2.0, 3.0], 0.0)
    with pytest.raises(DrivelineError):
        spectrum(np.ones((3, 3)), 0.1)
    with pytest.raises(DrivelineError):
        spectrum([1.0, np.nan, 2.0], 0.1)
    with pytest.raises(DrivelineError):
        spectrogram(np.ones(100), 0.01, window_length=2.0)
    with pytest.raises(DrivelineError):
        spectrogram(np.ones(100), 0.01, window_length=0.2, overlap=1.0)


def run_up(duration=4.0, dt=1e-4, order=4.5, f_res=120.0):
    """A synthetic run-up: speed 100 -> 400 rad/s linearly; an order line of amplitude 1 and
    a fixed 'resonance' tone of amplitude 0.5 at f_res."""
    t = np.arange(int(duration / dt)) * dt
    w0, w1 = 100.0, 400.0
    speed = w0 + (w1 - w0) * t / duration
    angle = w0 * t + 0.5 * (w1 - w0) * t * t / duration
    x = np.sin(order * angle) + 0.5 * np.sin(2 * np.pi * f_res * t)
    return t, dt, speed, x


def test_spectrogram_tracks_a_chirp():
    t, dt, speed, x = run_up()
    times, freqs, amps = spectrogram(x, dt, window_length=0.2, overlap=0.5)
    assert amps.shape == (len(times), len(freqs))
    assert freqs[1] - freqs[0] == pytest.approx(5.0)
    assert times[0] == pytest.approx(0.5 * (2000 - 1) * dt)
    assert np.all(np.diff(times) == pytest.approx(0.1))
    inst = 4.5 * np.interp(times, t, speed) / (2 * np.pi)
    for i in range(len(times)):
        spectrum_i = amps[i].copy()
        spectrum_i[np.abs(freqs - 120.0) < 15] = 0  # hide the fixed tone
        peak = freqs[np.argmax(spectrum_i)]
        # the order line sweeps 2.7 Hz per frame: peak within one bin (5 Hz) of its centre value
        if abs(inst[i] - 120.0) > 20:
            assert abs(peak - inst[i]) <= 5.0
            assert spectrum_i.max() == pytest.approx(1.0, rel=0.2)  # Hann scalloping <= 15 %


def test_order_map_shows_the_order_line_and_the_fixed_tone():
    t, dt, speed, x = run_up()
    sg = spectrogram(x, dt, window_length=0.2, overlap=0.75)
    speeds, freqs, amps = order_map(sg, speed, t)
    assert np.all(np.diff(speeds) > 0)
    np.testing.assert_allclose(speeds, np.interp(sg[0], t, speed))
    # order tracks: order 4.5 stays near amplitude 1 over the run-up, order 3 stays small
    sp, q, tracks = order_map(sg, speed, t, orders=[3.0, 4.5])
    away = np.abs(4.5 * sp / (2 * np.pi) - 120) > 20
    assert np.all(tracks[away, 1] > 0.8)
    assert np.all(tracks[np.abs(3.0 * sp / (2 * np.pi) - 120) > 20, 0] < 0.05)
    # the fixed 120 Hz tone is a horizontal line: present in every frame (except where the
    # order line passes through it and the two interfere)
    k = np.argmin(np.abs(freqs - 120))
    assert np.all(amps[away, k] == pytest.approx(0.5, rel=0.02))
    with pytest.raises(DrivelineError):
        order_map(sg, speed[:-1], t)
