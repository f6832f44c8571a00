"""What the tabs that make their own figures share (the mathematics tabs, with
``bokeh.plotting``; the run figures are :mod:`app.figures.plots`): the state colours and labels
(from the one Okabe-Ito palette, :mod:`app.figures.specs`), a figure factory, min-max decimation
to a few hundred points, gaps at outages, and the CSS of a row of figures.

No Panel here but :func:`figure_pane`; nothing of the engine: the tabs compute the series.
"""

from __future__ import annotations

import numpy as np

from .download import with_download
from .specs import OKABE_ITO

__all__ = ["OKABE_ITO", "POINTS", "ROW_CSS", "STATE_COLORS", "STATE_LABELS", "break_gaps", "decimate",
           "envelope", "figure_for", "figure_pane", "line_cols", "outage_cols"]

#: One colour per state ``[x, v, b1, theta, b2]`` (the palette is :data:`app.figures.specs.OKABE_ITO`,
#: the one every figure of the dashboard draws from).
STATE_COLORS = (OKABE_ITO["blue"], OKABE_ITO["orange"], OKABE_ITO["bluish green"],
                OKABE_ITO["vermillion"], OKABE_ITO["reddish purple"])
#: State labels with units.
STATE_LABELS = ("x (m)", "v (m/s)", "b1 (m/s²)", "θ (rad)", "b2 (rad/s)")

#: Points per line sent to the browser (min-max: the first, lowest and highest sample of each of
#: POINTS/2 bins, so a 1170 px figure gets a bin every ~4 px and loses no extreme). Fewer points
#: than the run figures' lines (:data:`app.figures.downsample.LINE_POINTS`): chromium rasterizes a
#: noisy series' zig-zag at its compositor commit, and a tab of three such figures repaints
#: markedly sooner with 600 points than with 1500.
POINTS = 600


def decimate(n: int, y: np.ndarray | None = None, points: int = POINTS) -> np.ndarray:
    """Indices of at most ``~points`` samples out of ``n``: every sample when ``n`` is small,
    else the first, the minimum and the maximum of ``y`` in each bin (the shape survives)."""
    if n <= points:
        return np.arange(n)
    bins = max(1, points // 2)
    width = -(-n // bins)
    if y is None:
        return np.unique(np.r_[np.arange(0, n, max(1, n // points)), n - 1])
    pad = np.full(bins * width, np.nan)
    pad[:n] = y
    blk = pad.reshape(bins, width)
    with np.errstate(invalid="ignore"):
        lo = np.nanargmin(np.where(np.isnan(blk), np.inf, blk), axis=1)
        hi = np.nanargmax(np.where(np.isnan(blk), -np.inf, blk), axis=1)
    base = np.arange(bins) * width
    idx = np.unique(np.r_[0, base + lo, base + hi, n - 1])
    return idx[idx < n]


def break_gaps(cols: dict[str, np.ndarray], factor: float = 1.5) -> dict[str, np.ndarray]:
    """``cols`` (a ``t`` column and others) with a NaN row after every step of ``t`` longer than
    ``factor`` times the median step, so a line or band is not drawn across an outage."""
    t = np.asarray(cols["t"])
    if t.shape[0] < 3:
        return cols
    dt = np.diff(t)
    cut = np.flatnonzero(dt > factor * np.median(dt)) + 1
    if cut.size == 0:
        return cols
    return {k: np.insert(np.asarray(v, dtype=np.float32), cut, np.nan) for k, v in cols.items()}


def line_cols(t: np.ndarray, y: np.ndarray, points: int = POINTS) -> dict[str, np.ndarray]:
    """Columns ``{t, y}`` of a decimated line, float32."""
    idx = decimate(y.shape[0], y, points)
    return {"t": np.asarray(t)[idx].astype(np.float32), "y": np.asarray(y)[idx].astype(np.float32)}


def envelope(t: np.ndarray, lo: np.ndarray, hi: np.ndarray, bins: int = POINTS // 3
             ) -> dict[str, np.ndarray]:
    """Columns ``{t, lo, hi}`` of a band, as the per-bin minimum of ``lo`` and maximum of ``hi``
    (nothing of the band is lost however long the run)."""
    n = lo.shape[0]
    if n <= 2 * bins:
        return {"t": np.asarray(t, np.float32), "lo": lo.astype(np.float32), "hi": hi.astype(np.float32)}
    width = -(-n // bins)
    pad = bins * width - n
    lo_b = np.r_[lo, np.full(pad, lo[-1])].reshape(bins, width).min(axis=1)
    hi_b = np.r_[hi, np.full(pad, hi[-1])].reshape(bins, width).max(axis=1)
    tt = np.asarray(t)[np.minimum(np.arange(bins) * width, n - 1)]
    tt = np.r_[tt, t[-1]]
    return {"t": tt.astype(np.float32), "lo": np.r_[lo_b, lo[-1]].astype(np.float32),
            "hi": np.r_[hi_b, hi[-1]].astype(np.float32)}


def outage_cols(outages) -> dict[str, list]:
    """Columns ``{x0, x1}`` of a ``vstrip`` glyph shading each outage window."""
    win = list(outages)
    return {"x0": [float(a) for a, _ in win], "x1": [float(b) for _, b in win]}


def figure_for(title: str, y_label: str, x_label: str = "t (s)", y_log: bool = False,
               height: int = 240, x_range=None):
    """A titled, width-filling Bokeh figure with units on both axes, a hover tool and the
    download action (:func:`app.figures.download.download_tool`)."""
    from bokeh.plotting import figure

    kw = {"x_range": x_range} if x_range is not None else {}
    f = figure(title=title, height=height, sizing_mode="stretch_width", y_axis_type="log" if y_log else
               "linear", x_axis_label=x_label, y_axis_label=y_label,
               tools="pan,wheel_zoom,box_zoom,reset,hover", toolbar_location="above", **kw)
    f.title.text_font_size = "12px"  # as the figures of app.figures.plots; 12pt widened a phone page
    return with_download(f)  # PNG, SVG and the data drawn as CSV (app.figures.download)


#: A row of figures: it wraps; a figure takes about a third of a laptop's row, and the full
#: width (one per row) below 900 px. (A figure is the row's own child: pn.pane.Bokeh puts the
#: figure model itself into the row, so the rule is the row's, not the figure's. The figures
#: are ``bokeh.models.Plot`` (class ``bk-Plot``; ``bk-Figure`` for ``bokeh.plotting.figure``).)
ROW_CSS = """
:host { flex-wrap: wrap !important; }
.bk-Figure, .bk-Plot { flex: 1 1 320px !important; min-width: 0 !important; }
@media (max-width: 900px) {
  .bk-Figure, .bk-Plot { flex: 1 1 100% !important; width: 100% !important; }
}
"""


def figure_pane(fig):
    """A Bokeh figure as a pane of a row styled by :data:`ROW_CSS`."""
    import panel as pn

    return pn.pane.Bokeh(fig, sizing_mode="stretch_width", margin=(2, 4))
