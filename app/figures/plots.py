"""The dashboard's Bokeh figures: made once per session, updated in place.

Every figure shares one time axis (a single ``DataRange1d``), has a hover tool and a legend
whose entries hide their series when clicked, and carries units on both axes. The data
reach the browser downsampled (:mod:`app.figures.downsample`: :func:`line`, :func:`band`).

Sources are made for every figure when the session opens; a figure itself only when its
tab is first shown (:meth:`Figures.figure`). The plot code knows nothing of the engine:
:meth:`Figures.update` swaps a ``{source key: columns}`` dict into the ``ColumnDataSource``
objects (named ``src_<key>``) and places the outage shading (one box per window).

Accessibility (WCAG 2.1 AA):

- colours only from :data:`OKABE_ITO` (colour-blind safe); every line drawn has a contrast of
  at least 3:1 on white (orange and sky blue only fill bands and light traces), and the
  truth, the measurements and the estimates differ in line style as well as colour
  (solid black, dotted vermillion or dots, dashed blue);
- every text drawn (title, axes, ticks, legend) is :data:`TEXT` (15.9:1 on white);
- every figure has a text alternative: its title and :meth:`Figures.summary` (what is drawn,
  in which style, the range of each series, the outage windows). The figure's own element
  carries it (``role="figure"``, ``aria-label``; kept current by :meth:`Figures.update`), so a
  screen reader reads it with no help from the layout. A layout that wants the text in a
  visible or visually hidden element calls ``figs.summary(key)`` after each draw.

The RTS smoother's overlay (:attr:`app.figures.specs.Spec.overlay`: the smoothed series and band
of the estimate, error and INS figures) is made on a figure the first time
:meth:`Figures.show_overlay` shows it, and hidden (not removed) after: a session that never
switches the smoother on has no model of it.

Lighter figures: built from ``Plot`` with the models a figure needs, not through
``bokeh.plotting.figure``. Renderers have no selection/nonselection/muted glyph copies (the
legend hides, nothing selects), tickers, formatters and label policies are shared by all
axes of a session, outage boxes exist only for the windows there are and share their frame
edges, and the tools are box zoom, pan, reset, save and hover (no wheel zoom: a wheel or a
finger over a figure scrolls the page; no tool is active on a drag, so a phone scrolls).
Sources are made on first use (:class:`Sources`). A tab's figures thus take fewer models, less
CPU to build and serialize and a smaller JSON for the page than ``bokeh.plotting`` figures would
(``benchmarks/dashboard_build.py`` prints a page's figures).
"""

from __future__ import annotations

import threading
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from bokeh.models import (
    AllIndices,
    AllLabels,
    BasicTicker,
    BasicTickFormatter,
    BoxAnnotation,
    BoxZoomTool,
    CDSView,
    ColumnDataSource,
    DataRange1d,
    GlyphRenderer,
    Grid,
    HoverTool,
    Legend,
    LegendItem,
    Line,
    LinearAxis,
    LinearScale,
    LogAxis,
    LogScale,
    LogTicker,
    LogTickFormatter,
    Node,
    PanTool,
    Plot,
    ResetTool,
    Scatter,
    Span,
    Title,
    Toolbar,
    UnionRenderers,
    VArea,
)

from .download import download_callback, download_tool
from .downsample import BAND_BINS, LINE_POINTS, band, empty_columns, line, line_indices
from .specs import GUIDE, OKABE_ITO, OUTAGE, TEXT, Spec, specs

__all__ = ["BAND_BINS", "LINE_POINTS", "OKABE_ITO", "TEXT", "Figures", "band", "empty_columns", "line",
           "changed_columns", "line_indices", "same_array", "set_data", "specs"]


def source_kinds(all_specs: list[Spec]) -> dict[str, str]:
    """Every source key and its kind ("band" or "line")."""
    out: dict[str, str] = {}
    for sp in all_specs:
        for g in sp.drawn(overlay=True):
            out[g.source] = "band" if g.kind == "band" else "line"
    return out


class Sources(Mapping):
    """``{source key: ColumnDataSource}`` of a session: every key is listed, each source is made
    on first access (a session makes only those of the figures it shows, of some sixty).
    Sources share one (stateless) selection policy."""

    def __init__(self, kinds: dict[str, str]):
        self.kinds = kinds  #: source key -> "band" or "line"
        self._made: dict[str, ColumnDataSource] = {}
        self._lock = threading.Lock()
        self._policy = UnionRenderers()

    def __getitem__(self, key: str) -> ColumnDataSource:
        src = self._made.get(key)
        if src is None:
            kind = self.kinds[key]
            with self._lock:
                src = self._made.get(key)
                if src is None:
                    src = self._made[key] = ColumnDataSource(data=empty_columns(kind), name=f"src_{key}",
                                                             selection_policy=self._policy)
        return src

    def __iter__(self):
        return iter(self.kinds)

    def __len__(self) -> int:
        return len(self.kinds)


def same_array(old, new) -> bool:
    """True when ``old`` and ``new`` are arrays of the same shape and dtype holding the same
    values: the same bytes up to 64 kB (for a figure's column a byte comparison is far cheaper
    than ``np.array_equal(..., equal_nan=True)``), equal values with NaN equal to NaN above."""
    if old is new:
        return True
    if not (isinstance(old, np.ndarray) and isinstance(new, np.ndarray)
            and old.shape == new.shape and old.dtype == new.dtype):
        return False
    if new.nbytes <= 1 << 16:
        return old.tobytes() == new.tobytes()
    return bool(np.array_equal(old, new, equal_nan=new.dtype.kind in "fc"))


def changed_columns(old: Mapping, new: Mapping) -> dict | None:
    """The columns of ``new`` that differ from ``old`` (:func:`same_array`): ``{}`` when a
    source holding ``old`` would show nothing new, ``None`` when the whole data must be set
    (other column names, or every column differs)."""
    if old.keys() != new.keys():
        return None
    diff = {k: v for k, v in new.items() if not same_array(old[k], v)}
    return None if len(diff) == len(new) else diff


def set_data(src, cols: Mapping) -> bool:
    """Give the ``ColumnDataSource`` ``src`` the columns ``cols``, sending only what changed
    (:func:`changed_columns`): nothing when they equal its own, else only the differing columns
    (one ``ColumnDataChanged`` naming them), or the whole data when the names differ or every
    column is new. True when something was set."""
    new = changed_columns(src.data, cols)
    if new is None:
        src.data = cols
    elif new:
        src.data.update(new)
    else:
        return False
    return True


def _legend_columns(items) -> int | str:
    """Two legend columns when one row of labels would be wider than a phone's figure (~330 px)."""
    shown = [i for i in items if i.visible]
    return 2 if sum(len(str(i.label.value)) + 4 for i in shown) > 40 else "auto"


def _span_text(values) -> str:
    lo, hi = (float(np.nanmin(values)), float(np.nanmax(values)))
    return f"{lo:.3g} to {hi:.3g}"


@dataclass
class Figures:
    """The session's sources (all made at once) and figures (made on first use by
    :meth:`figure`: a session makes only those of the tabs it opens); then :meth:`update`."""

    nees_bounds: tuple[float, float]
    nis_bounds: tuple[float, float]
    figures: dict = field(default_factory=dict)
    sources: Sources = field(init=False)  #: {source key: ColumnDataSource}, each made on first use
    outage_boxes: list = field(default_factory=list)  #: every outage box made, of every figure

    def __post_init__(self) -> None:
        self.x_range = DataRange1d(range_padding=0.0)
        self.specs = specs(self.nees_bounds, self.nis_bounds)
        self._by_key = {sp.key: sp for sp in self.specs}
        self._windows: tuple[tuple[float, float], ...] = ()  # the outage windows shown
        self._boxes: dict[str, list[BoxAnnotation]] = {}     # figure key -> its outage boxes
        self._lock = threading.Lock()
        self.sources = Sources(source_kinds(self.specs))
        # Stateless models shared by every figure of the session (fewer models per page).
        self._all = AllIndices()
        self._views: dict[str, CDSView] = {}
        self._labels = AllLabels()
        self._linear = (BasicTicker(), BasicTickFormatter())
        self._log = (LogTicker(), LogTickFormatter())
        self._edges = (Node.frame.top, Node.frame.bottom)
        self._handles = BoxAnnotation().handles  # Bokeh's default handles, made once (never shown)
        self._overlays: dict[str, list[GlyphRenderer]] = {}  # figure key -> its overlay's renderers
        self.overlay_on: set[str] = set()  #: figure ids whose smoother overlay is shown
        self._download = download_callback()  # one callback for every figure's download action

    def figure(self, key: str, copy: str = ""):
        """The figure ``key``, made on first call (thread-safe; the same object afterwards).

        ``copy``: a second figure of the same spec on the same sources (the Lab tab's, which
        shows a figure beside its step while the full tab keeps its own), known to the other
        methods as the figure id ``"<key>@<copy>"`` (:meth:`figure_id`, which ``key`` may be
        too); an update of the sources draws both."""
        if "@" in key:  # a figure id
            key, _, copy = key.partition("@")
        fid = self.figure_id(key, copy)
        with self._lock:
            fig = self.figures.get(fid)
            if fig is None:
                fig = self.figures[fid] = self._make(self._by_key[key], fid)
            return fig

    @staticmethod
    def figure_id(key: str, copy: str = "") -> str:
        """The id of figure ``key``'s ``copy`` (:meth:`figure`): the key itself for the original."""
        return f"{key}@{copy}" if copy else key

    def _spec(self, fid: str) -> Spec:
        """The spec of figure id ``fid`` (a key, or a copy's ``"<key>@<copy>"``)."""
        return self._by_key[fid.partition("@")[0]]

    def _axis(self, cls, label: str, ticking) -> LinearAxis:
        return cls(axis_label=label, ticker=ticking[0], formatter=ticking[1], major_label_policy=self._labels,
                   axis_label_text_font_size="11px", axis_label_text_font_style="normal",
                   axis_label_text_color=TEXT, major_label_text_color=TEXT)

    def _make(self, sp: Spec, fid: str) -> Plot:
        ticking = self._log if sp.y_log else self._linear
        hover = HoverTool(tooltips=[("series", "$name"), ("t", "@t{0.000} s"),
                                    ("value", f"@y{{0.0000[0000]}}{sp.unit_suffix}")])
        fig = Plot(x_range=self.x_range, y_range=DataRange1d(),
                   y_scale=LogScale() if sp.y_log else LinearScale(), height=sp.height,
                   sizing_mode="stretch_width", min_border_left=60, name=f"fig_{sp.key}",
                   title=Title(text=sp.title, text_font_size="12px", text_color=TEXT),
                   toolbar=Toolbar(tools=[download_tool(self._download), BoxZoomTool(), PanTool(),
                                          ResetTool(), hover],
                                   logo=None, active_drag=None))
        fig.add_layout(self._axis(LinearAxis, "t (s)", self._linear), "below")
        fig.add_layout(self._axis(LogAxis if sp.y_log else LinearAxis, sp.ylabel, ticking), "left")
        fig.add_layout(Grid(dimension=0, ticker=self._linear[0]))
        fig.add_layout(Grid(dimension=1, ticker=ticking[0]))
        items, targets = [], []
        for g in sp.glyphs:
            r = self._renderer(g)
            fig.renderers.append(r)
            items.append(LegendItem(label=g.label, renderers=[r]))
            if g.kind != "band":
                targets.append(r)
        hover.renderers = targets
        for value in sp.spans:
            fig.add_layout(Span(location=value, dimension="width", line_color=GUIDE, line_dash="dashed",
                                line_width=1))
        self._boxes[fid] = []
        self._place_boxes(fid, fig)
        # outside the data area ("above"): it never hides a curve
        fig.add_layout(Legend(items=items, click_policy="hide", orientation="horizontal", location="top_left",
                              ncols=_legend_columns(items),
                              label_text_font_size="10px", label_text_color=TEXT, glyph_height=12,
                              glyph_width=16, spacing=8, padding=2, margin=0, border_line_alpha=0), "above")
        fig.html_attributes = {"role": "figure", "aria-label": self._summary(sp, fid)}
        return fig

    def _renderer(self, g) -> GlyphRenderer:
        """The renderer of glyph spec ``g`` on its session source (no selection glyphs)."""
        color = OKABE_ITO[g.color]
        if g.kind == "band":
            glyph = VArea(x="t", y1="lo", y2="hi", fill_color=color, fill_alpha=g.alpha)
        elif g.kind == "scatter":
            glyph = Scatter(x="t", y="y", size=3, fill_color=color, line_color=color, fill_alpha=g.alpha,
                            line_alpha=g.alpha)
        else:
            glyph = Line(x="t", y="y", line_color=color, line_alpha=g.alpha, line_width=g.width,
                         line_dash=g.dash)
        view = self._views.get(g.source)
        if view is None:  # one view per source: its indices depend on the source only
            view = self._views[g.source] = CDSView(filter=self._all)
        return GlyphRenderer(data_source=self.sources[g.source], glyph=glyph, view=view, name=g.label,
                             selection_glyph=None, nonselection_glyph=None, muted_glyph=None)

    def overlay_sources(self, figure_keys) -> list[str]:
        """The source keys of the smoother overlay of figures ``figure_keys``, in order."""
        return list(dict.fromkeys(g.source for fk in figure_keys for g in self._spec(fk).overlay))

    def show_overlay(self, figure_keys, on: bool) -> None:
        """Show (``on``) or hide the smoother overlay of figures ``figure_keys`` (made figures
        with an overlay only). Document thread. Its renderers and legend entries are made the
        first time it is shown: a session that never switches it on makes no model for it. The
        band goes after the figure's own bands (under every line), the line on top; the
        figures' text alternatives follow."""
        with self._lock:
            for key in figure_keys:
                sp, fig = self._spec(key), self.figures.get(key)
                if fig is None or not sp.overlay or (key in self.overlay_on) == on:
                    continue
                made = self._overlays.get(key)
                if made is None and on:
                    made = self._overlays[key] = self._add_overlay(sp, fig)
                for r in made or ():
                    r.visible = on
                for item in fig.legend[0].items[len(sp.glyphs):]:
                    item.visible = on
                fig.legend[0].ncols = _legend_columns(fig.legend[0].items)
                if on:
                    self.overlay_on.add(key)
                else:
                    self.overlay_on.discard(key)
                fig.html_attributes = {"role": "figure", "aria-label": self._summary(sp, key)}

    def _add_overlay(self, sp: Spec, fig: Plot) -> list[GlyphRenderer]:
        made = [self._renderer(g) for g in sp.overlay]
        bands = [r for g, r in zip(sp.overlay, made, strict=True) if g.kind == "band"]
        lines = [r for g, r in zip(sp.overlay, made, strict=True) if g.kind != "band"]
        at = 1 + max((i for i, g in enumerate(sp.glyphs) if g.kind == "band"), default=-1)
        fig.renderers = [*fig.renderers[:at], *bands, *fig.renderers[at:], *lines]
        fig.legend[0].items = [*fig.legend[0].items,
                               *(LegendItem(label=g.label, renderers=[r]) for g, r in zip(sp.overlay, made,
                                                                                         strict=True))]
        hover = next(t for t in fig.toolbar.tools if isinstance(t, HoverTool))
        hover.renderers = [*hover.renderers, *lines]
        return made

    def _place_boxes(self, key: str, fig: Plot) -> None:
        """Show one box per outage window in figure ``key``, making boxes where there are too few.

        No spare box is made ahead: a BoxAnnotation is a sizeable part of a figure's build,
        which every session would pay, while adding one to a live document costs one recompute
        of its models (inside :meth:`update`'s freeze), paid only by a session that turns an
        outage on."""
        boxes = self._boxes[key]
        while len(boxes) < len(self._windows):
            box = BoxAnnotation(top=self._edges[0], bottom=self._edges[1], handles=self._handles,
                                fill_color=OUTAGE, fill_alpha=0.2, line_color=None, level="underlay")
            fig.add_layout(box)
            boxes.append(box)
            self.outage_boxes.append(box)
        for i, box in enumerate(boxes):
            if i < len(self._windows):
                box.left, box.right = self._windows[i]
            box.visible = i < len(self._windows)

    def update(self, data: dict[str, dict[str, np.ndarray]], outages=None) -> None:
        """Swap in new columns for the sources in ``data`` (others keep theirs) and, when
        ``outages`` is given (a sequence of ``(start, end)`` in s; empty: none), shade every
        outage window in every figure; the figures' text alternatives follow.

        Only what changed is sent (:func:`changed_columns`): a source whose columns equal the
        new ones is left alone, and of the others only the columns that differ are set. Most
        slider moves leave series as they were (a T1 move changes neither the true x, v,
        theta, b2 nor the angle channel's estimates; a band's bin times never change), and
        the browser would receive, decode and redraw them for nothing: each array costs two
        websocket frames, and each frame time of both the server and the browser.

        Call inside ``pn.io.hold`` / a document hold so the browser gets one message.
        """
        changed = {key for key, cols in data.items()
                   if (src := self.sources.get(key)) is not None and set_data(src, cols)}
        with self._lock:  # a figure made meanwhile gets these windows
            if outages is not None:
                self._windows = tuple((float(a), float(b)) for a, b in outages)
                for key, fig in self.figures.items():
                    self._place_boxes(key, fig)
            for key, fig in self.figures.items():
                sp = self._spec(key)
                if outages is not None or any(g.source in changed for g in sp.drawn(key in self.overlay_on)):
                    text = self._summary(sp, key)
                    if fig.html_attributes.get("aria-label") != text:
                        fig.html_attributes = {"role": "figure", "aria-label": text}

    def summary(self, key: str) -> str:
        """The text alternative of figure ``key``: its title, what it draws and in which style,
        the time span and the range of each series now in its sources, and the outage windows.

        For a screen reader (the figure element's ``aria-label`` already holds it) or a
        visually hidden paragraph beside the figure; plain text, one paragraph.
        """
        return self._summary(self._spec(key), key)

    def _summary(self, sp: Spec, fid: str) -> str:
        overlay = fid in self.overlay_on
        parts = [sp.describe(overlay)]
        t_done = False
        for g in sp.drawn(overlay):
            d = self.sources[g.source].data
            t = np.asarray(d["t"])
            if t.size == 0:
                continue
            if not t_done:
                parts.append(f"Time {_span_text(t)} s.")
                t_done = True
            vals = np.concatenate([np.asarray(d["lo"]), np.asarray(d["hi"])]) if g.kind == "band" \
                else np.asarray(d["y"])
            if np.isfinite(vals).any():
                parts.append(f"{g.label}: {_span_text(vals[np.isfinite(vals)])}{sp.unit_suffix}.")
        if not t_done:
            parts.append("No data yet.")
        if self._windows:
            spans = ", ".join(f"{a:g} to {b:g} s" for a, b in self._windows)
            parts.append(f"Grey shading: no aiding from {spans}.")
        return " ".join(parts)

    def empty(self, key: str) -> dict[str, np.ndarray]:
        """Empty columns of the right kind for source ``key``."""
        return empty_columns(self.sources.kinds[key])

    def sources_of(self, figure_keys) -> list[str]:
        """The source keys the figures ``figure_keys`` draw, in order, without repeats."""
        out: dict[str, None] = {}
        for fk in figure_keys:
            for g in self._spec(fk).glyphs:
                out[g.source] = None
        return list(out)
