"""Downsampling of the series the dashboard's figures draw (no Bokeh here).

Lines by min-max + LTTB (:class:`tsdownsample.MinMaxLTTBDownsampler`, at most
:data:`LINE_POINTS` points), uncertainty bands by a per-bin envelope (min of the lower edge,
max of the upper edge, :data:`BAND_BINS` bins), so a 1e6-step run sends as many points as the
lab's. Columns are float32 (half the bytes; plenty for a plot and its hover).
:func:`empty_columns` gives the columns of a source with nothing to draw.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from tsdownsample import MinMaxLTTBDownsampler

__all__ = ["BAND_BINS", "LINE_POINTS", "band", "empty_columns", "line", "line_indices"]

#: Largest number of points of one line sent to the browser.
LINE_POINTS = 1200
#: Number of bins of an uncertainty band's envelope (two points per bin).
BAND_BINS = 400

_DOWNSAMPLER = MinMaxLTTBDownsampler()


def line_indices(t: np.ndarray | None, y: np.ndarray, n: int = LINE_POINTS) -> np.ndarray:
    """Indices of at most ``n`` samples of ``(t, y)`` that keep its shape (min-max + LTTB).

    ``t=None`` means a uniform time grid (the IMU's): the downsampler then works on the
    sample index, which picks the same points and is faster. Non-finite samples are kept
    out of the downsampler; short series come back whole.
    """
    N = y.shape[0]
    if N <= n:
        return np.arange(N)
    if not np.isfinite(np.sum(y)):  # one cheap pass; the slow path only for nan/inf/overflow
        ok = np.flatnonzero(np.isfinite(y))
        if ok.size <= n:
            return ok
        return ok[line_indices(None if t is None else t[ok], np.ascontiguousarray(y[ok]), n)]
    y = np.ascontiguousarray(y)
    if t is None:
        return np.asarray(_DOWNSAMPLER.downsample(y, n_out=n), dtype=np.int64)
    return np.asarray(_DOWNSAMPLER.downsample(np.ascontiguousarray(t), y, n_out=n), dtype=np.int64)


def _uniform(t: np.ndarray) -> bool:
    """Whether ``t`` is (to rounding) an evenly spaced grid, so index-based downsampling is exact."""
    n = t.shape[0]
    if n < 3:
        return True
    dt = (t[-1] - t[0]) / (n - 1)
    mid = n // 2
    return dt > 0 and abs(t[mid] - (t[0] + mid * dt)) <= 1e-6 * dt and abs(t[1] - t[0] - dt) <= 1e-6 * dt


def line(t: np.ndarray, y: np.ndarray, n: int = LINE_POINTS, uniform: bool | None = None
         ) -> dict[str, np.ndarray]:
    """Columns ``{t, y}`` of a downsampled line, as float32 (plotting only: ~7 digits).

    ``uniform`` says ``t`` is evenly spaced (``None``: checked).
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if uniform is None:
        uniform = _uniform(t)
    idx = line_indices(None if uniform else t, y, n)
    return {"t": t[idx].astype(np.float32), "y": y[idx].astype(np.float32)}


@njit(cache=True, nogil=True)
def _envelope_kernel(center, var, factor, k, lo, hi):  # pragma: no cover - compiled
    n = var.shape[0]
    for b in range(lo.shape[0]):
        i0 = b * k
        i1 = min(i0 + k, n)
        mn = np.inf
        mx = -np.inf
        for i in range(i0, i1):
            c = center[i] if center.shape[0] else 0.0
            d = factor * np.sqrt(var[i])
            if c - d < mn:
                mn = c - d
            if c + d > mx:
                mx = c + d
        lo[b] = mn
        hi[b] = mx


def band(t: np.ndarray, center: np.ndarray | None, var: np.ndarray, factor: float = 2.0,
         bins: int = BAND_BINS) -> dict[str, np.ndarray]:
    """Columns ``{t, lo, hi}`` of the band ``center -+ factor * sqrt(var)`` as a per-bin envelope.

    ``var`` is the variance (e.g. a strided view ``P[:, i, i]``: no sigma array is made);
    ``center=None`` is a band around zero (an error band). Each bin becomes two points (its
    first and last time) carrying the bin's minimum of the lower edge and maximum of the upper
    edge: the band drawn always contains the full-resolution one. One compiled pass, no
    temporaries; float32 output.
    """
    t = np.asarray(t, dtype=float)
    var = np.asarray(var, dtype=float)
    N = t.shape[0]
    if N <= 2 * bins:
        c = np.zeros(N) if center is None else np.asarray(center, dtype=float)
        d = factor * np.sqrt(var)
        return {"t": t.astype(np.float32), "lo": (c - d).astype(np.float32),
                "hi": (c + d).astype(np.float32)}
    k = -(-N // bins)
    nb = -(-N // k)
    lo, hi = np.empty(nb), np.empty(nb)
    c = np.empty(0) if center is None else np.asarray(center, dtype=float)
    _envelope_kernel(c, var, float(factor), k, lo, hi)
    first = np.arange(nb) * k
    last = np.minimum(first + k, N) - 1
    out_t = np.column_stack([t[first], t[last]]).ravel()
    return {"t": out_t.astype(np.float32), "lo": np.repeat(lo, 2).astype(np.float32),
            "hi": np.repeat(hi, 2).astype(np.float32)}


def empty_columns(kind: str) -> dict[str, np.ndarray]:
    """The columns of a source with nothing to draw: ``{t, lo, hi}`` for ``kind="band"``,
    ``{t, y}`` otherwise (float32, length 0)."""
    cols = ("t", "lo", "hi") if kind == "band" else ("t", "y")
    return {c: np.zeros(0, dtype=np.float32) for c in cols}
