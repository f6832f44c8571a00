"""What the Explore tab shows: its two heatmaps and its layout of controls.

:class:`SweepHeatmaps` owns one ``ColumnDataSource`` shared by an RMSE heatmap and a
consistency heatmap (the fraction of the time the run-averaged NEES or NIS lies inside
its 95% chi-square band); :func:`explore_layout` lays out a view's controls beside them.
Both only draw: :class:`app.views.explore.sweep.ExploreView` runs the sweep and calls them under the
session's document lock.
"""

from __future__ import annotations

import math

import panel as pn
from bokeh.models import (
    BasicTicker,
    ColorBar,
    ColumnDataSource,
    FixedTicker,
    HoverTool,
    LinearColorMapper,
    LogColorMapper,
    TapTool,
)
from bokeh.palettes import Viridis256
from bokeh.plotting import figure

import inscore
from inscore.sweep import FIELDS

from ...figures.common import ROW_CSS
from ...figures.download import with_download
from ..inputs import CheckBox, NumberBox, bind
from ..messages import bind_pane

__all__ = ["CELL_KEYS", "CONSISTENCY", "SweepHeatmaps", "empty_cells", "explore_layout", "field_label",
           "short"]

#: The consistency heatmap's choices: label -> the sweep row's column.
CONSISTENCY = {"NEES inside its 95% band": "nees_inside", "NIS inside its 95% band": "nis_inside"}
#: The columns of the heatmaps' source (one entry per cell).
CELL_KEYS = ("i", "j", "xv", "yv", "rmse", "cons", "rmse_txt", "cons_txt", "rmse_tc", "cons_tc",
             "state", "nees_mean", "nis_mean", "nees_inside", "nis_inside", "error")
_LABELS = {"q_scale": "Q scale (filter Q / true Q)", "r_scale": "R scale (filter R / true R)",
           "p0_scale": "P0 scale (filter P0 / true P0)"}


def field_label(name: str) -> str:
    """The axis label of sweep field ``name``: the field and its unit, e.g. ``"T1 (s)"``."""
    unit = FIELDS[name].unit
    return _LABELS.get(name, f"{name} ({unit})" if unit else name)


def short(v: float) -> str:
    """``v`` with three significant digits, as the heatmaps' ticks and cells show it."""
    return f"{v:.3g}"


def empty_cells() -> dict[str, list]:
    """The heatmaps' columns with no cell."""
    return {k: [] for k in CELL_KEYS}


def _cell_columns(plan, rows: dict[int, dict], rmse_col: str, cons_col: str):
    """The columns of every cell of ``plan`` (pending ones empty) and the RMSE colour range."""
    d = empty_cells()
    xs, ys = plan.grids[0][1], plan.grids[1][1]
    ny = len(ys)
    ok = [r[rmse_col] for r in rows.values() if r["status"] == "ok" and r[rmse_col] > 0]
    lo, hi = (min(ok), max(ok)) if ok else (1e-3, 1.0)
    if hi <= lo:
        lo, hi = lo / 1.5, hi * 1.5
    nan = float("nan")
    for p in plan.points:
        i, j = divmod(p.index, ny)
        row = rows.get(p.index)
        good = row is not None and row["status"] == "ok"
        rv = row[rmse_col] if good else nan
        cv = row[cons_col] if good else nan
        d["i"].append(i)
        d["j"].append(j)
        d["xv"].append(short(xs[i]))
        d["yv"].append(short(ys[j]))
        d["rmse"].append(rv)
        d["cons"].append(cv)
        d["rmse_txt"].append(short(rv) if good else ("failed" if row else ""))
        d["cons_txt"].append(f"{100 * cv:.0f}%" if good and math.isfinite(cv) else "")
        rfrac = (math.log(rv / lo) / math.log(hi / lo)) if good and rv > 0 else 0.0
        d["rmse_tc"].append("black" if rfrac > 0.6 else "white")
        d["cons_tc"].append("black" if good and cv > 0.6 else "white")
        d["state"].append("pending" if row is None else row["status"])
        for k in ("nees_mean", "nis_mean", "nees_inside", "nis_inside"):
            d[k].append(row[k] if good else nan)
        d["error"].append(row["error"] if row else "")
    return d, lo, hi


class SweepHeatmaps:
    """The RMSE and consistency heatmaps of one Explore view, drawn from one source.

    Call its methods where Bokeh models may change (the session's event loop, or with no
    session at all).
    """

    def __init__(self) -> None:
        self.source = ColumnDataSource(empty_cells())
        self.rmse_mapper = LogColorMapper(palette=Viridis256, low=1e-3, high=1.0, nan_color="#eeeeee")
        self.cons_mapper = LinearColorMapper(palette=Viridis256, low=0.0, high=1.0, nan_color="#eeeeee")
        self.rmse_figure = self._heatmap("rmse", self.rmse_mapper, "RMSE")
        self.consistency_figure = self._heatmap("cons", self.cons_mapper, "fraction inside")

    @property
    def figures(self) -> tuple:
        """The RMSE figure and the consistency figure."""
        return self.rmse_figure, self.consistency_figure

    def _heatmap(self, col: str, mapper, bar_title: str):
        fig = figure(height=360, sizing_mode="stretch_width", min_width=260, tools="tap,reset",
                     toolbar_location="right",
                     x_range=(-0.5, 0.5), y_range=(-0.5, 0.5))
        fig.rect(x="i", y="j", width=1, height=1, source=self.source,
                 fill_color={"field": col, "transform": mapper}, line_color="white",
                 selection_line_color="#d62728", selection_line_width=3,
                 nonselection_fill_alpha=1.0, nonselection_line_color="white")
        fig.text(x="i", y="j", text=f"{col}_txt", source=self.source, text_align="center",
                 text_baseline="middle", text_font_size="8pt", text_color=f"{col}_tc")
        fig.add_layout(ColorBar(color_mapper=mapper, title=bar_title, ticker=BasicTicker()), "right")
        with_download(fig)  # PNG, SVG, the cells drawn as CSV
        fig.add_tools(HoverTool(tooltips=[
            ("x", "@xv"), ("y", "@yv"), ("status", "@state"), ("RMSE", "@rmse{0.000g}"),
            ("NEES mean", "@nees_mean{0.00} (5 when consistent)"),
            ("NEES inside", "@nees_inside{0%}"), ("NIS mean", "@nis_mean{0.00} (2)"),
            ("NIS inside", "@nis_inside{0%}"), ("", "@error")]))
        fig.select_one(TapTool).mode = "replace"
        fig.grid.visible = False
        fig.xaxis.major_label_orientation = 0.8
        return fig

    def set_titles(self, rmse_state: str, consistency: str) -> None:
        """Title the heatmaps for the RMSE of ``rmse_state`` and the ``consistency`` choice."""
        unit = inscore.STATE_UNITS[inscore.STATE_NAMES.index(rmse_state)]
        self.rmse_figure.title.text = f"RMSE of {rmse_state} ({unit}) over runs and time"
        self.consistency_figure.title.text = f"Consistency: {consistency} (1 = always)"

    def set_axes(self, plan, x_field: str, y_field: str) -> None:
        """One tick per grid value of ``plan`` on both figures, labelled with the two fields."""
        values_x, values_y = plan.grids[0][1], plan.grids[1][1]
        nx, ny = len(values_x), len(values_y)
        for fig in self.figures:
            fig.x_range.update(start=-0.5, end=nx - 0.5)
            fig.y_range.update(start=-0.5, end=ny - 0.5)
            fig.xaxis.ticker = FixedTicker(ticks=list(range(nx)))
            fig.yaxis.ticker = FixedTicker(ticks=list(range(ny)))
            fig.xaxis.major_label_overrides = {i: short(v) for i, v in enumerate(values_x)}
            fig.yaxis.major_label_overrides = {i: short(v) for i, v in enumerate(values_y)}
            fig.xaxis.axis_label = field_label(x_field)
            fig.yaxis.axis_label = field_label(y_field)

    def draw(self, plan, rows: dict[int, dict], rmse_state: str, consistency: str) -> None:
        """Show the cells of ``plan`` (none without one) with the finished ``rows`` by point index.

        ``rmse_state`` is the state whose RMSE is coloured, ``consistency`` a key of
        :data:`CONSISTENCY`; the RMSE colour scale spans the finished cells.
        """
        if plan is None:
            self.source.data = empty_cells()
            return
        data, lo, hi = _cell_columns(plan, rows, f"rmse_{rmse_state}", CONSISTENCY[consistency])
        self.rmse_mapper.update(low=lo, high=hi)
        self.source.data = data


def explore_layout(view):
    """The layout of Explore view ``view``: the sweep's controls, then its heatmaps and progress.

    Returns ``(layout, run_button, cancel_button, progress)``; the buttons start and cancel
    ``view``'s sweep and follow its ``running``, ``done`` and ``total``.
    """
    run = pn.widgets.Button(label="Run sweep", color="primary")
    stop = pn.widgets.Button(label="Cancel", color="warning", disabled=True)
    run.on_click(lambda e: view.start())
    stop.on_click(lambda e: view.cancel())
    bar = pn.indicators.Progress(value=0, max=1, sizing_mode="stretch_width", visible=False)

    def sync(*_):
        run.disabled = view.running
        stop.disabled = not view.running
        bar.max = max(1, view.total)
        bar.value = min(view.done, bar.max)
        bar.visible = view.running or view.done > 0

    view.param.watch(sync, ["running", "done", "total"])
    sync()

    def axis(ax):
        return pn.Column(
            pn.widgets.Select.from_param(getattr(view.param, f"{ax}_field"), width=240),
            pn.Row(bind(view, f"{ax}_start", NumberBox(width=110)),
                   bind(view, f"{ax}_stop", NumberBox(width=110))),
            pn.Row(bind(view, f"{ax}_count", NumberBox(step=1, width=110)),
                   bind(view, f"{ax}_log", CheckBox(width=110))))

    controls = pn.Column(
        "### Sweep", axis("x"), axis("y"),
        bind(view, "runs", NumberBox(step=1, width=240)),
        pn.widgets.Select.from_param(view.param.mode, width=240),
        bind(view, "seed", NumberBox(step=1, width=240)),
        pn.Row(run, stop), width=260)
    maps = view.heatmaps
    views = pn.Column(
        pn.Row(pn.widgets.Select.from_param(view.param.rmse_state, width=120),
               pn.widgets.Select.from_param(view.param.consistency, width=220)),
        pn.FlexBox(pn.pane.Bokeh(maps.rmse_figure), pn.pane.Bokeh(maps.consistency_figure),
                   flex_wrap="wrap", stylesheets=[ROW_CSS], sizing_mode="stretch_width"),
        bar, bind_pane(view, "status", name="explore-status"),  # escaped text: it may quote an error
        styles={"flex": "1 1 600px"})  # beside the controls on a laptop, below them on a tablet
    # Wraps: the controls above the heatmaps, and one heatmap per row, on a phone or tablet.
    layout = pn.FlexBox(controls, views, flex_wrap="wrap", sizing_mode="stretch_width")
    return layout, run, stop, bar
