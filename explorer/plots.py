"""Plot builders: pure functions ``Result -> plotly Figure`` (no server, no threads).

Every figure uses plain ``Scatter`` traces (``Scattergl`` drops software-WebGL pages to a
few frames per second) and ``template="none"`` (cheaper to serialise), and every trace is
decimated to at most ``2 * buckets`` points with :func:`explorer.decimate.min_max` and sent
as float32 (plotly.py base64-encodes typed arrays: 4 bytes a value instead of 8, about 12 kB
instead of 20 kB per 1000-point trace; 7 significant digits are more than a plot shows).

A *baseline* is a second result (the pinned one) drawn under the current one in grey.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np
import plotly.graph_objects as go

from .decimate import DEFAULT_BUCKETS, min_max

CURRENT_COLOR = "#1f5fbf"
BASELINE_COLOR = "#e07b00"
MODE_COLOR = "#2a9d3a"
PLOT_HEIGHT = 260
"""Height of each figure in the control panel [px]."""


@dataclass(frozen=True)
class Trace:
    """A decimated curve ready to draw."""

    x: np.ndarray
    y: np.ndarray
    name: str
    color: str
    width: float = 1.2


def signal_trace(
    result: Any, signal: str, *, name: str, color: str, buckets: int = DEFAULT_BUCKETS
) -> Trace:
    """The decimated history of ``result[signal]`` versus time [s].

    Uses ``result.envelope(signal)`` (extremes between output samples) when the result
    offers it for this signal, so impact peaks are never lost.
    """
    t = np.asarray(result.t)
    y = np.asarray(result[signal])
    env = _envelope(result, signal)
    x, yd = min_max(t, y, buckets=buckets, envelope=env)
    return Trace(x, yd, name, color)


def _envelope(result: Any, signal: str) -> tuple[np.ndarray, np.ndarray] | None:
    fn = getattr(result, "envelope", None)
    if fn is None:
        return None
    try:
        lo, hi = fn(signal)
    except Exception:  # not every signal has an envelope
        return None
    lo, hi = np.asarray(lo), np.asarray(hi)
    if lo.shape != np.shape(result.t) or hi.shape != lo.shape:
        return None
    return lo, hi


def _figure(traces: Sequence[Trace], *, title: str, xaxis: dict, yaxis: dict,
            meta: dict | None = None, **layout: Any) -> go.Figure:
    """One figure from its traces, the layout given as a whole (``update_layout`` costs
    about 10x more than building the layout at once)."""
    data = [
        go.Scatter(
            x=_wire(tr.x), y=_wire(tr.y), name=tr.name, mode="lines",
            line=dict(color=tr.color, width=tr.width), hoverinfo="x+y+name",
        )
        for tr in traces
    ]
    layout = dict(
        template="none",
        title=dict(text=title, font=dict(size=13), x=0.02, y=0.97),
        height=PLOT_HEIGHT,
        margin=dict(l=58, r=12, t=30, b=36),
        showlegend=len(traces) > 1,
        legend=dict(orientation="h", x=1, xanchor="right", y=1.12, font=dict(size=10)),
        xaxis=dict(showgrid=True, zeroline=False, **xaxis),
        yaxis=dict(showgrid=True, zeroline=True, **yaxis),
        uirevision=title,
        **layout,
    )
    if meta is not None:
        layout["meta"] = meta
    return go.Figure(data=data, layout=layout)


def _wire(v: np.ndarray) -> np.ndarray:
    """Plot data as sent to the page: float32 where the values fit (finite, in range)."""
    v = np.asarray(v)
    if v.dtype == np.float32 or v.size == 0:
        return v
    if np.all(np.abs(v[np.isfinite(v)]) < 1e37):
        return v.astype(np.float32)
    return v


def _time_axis(duration: float | None) -> dict:
    axis: dict = {"title": dict(text="time [s]", standoff=4)}
    if duration:
        axis["range"] = [0.0, float(duration)]
    return axis


def torque_figure(
    result: Any,
    element: str,
    *,
    baseline: Any | None = None,
    duration: float | None = None,
    buckets: int = DEFAULT_BUCKETS,
    meta: dict | None = None,
) -> go.Figure:
    """Torque of one element [N m] versus time [s].

    Args:
        result: the current Result (possibly partial: covers ``[0, result.t[-1]]``).
        element: shaft (mid-span torque), spring, coupling, gear or joint name.
        baseline: pinned Result drawn underneath, or None.
        duration: full simulated time [s]; fixes the time axis so a partial result fills
            in from the left.
        meta: free data stored in ``layout.meta`` (the explorer puts the generation there).
    """
    signal = f"{element}.torque"
    traces = []
    if baseline is not None:
        traces.append(signal_trace(baseline, signal, name="baseline", color=BASELINE_COLOR,
                                   buckets=buckets))
    traces.append(signal_trace(result, signal, name="current", color=CURRENT_COLOR,
                               buckets=buckets))
    return _figure(traces, title=f"{element}: torque [N m]", xaxis=_time_axis(duration),
                   yaxis={"title": dict(text="T [N m]", standoff=4)}, meta=meta)


def acceleration_figure(
    result: Any,
    body: str,
    *,
    baseline: Any | None = None,
    duration: float | None = None,
    buckets: int = DEFAULT_BUCKETS,
    meta: dict | None = None,
) -> go.Figure:
    """Angular acceleration of one body [rad/s^2] versus time [s]."""
    signal = f"{body}.acceleration"
    traces = []
    if baseline is not None:
        traces.append(signal_trace(baseline, signal, name="baseline", color=BASELINE_COLOR,
                                   buckets=buckets))
    traces.append(signal_trace(result, signal, name="current", color=CURRENT_COLOR,
                               buckets=buckets))
    return _figure(traces, title=f"{body}: angular acceleration [rad/s²]",
                   xaxis=_time_axis(duration),
                   yaxis={"title": dict(text="ε [rad/s²]", standoff=4)}, meta=meta)


# --------------------------------------------------------------------------------------
# spectrum


def hann_spectrum(signal: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Hann-windowed one-sided amplitude spectrum (fallback for ``solver.spectrum``).

    Returns:
        ``(f [Hz], amplitude)``, amplitude in the signal's unit (a sine of amplitude A
        shows a peak of about A).
    """
    y = np.asarray(signal, dtype=float)
    n = y.size
    if n < 2:
        return np.zeros(1), np.zeros(1)
    w = np.hanning(n)
    amp = np.abs(np.fft.rfft((y - y.mean()) * w)) * 2.0 / w.sum()
    return np.fft.rfftfreq(n, dt), amp


def fast_length(n: int) -> int:
    """A fast FFT length >= n (5-smooth): an output of 100001 samples would take 30x longer."""
    try:
        from scipy.fft import next_fast_len

        return int(next_fast_len(n, real=True))
    except ImportError:  # pragma: no cover - scipy is a test dependency
        return 1 << (n - 1).bit_length()


def default_spectrum() -> Callable[[np.ndarray, float], tuple[np.ndarray, np.ndarray]]:
    """``solver.spectrum`` (Hann window, mean removed, fast zero-padded length) when it
    exists, else :func:`hann_spectrum`."""
    try:
        import solver

        solver_spectrum = solver.spectrum
    except (ImportError, AttributeError):
        return hann_spectrum

    def spectrum(signal: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        n = len(signal)
        if n < 2:
            return hann_spectrum(signal, dt)
        return solver_spectrum(signal, dt, detrend="mean", nfft=fast_length(n))

    return spectrum


def _output_step(result: Any) -> float:
    dt = getattr(result, "output_step", None)
    if dt:
        return float(dt)
    t = np.asarray(result.t)
    return float(t[1] - t[0]) if t.size > 1 else 1.0


def spectrum_trace(
    result: Any, signal: str, *, name: str, color: str, spectrum: Callable | None = None,
    buckets: int = DEFAULT_BUCKETS,
) -> Trace:
    """Decimated amplitude spectrum of ``result[signal]`` [Hz]."""
    spectrum = spectrum or default_spectrum()
    f, amp = spectrum(np.asarray(result[signal]), _output_step(result))
    f, amp = np.asarray(f), np.asarray(amp)
    if f.size > 1:  # drop DC (the mean torque dwarfs the vibration)
        f, amp = f[1:], amp[1:]
    x, y = min_max(f, amp, buckets=buckets)
    return Trace(x, y, name, color)


def spectrum_figure(
    result: Any,
    element: str,
    *,
    baseline: Any | None = None,
    log_amplitude: bool = True,
    natural_frequencies: Sequence[float] = (),
    max_frequency: float | None = None,
    spectrum: Callable | None = None,
    buckets: int = DEFAULT_BUCKETS,
    meta: dict | None = None,
) -> go.Figure:
    """Amplitude spectrum of an element's torque [N m] versus frequency [Hz].

    Args:
        log_amplitude: logarithmic amplitude axis.
        natural_frequencies: undamped natural frequencies [Hz], drawn as dashed lines.
        max_frequency: upper end of the frequency axis [Hz] (default: Nyquist).
        spectrum: ``(signal, dt) -> (f, amp)``, default ``solver.spectrum``.
    """
    signal = f"{element}.torque"
    traces = []
    if baseline is not None:
        traces.append(spectrum_trace(baseline, signal, name="baseline", color=BASELINE_COLOR,
                                     spectrum=spectrum, buckets=buckets))
    traces.append(spectrum_trace(result, signal, name="current", color=CURRENT_COLOR,
                                 spectrum=spectrum, buckets=buckets))
    xaxis: dict = {"title": dict(text="frequency [Hz]", standoff=4)}
    if max_frequency:
        xaxis["range"] = [0.0, float(max_frequency)]
    yaxis: dict = {"title": dict(text="amplitude [N m]", standoff=4)}
    if log_amplitude:
        yaxis["type"] = "log"
        yaxis["exponentformat"] = "power"
    top = max_frequency or max((float(tr.x[-1]) for tr in traces if tr.x.size), default=0.0)
    marked = [f for f in natural_frequencies if np.isfinite(f) and 0 < f <= top]
    shapes = [
        dict(type="line", xref="x", yref="paper", x0=f, x1=f, y0=0, y1=1,
             line=dict(color=MODE_COLOR, width=1, dash="dot"))
        for f in marked
    ]
    annotations = []
    last = -np.inf
    for i, f in enumerate(marked):  # label a line only if it is clear of the previous label
        if f - last >= 0.03 * top:
            annotations.append(dict(x=f, y=1, xref="x", yref="paper", text=f"f{i + 1}",
                                    showarrow=False, font=dict(size=9, color=MODE_COLOR),
                                    yanchor="bottom"))
            last = f
    return _figure(traces, title=f"{element}: torque spectrum", xaxis=xaxis, yaxis=yaxis,
                   meta=meta, shapes=shapes, annotations=annotations)


def empty_figure(title: str, message: str = "computing…") -> go.Figure:
    """A placeholder figure (before the first result)."""
    return _figure([], title=title, xaxis={}, yaxis={},
                   annotations=[dict(text=message, x=0.5, y=0.5, xref="paper", yref="paper",
                                     showarrow=False)])
