"""Decimate a time history to what a screen can show, without losing peaks.

A plot a few hundred pixels wide cannot show 100 000 samples; sending them all costs wire
time and browser time. :func:`min_max` keeps, for every horizontal pixel bucket, the
smallest and the largest value in it (in the order they occur), so a tooth impact that
lasts one sample still reaches its full height on screen.
"""

from __future__ import annotations

import numpy as np

DEFAULT_BUCKETS = 800
"""Pixel buckets of a plot in the control panel (about its width in device pixels)."""


def min_max(
    x: np.ndarray,
    y: np.ndarray,
    *,
    buckets: int = DEFAULT_BUCKETS,
    envelope: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Min/max decimation of ``y(x)`` to at most ``2 * buckets`` points.

    Args:
        x: abscissa, increasing, shape (n,) (time [s] or frequency [Hz]).
        y: ordinate, shape (n,).
        buckets: number of equal-count buckets (about the plot width in pixels).
        envelope: optional ``(lo, hi)`` arrays of shape (n,): the extremes of the signal
            inside each output interval at the full integration rate
            (``Result.envelope``). When given, bucket extremes are taken from them, so
            peaks between output samples survive too.

    Returns:
        ``(xd, yd)``: at most ``2 * buckets`` points; each bucket contributes its minimum
        and its maximum, placed at the abscissa where each occurs, in abscissa order.
        Short inputs come back unchanged (or, with an envelope, as lo/hi pairs).
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    n = x.shape[0]
    if y.shape[0] != n:
        raise ValueError(f"x and y differ in length: {n} vs {y.shape[0]}")
    if buckets < 1:
        raise ValueError(f"buckets must be >= 1, got {buckets}")
    lo, hi = (y, y) if envelope is None else (np.asarray(envelope[0]), np.asarray(envelope[1]))
    if n <= buckets:
        if envelope is None:
            return x, y
        return _interleave(x, x, lo, hi, np.ones(n, dtype=bool))
    edges = np.linspace(0, n, buckets + 1).astype(np.int64)[:-1]
    edges = np.unique(edges)
    i_min = _arg_reduce(lo, edges, np.minimum)
    i_max = _arg_reduce(hi, edges, np.maximum)
    min_first = i_min <= i_max
    return _interleave(x[i_min], x[i_max], lo[i_min], hi[i_max], min_first)


def _arg_reduce(v: np.ndarray, edges: np.ndarray, ufunc: np.ufunc) -> np.ndarray:
    """Index of the extreme (``ufunc`` = minimum or maximum) of ``v`` in each bucket."""
    extreme = ufunc.reduceat(v, edges)
    bucket = np.repeat(np.arange(edges.size), np.diff(np.append(edges, v.size)))
    hit = v == extreme[bucket]
    # first hit in each bucket: positions of hits, then the first one per bucket
    positions = np.flatnonzero(hit)
    first = np.searchsorted(positions, edges)
    first = np.minimum(first, positions.size - 1)
    return positions[first]


def _interleave(
    x_min: np.ndarray, x_max: np.ndarray, y_min: np.ndarray, y_max: np.ndarray, min_first: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Two points per bucket, the earlier one first."""
    m = x_min.size
    xd = np.empty(2 * m)
    yd = np.empty(2 * m)
    xd[0::2] = np.where(min_first, x_min, x_max)
    xd[1::2] = np.where(min_first, x_max, x_min)
    yd[0::2] = np.where(min_first, y_min, y_max)
    yd[1::2] = np.where(min_first, y_max, y_min)
    return xd, yd
