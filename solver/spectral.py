"""Amplitude spectra, spectrograms and run-up order maps (numpy only).

Conventions:

* :func:`spectrum` is a one-sided **amplitude** spectrum, corrected for the window's coherent
  gain: a sinusoid ``A sin(2 pi f t)`` whose frequency falls on a bin gives a peak of height
  A at f (between bins the Hann window loses at most 15 %, the flat-top window 0.1 %).
  Bin k: ``amplitude_k = c_k |sum_n w_n x_n e^{-2 pi i k n / N}| / sum_n w_n`` with c = 1 at
  DC (and at Nyquist for even N), 2 elsewhere. Frequencies are ``k / (N dt)``.
* ``detrend=True`` removes the least-squares straight line first (a run-up's rising speed or
  angle would otherwise smear low frequencies); ``detrend="mean"`` removes only the mean.
* :func:`spectrogram` applies :func:`spectrum` to overlapping frames; :func:`order_map`
  relabels the frames by the speed of a chosen body so that excitation orders appear as
  straight lines ``f = order x speed / 2 pi`` through the origin and resonances as
  horizontal lines (the paper's Figs. 9 and 12 in time and frequency).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .errors import DrivelineError

__all__ = ["spectrum", "spectrogram", "order_map", "get_window"]

_WINDOWS = ("hann", "hamming", "blackman", "flattop", "rectangular")


def get_window(name: str, n: int) -> np.ndarray:
    """A periodic window of n points: hann, hamming, blackman, flattop or rectangular."""
    if n < 1:
        raise DrivelineError(f"window length {n}: must be >= 1 sample")
    k = np.arange(n) * (2.0 * math.pi / n)
    if name == "hann":
        return 0.5 - 0.5 * np.cos(k)
    if name == "hamming":
        return 0.54 - 0.46 * np.cos(k)
    if name == "blackman":
        return 0.42 - 0.5 * np.cos(k) + 0.08 * np.cos(2 * k)
    if name == "flattop":  # SRS flat top (HFT-like 5 terms, as in common DSP libraries)
        a = (0.21557895, 0.41663158, 0.277263158, 0.083578947, 0.006947368)
        return a[0] - a[1] * np.cos(k) + a[2] * np.cos(2 * k) - a[3] * np.cos(3 * k) + a[4] * np.cos(4 * k)
    if name in ("rectangular", "boxcar", "none"):
        return np.ones(n)
    raise DrivelineError(f"window {name!r}: must be one of {', '.join(_WINDOWS)}")


def _prepare(signal: Sequence[float] | np.ndarray, dt: float) -> np.ndarray:
    x = np.asarray(signal, dtype=float)
    if x.ndim != 1:
        raise DrivelineError(f"signal has shape {x.shape}: must be one-dimensional")
    if not (dt > 0 and math.isfinite(dt)):
        raise DrivelineError(f"dt = {dt!r}: must be > 0 [s]")
    if not np.all(np.isfinite(x)):
        raise DrivelineError("signal contains non-finite values")
    return x


def _detrend(x: np.ndarray, detrend: bool | str) -> np.ndarray:
    if detrend is False or detrend is None or detrend == "none":
        return x
    if detrend == "mean":
        return x - x.mean()
    if detrend is True or detrend == "linear":
        n = len(x)
        if n < 2:
            return x - x.mean()
        t = np.arange(n) - 0.5 * (n - 1)
        slope = np.dot(t, x - x.mean()) / np.dot(t, t)
        return x - x.mean() - slope * t
    raise DrivelineError(f"detrend = {detrend!r}: must be True/'linear', 'mean' or False")


def _amplitude(frame: np.ndarray, w: np.ndarray, nfft: int) -> np.ndarray:
    spec = np.abs(np.fft.rfft(frame * w, n=nfft)) / np.sum(w)
    spec[1:] *= 2.0
    if nfft % 2 == 0:
        spec[-1] *= 0.5  # Nyquist bin appears once
    return spec


def spectrum(signal: Sequence[float] | np.ndarray, dt: float, window: str = "hann",
             detrend: bool | str = True, nfft: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum of a uniformly sampled signal.

    Args:
        signal: samples, spacing dt.
        dt: sample spacing [s].
        window: "hann" (default), "hamming", "blackman", "flattop" (accurate amplitudes
            between bins) or "rectangular".
        detrend: True/"linear" removes a least-squares line, "mean" the mean, False nothing.
        nfft: FFT length (zero padding, >= len(signal)); default len(signal).

    Returns:
        (frequencies [Hz], amplitudes in the signal's unit): a sinusoid of amplitude A on a
        bin gives a peak A (coherent-gain corrected).
    """
    x = _prepare(signal, dt)
    if len(x) < 2:
        raise DrivelineError(f"signal has {len(x)} samples: need at least 2")
    n = len(x)
    nfft = n if nfft is None else int(nfft)
    if nfft < n:
        raise DrivelineError(f"nfft = {nfft}: must be >= the signal length {n}")
    x = _detrend(x, detrend)
    amp = _amplitude(x, get_window(window, n), nfft)
    freqs = np.fft.rfftfreq(nfft, dt)
    return freqs, amp


def spectrogram(signal: Sequence[float] | np.ndarray, dt: float, window_length: float,
                overlap: float = 0.5, window: str = "hann", detrend: bool | str = True,
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Short-time amplitude spectra of a signal (e.g. a run-up torque history).

    Args:
        signal: samples, spacing dt; the first sample is at t = 0.
        dt: sample spacing [s].
        window_length: frame length [s] (rounded to whole samples); the frequency
            resolution is 1 / window_length.
        overlap: fraction of a frame shared with the next, 0 <= overlap < 1.
        window, detrend: as :func:`spectrum`, applied per frame.

    Returns:
        (times [s] of the frame centres, frequencies [Hz], amplitudes of shape
        (len(times), len(frequencies))).
    """
    x = _prepare(signal, dt)
    if not (0.0 <= overlap < 1.0):
        raise DrivelineError(f"overlap = {overlap!r}: must be >= 0 and < 1")
    nseg = int(round(window_length / dt))
    if not (window_length > 0) or nseg < 2:
        raise DrivelineError(f"window_length = {window_length!r} s: must span at least 2 samples (dt = {dt:g} s)")
    if nseg > len(x):
        raise DrivelineError(
            f"window_length = {window_length:g} s ({nseg} samples) is longer than the signal "
            f"({len(x)} samples)"
        )
    hop = max(1, int(round(nseg * (1.0 - overlap))))
    starts = np.arange(0, len(x) - nseg + 1, hop)
    w = get_window(window, nseg)
    amps = np.empty((len(starts), nseg // 2 + 1))
    for i, s in enumerate(starts):
        amps[i] = _amplitude(_detrend(x[s:s + nseg], detrend), w, nseg)
    times = (starts + 0.5 * (nseg - 1)) * dt
    freqs = np.fft.rfftfreq(nseg, dt)
    return times, freqs, amps


def order_map(spectrogram: tuple[np.ndarray, np.ndarray, np.ndarray],
              speed_signal: Sequence[float] | np.ndarray, t: Sequence[float] | np.ndarray,
              orders: Sequence[float] | np.ndarray | None = None,
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Map a run-up spectrogram to the speed of a chosen body.

    Args:
        spectrogram: (times, freqs, amplitudes) from :func:`spectrogram`.
        speed_signal: speed of the reference body [rad/s], sampled at `t`.
        t: sample times of `speed_signal` [s] (ascending).
        orders: optional orders (multiples of the reference speed). If given, the amplitude
            is read (linear interpolation in frequency) at f = order x speed / 2 pi for each
            frame, giving order tracks instead of a frequency axis.

    Returns:
        (speeds [rad/s] at the frame centres, freqs [Hz] (or the orders), amplitudes) with
        the frames sorted by speed (a run-up is usually monotonic already). Plot amplitude
        over (speed, frequency): orders are rays f = q omega / 2 pi, resonances horizontal.
    """
    times, freqs, amps = spectrogram
    times = np.asarray(times, dtype=float)
    freqs = np.asarray(freqs, dtype=float)
    amps = np.asarray(amps, dtype=float)
    t = np.asarray(t, dtype=float)
    w = np.asarray(speed_signal, dtype=float)
    if t.shape != w.shape or t.ndim != 1:
        raise DrivelineError(f"speed_signal {w.shape} and t {t.shape}: must be 1-D of equal length")
    if amps.shape != (len(times), len(freqs)):
        raise DrivelineError("spectrogram: amplitudes must have shape (len(times), len(freqs))")
    speeds = np.interp(times, t, w)
    order = np.argsort(speeds, kind="stable")
    speeds, amps = speeds[order], amps[order]
    if orders is None:
        return speeds, freqs, amps
    q = np.asarray(orders, dtype=float)
    tracks = np.empty((len(speeds), len(q)))
    for i, s in enumerate(speeds):
        tracks[i] = np.interp(q * abs(s) / (2.0 * math.pi), freqs, amps[i], right=np.nan)
    return speeds, q, tracks
