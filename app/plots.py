"""The dashboard's Bokeh figures: made once per session, updated in place.

Every figure shares one time axis (a single ``DataRange1d``), has a hover tool and a
legend whose entries hide their lines when clicked, and carries units on both axes.
The data reach the browser downsampled: lines by min-max + LTTB
(:class:`tsdownsample.MinMaxLTTBDownsampler`, at most :data:`LINE_POINTS` points),
uncertainty bands by a per-bin envelope (min of the lower edge, max of the upper edge,
:data:`BAND_BINS` bins), so a 1e6-step run sends as many points as the lab's. Columns are
float32 (half the bytes; plenty for a plot and its hover).

Sources are made for every figure when the session opens; a figure itself only when its
tab is first shown (:meth:`Figures.figure`).

The plot code knows nothing of the engine: :func:`line` and :func:`band` turn arrays into
columns, and :meth:`Figures.update` swaps a ``{source key: columns}`` dict into the
``ColumnDataSource`` objects (named ``src_<key>``).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np
from bokeh.models import (
    BoxAnnotation,
    ColumnDataSource,
    DataRange1d,
    HoverTool,
    Span,
)
from bokeh.plotting import figure
from numba import njit
from tsdownsample import MinMaxLTTBDownsampler

__all__ = ["BAND_BINS", "LINE_POINTS", "Figures", "band", "line", "line_indices"]

#: Largest number of points of one line sent to the browser.
LINE_POINTS = 1200
#: Number of bins of an uncertainty band's envelope (two points per bin).
BAND_BINS = 400

_DOWNSAMPLER = MinMaxLTTBDownsampler()

TRUTH = "#222222"
EST = "#1f77b4"
BAND = "#1f77b4"
MEAS = "#ff7f0e"
INS = "#d62728"
ALT = "#2ca02c"
STATE_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd")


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
    temporaries (1e6 samples: about 2 ms); float32 output.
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


def _empty(kind: str) -> dict[str, np.ndarray]:
    cols = ("t", "lo", "hi") if kind == "band" else ("t", "y")
    return {c: np.zeros(0, dtype=np.float32) for c in cols}


@dataclass
class Glyph:
    """One drawn series: ``kind`` is "line", "dash", "scatter" or "band"."""

    kind: str
    source: str
    label: str
    color: str
    alpha: float = 1.0
    width: float = 1.5


@dataclass
class Spec:
    """A figure: its key, title, y-axis label and glyphs."""

    key: str
    title: str
    ylabel: str
    unit: str
    glyphs: list[Glyph]
    y_log: bool = False
    spans: tuple[float, ...] = ()
    height: int = 210


def _est_glyphs(state: str, unit: str) -> list[Glyph]:
    return [Glyph("band", f"band_{state}", "estimate +-2 sigma", BAND, 0.18),
            Glyph("line", state, "true", TRUTH, 0.9, 1.2),
            Glyph("line", f"est_{state}", "estimate", EST, 1.0, 1.6)]


def _err_glyphs(state: str) -> list[Glyph]:
    return [Glyph("band", f"eband_{state}", "+-2 sigma (filter)", BAND, 0.2),
            Glyph("line", f"err_{state}", "estimate - true", EST, 1.0, 1.2)]


def specs(nees_bounds: tuple[float, float], nis_bounds: tuple[float, float]) -> list[Spec]:
    """All figures of the dashboard, in the order the layout uses them."""
    S = Spec
    G = Glyph
    return [
        # --- truth and sensors (lab figures 1-5) -------------------------------
        S("fig1_a", "Fig. 1: true acceleration a", "a (m/s^2)", "m/s^2", [G("line", "a", "a", TRUTH)]),
        S("fig1_omega", "Fig. 1: true angular rate omega", "omega (rad/s)", "rad/s",
          [G("line", "omega", "omega", TRUTH)]),
        S("fig2_x", "Fig. 2: true position x", "x (m)", "m", [G("line", "x", "x", TRUTH)]),
        S("fig2_v", "Fig. 2: true velocity v", "v (m/s)", "m/s", [G("line", "v", "v", TRUTH)]),
        S("fig2_theta", "Fig. 2: true angle theta", "theta (rad)", "rad",
          [G("line", "theta", "theta", TRUTH)]),
        S("fig3_b1", "Fig. 3: accelerometer bias b1 (Gauss-Markov)", "b1 (m/s^2)", "m/s^2",
          [G("line", "b1", "b1", STATE_COLORS[2])]),
        S("fig3_b2", "Fig. 3: gyro bias b2 (Gauss-Markov)", "b2 (rad/s)", "rad/s",
          [G("line", "b2", "b2", STATE_COLORS[4])]),
        S("fig4_a", "Fig. 4: measured vs true acceleration", "a (m/s^2)", "m/s^2",
          [G("line", "a_m", "IMU a_m", MEAS, 0.6, 1.0), G("line", "a", "true a", TRUTH, 1.0, 1.6)]),
        S("fig4_x", "Fig. 4: position aiding vs true position", "x (m)", "m",
          [G("scatter", "y_x", "aiding y1", MEAS, 0.6), G("line", "x", "true x", TRUTH, 1.0, 1.4)]),
        S("fig5_omega", "Fig. 5: measured vs true angular rate", "omega (rad/s)", "rad/s",
          [G("line", "omega_m", "gyro omega_m", MEAS, 0.6, 1.0),
           G("line", "omega", "true omega", TRUTH, 1.0, 1.6)]),
        S("fig5_theta", "Fig. 5: angle aiding vs true angle", "theta (rad)", "rad",
          [G("scatter", "y_theta", "aiding y2", MEAS, 0.6),
           G("line", "theta", "true theta", TRUTH, 1.0, 1.4)]),
        # --- estimates (lab figures 6-9) ----------------------------------------
        S("est_x", "Fig. 6/8: estimated vs true position x", "x (m)", "m", _est_glyphs("x", "m")),
        S("est_v", "Fig. 6/8: estimated vs true velocity v", "v (m/s)", "m/s", _est_glyphs("v", "m/s")),
        S("est_theta", "Fig. 6/8: estimated vs true angle theta", "theta (rad)", "rad",
          _est_glyphs("theta", "rad")),
        S("est_b1", "Fig. 7/9: estimated vs true accelerometer bias b1", "b1 (m/s^2)", "m/s^2",
          _est_glyphs("b1", "m/s^2")),
        S("est_b2", "Fig. 7/9: estimated vs true gyro bias b2", "b2 (rad/s)", "rad/s",
          _est_glyphs("b2", "rad/s")),
        # --- errors and consistency ------------------------------------------------
        S("err_x", "Position error", "x error (m)", "m", _err_glyphs("x")),
        S("err_v", "Velocity error", "v error (m/s)", "m/s", _err_glyphs("v")),
        S("err_theta", "Angle error", "theta error (rad)", "rad", _err_glyphs("theta")),
        S("err_b1", "Accelerometer bias error", "b1 error (m/s^2)", "m/s^2", _err_glyphs("b1")),
        S("err_b2", "Gyro bias error", "b2 error (rad/s)", "rad/s", _err_glyphs("b2")),
        S("nees", "NEES (5 states) with its 95% chi-square band", "NEES (-)", "",
          [G("line", "nees", "NEES", EST, 0.8, 1.0)], y_log=True, spans=nees_bounds),
        S("nis", "NIS (2 measurements) with its 95% chi-square band", "NIS (-)", "",
          [G("scatter", "nis", "NIS", ALT, 0.6)], y_log=True, spans=nis_bounds),
        # --- free INS drift ---------------------------------------------------------
        S("ins_x", "Free INS vs Kalman filter: position error", "x error (m)", "m",
          [G("band", "eband_x", "filter +-2 sigma", BAND, 0.25),
           G("line", "ins_x", "free INS (no aiding)", INS, 1.0, 1.6),
           G("line", "err_x", "filter", EST, 1.0, 1.2)]),
        S("ins_theta", "Free INS vs Kalman filter: angle error", "theta error (rad)", "rad",
          [G("band", "eband_theta", "filter +-2 sigma", BAND, 0.25),
           G("line", "ins_theta", "free INS (no aiding)", INS, 1.0, 1.6),
           G("line", "err_theta", "filter", EST, 1.0, 1.2)]),
        # --- compare --------------------------------------------------------------------
        S("cmp_direct", "Direct filter: position error", "x error (m)", "m",
          [G("band", "cmp_band_direct", "+-2 sigma", BAND, 0.2),
           G("line", "cmp_err_direct", "estimate - true", EST, 1.0, 1.2)]),
        S("cmp_indirect", "Indirect filters: position error", "x error (m)", "m",
          [G("band", "cmp_band_indirect", "+-2 sigma", ALT, 0.2),
           G("line", "cmp_err_ff", "feedforward - true", ALT, 1.0, 1.2),
           G("line", "cmp_err_fb", "feedback - true", INS, 0.8, 1.0)]),
        S("cmp_diff", "Difference direct - indirect (feedforward), every state", "difference (state units)",
          "state units", [G("line", f"diff_{s}", f"{s} ({u})", c, 1.0, 1.2)
                          for s, u, c in zip(("x", "v", "b1", "theta", "b2"),
                                             ("m", "m/s", "m/s^2", "rad", "rad/s"), STATE_COLORS,
                                             strict=True)]),
    ]


def source_kinds(all_specs: list[Spec]) -> dict[str, str]:
    """Every source key and its kind ("band" or "line")."""
    out: dict[str, str] = {}
    for sp in all_specs:
        for g in sp.glyphs:
            out[g.source] = "band" if g.kind == "band" else "line"
    return out


@dataclass
class Figures:
    """The session's sources (all made at once) and figures (made on first use by
    :meth:`figure`: a Bokeh figure costs ~15 ms of CPU, so a session makes only those of the
    tabs it opens); then :meth:`update`."""

    nees_bounds: tuple[float, float]
    nis_bounds: tuple[float, float]
    figures: dict = field(default_factory=dict)
    sources: dict = field(default_factory=dict)
    outage_boxes: list = field(default_factory=list)

    def __post_init__(self) -> None:
        self.x_range = DataRange1d(range_padding=0.0)
        self.specs = specs(self.nees_bounds, self.nis_bounds)
        self._by_key = {sp.key: sp for sp in self.specs}
        self._window = None  # the outage window shown (a figure made later gets it too)
        self._lock = threading.Lock()
        for key, kind in source_kinds(self.specs).items():
            self.sources[key] = ColumnDataSource(data=_empty(kind), name=f"src_{key}")

    def figure(self, key: str):
        """The figure ``key``, made on first call (thread-safe; the same object afterwards)."""
        with self._lock:
            fig = self.figures.get(key)
            if fig is None:
                fig = self.figures[key] = self._make(self._by_key[key])
            return fig

    def _make(self, sp: Spec):
        fig = figure(height=sp.height, sizing_mode="stretch_width", x_range=self.x_range,
                     title=sp.title, x_axis_label="t (s)", y_axis_label=sp.ylabel,
                     y_axis_type="log" if sp.y_log else "linear",
                     tools="pan,xwheel_zoom,box_zoom,reset,save", active_drag="box_zoom",
                     name=f"fig_{sp.key}", min_border_left=60)
        fig.title.text_font_size = "12px"
        fig.axis.axis_label_text_font_size = "11px"
        fig.axis.axis_label_text_font_style = "normal"
        fig.toolbar.logo = None
        hover_targets = []
        for g in sp.glyphs:
            src = self.sources[g.source]
            if g.kind == "band":
                fig.varea(x="t", y1="lo", y2="hi", source=src, fill_color=g.color, fill_alpha=g.alpha,
                          legend_label=g.label)
            elif g.kind == "scatter":
                r = fig.scatter(x="t", y="y", source=src, size=3, color=g.color, alpha=g.alpha,
                                legend_label=g.label, name=g.label)
                hover_targets.append(r)
            else:
                r = fig.line(x="t", y="y", source=src, color=g.color, alpha=g.alpha, line_width=g.width,
                             line_dash="dashed" if g.kind == "dash" else "solid",
                             legend_label=g.label, name=g.label)
                hover_targets.append(r)
        for value in sp.spans:
            fig.add_layout(Span(location=value, dimension="width", line_color="#555555",
                                line_dash="dashed", line_width=1))
        w = self._window
        box = BoxAnnotation(left=0 if w is None else w[0], right=0 if w is None else w[1],
                            fill_color="#999999", fill_alpha=0.15, visible=w is not None)
        fig.add_layout(box)
        self.outage_boxes.append(box)
        unit = f" {sp.unit}" if sp.unit and sp.unit != "state units" else ""
        fig.add_tools(HoverTool(renderers=hover_targets, tooltips=[
            ("series", "$name"), ("t", "@t{0.000} s"), ("value", f"@y{{0.0000[0000]}}{unit}")]))
        legend = fig.legend[0]
        legend.click_policy = "hide"
        legend.orientation = "horizontal"
        legend.label_text_font_size = "10px"
        legend.glyph_height = 12
        legend.glyph_width = 16
        legend.spacing = 8
        legend.padding = 2
        legend.margin = 0
        legend.border_line_alpha = 0
        legend.location = "top_left"
        fig.add_layout(legend, "above")  # outside the data area: never hides a curve
        return fig

    def update(self, data: dict[str, dict[str, np.ndarray]], outages=None) -> None:
        """Swap in new columns for the sources in ``data`` (others keep theirs) and, when
        ``outages`` is given, place the outage shading.

        Call inside ``pn.io.hold`` / a document hold so the browser gets one message.
        """
        for key, cols in data.items():
            src = self.sources.get(key)
            if src is not None:
                src.data = cols
        if outages is None:
            return
        window = (float(outages[0][0]), float(outages[0][1])) if outages else None
        with self._lock:  # a figure being made meanwhile gets this window
            self._window = window
            for box in self.outage_boxes:
                if window is None:
                    box.visible = False
                else:
                    box.left, box.right = window
                    box.visible = True

    def empty(self, key: str) -> dict[str, np.ndarray]:
        """Empty columns of the right kind for source ``key``."""
        return _empty("band" if "lo" in self.sources[key].data else "line")

    def sources_of(self, figure_keys) -> list[str]:
        """The source keys the figures ``figure_keys`` draw, in order, without repeats."""
        out: dict[str, None] = {}
        for fk in figure_keys:
            for g in self._by_key[fk].glyphs:
                out[g.source] = None
        return list(out)
