"""The dashboard's layout: a sidebar of controls and tabs of figures (no logic here)."""

from __future__ import annotations

from typing import NamedTuple

import panel as pn

from .texts import INTRO, VIEW_TEXT

__all__ = ["FIGURE_TABS", "make_layout", "tab_content"]


class FigureTab(NamedTuple):
    """A tab of figures: its title, its text key, its rows of figure keys, the run texts it shows."""

    title: str
    text: str
    rows: tuple[tuple[str, ...], ...]
    texts: tuple[str, ...] = ()


#: The figure tabs, in order (the dashboard prepares and sends only the open one's data).
FIGURE_TABS = (
    FigureTab("Estimates (Fig. 6-9)", "estimates", (("est_x", "est_v", "est_theta"), ("est_b1", "est_b2"))),
    FigureTab("Truth and sensors (Fig. 1-5)", "truth",
              (("fig1_a", "fig1_omega"), ("fig2_x", "fig2_v", "fig2_theta"), ("fig3_b1", "fig3_b2"),
               ("fig4_a", "fig4_x"), ("fig5_omega", "fig5_theta"))),
    FigureTab("Errors and consistency", "errors",
              (("err_x", "err_v", "err_theta"), ("err_b1", "err_b2"), ("nees", "nis")), ("table",)),
    FigureTab("INS drift and outages", "ins", (("ins_x",), ("ins_theta",))),
    FigureTab("Compare filters", "compare", (("cmp_direct", "cmp_indirect"), ("cmp_diff",)), ("compare",)),
)

CSS = """
table.inscore-summary { border-collapse: collapse; font-size: 13px; margin: 4px 0; }
table.inscore-summary th, table.inscore-summary td { border-bottom: 1px solid #ddd; padding: 3px 10px;
  text-align: right; }
table.inscore-summary th:first-child, table.inscore-summary td:first-child { text-align: left; }
"""


def _text(key: str) -> pn.pane.Markdown:
    return pn.pane.Markdown(VIEW_TEXT[key], sizing_mode="stretch_width",
                            styles={"font-size": "13px", "background": "#f6f8fa", "border-radius": "4px"},
                            margin=(4, 10))


def _fig(dash, key: str) -> pn.pane.Bokeh:
    return pn.pane.Bokeh(dash.figs.figure(key), sizing_mode="stretch_width", margin=(2, 4))


def _row(dash, *keys: str) -> pn.Row:
    return pn.Row(*(_fig(dash, k) for k in keys), sizing_mode="stretch_width")


def _section(title: str) -> pn.pane.HTML:
    return pn.pane.HTML(f"<div style='font-weight:600;font-size:13px;color:#333;border-bottom:1px solid #ccc;"
                        f"margin-top:6px'>{title}</div>", sizing_mode="stretch_width", margin=(4, 8, 0, 8))


def _controls(dash, names) -> list:
    out = []
    for n in names:
        out.append(dash.widgets[n])
        if n in dash.labels:
            out.append(dash.labels[n])
    return out


def tab_content(dash, i: int) -> list:
    """The objects tab ``i`` shows after its text (its figures, table, compare note; or the
    Explore view), new ones on every call: made once per session, when the tab first opens."""
    if i >= len(FIGURE_TABS):
        try:
            from .explore import ExploreView

            return [ExploreView(on_load=dash.load)]
        except Exception as exc:  # the Explore tab must never take the dashboard down
            return [pn.pane.Markdown(f"The Explore view could not be loaded ({type(exc).__name__}).")]
    tab = FIGURE_TABS[i]
    items = [_row(dash, *row) for row in tab.rows]
    if "table" in tab.texts:
        items += [pn.pane.HTML("<b>RMSE and the filter's own sigma, per state</b>", margin=(4, 10)),
                  pn.Row(dash.table, margin=(0, 10))]
    if "compare" in tab.texts:
        items.append(pn.Row(dash.compare_info, margin=(0, 10)))
    return items


def make_layout(dash) -> pn.viewable.Viewable:
    """The page of one :class:`~app.dashboard.Dashboard`."""
    dash.table.stylesheets = [CSS]
    sidebar = pn.Column(
        dash.reset_button,
        _section("Filter"),
        *_controls(dash, ["mode", "tuning", "q_scale", "r_scale", "p0_scale"]),
        _section("Run"),
        *_controls(dash, ["profile", "amplitude", "rate_amplitude", "frequency", "step_time", "duration", "h",
                          "discretization", "seed"]),
        _section("Aiding"),
        *_controls(dash, ["aid_interval", "outage", "outage_window", "r1", "r2"]),
        _section("IMU noise and biases"),
        *_controls(dash, ["q1", "q3", "T1", "q2", "T2", "q4"]),
        _section("Download this run"),
        dash.csv_button, dash.npz_button, dash.download_note,
        width=330, scroll=True, sizing_mode="stretch_height",
        styles={"background": "#fafafa", "border-right": "1px solid #e0e0e0"},
    )
    # Every tab is a Column holding its text; the rest (figures, Explore) is made by
    # tab_content() when the tab first opens (the first tab: by the dashboard, right away).
    tabs = [pn.Column(_text(tab.text), sizing_mode="stretch_width", name=tab.title) for tab in FIGURE_TABS]
    tabs.append(pn.Column(name="Explore", sizing_mode="stretch_width"))
    dash.tabs = pn.Tabs(*tabs, dynamic=True, sizing_mode="stretch_width")
    header = pn.Column(
        pn.pane.HTML("<h2 style='margin:4px 0'>inscore: INS + Kalman filter, live</h2>", margin=(4, 10)),
        pn.pane.Markdown(INTRO, sizing_mode="stretch_width", styles={"font-size": "13px"}, margin=(0, 10)),
        dash.alert,
        dash.note,
        dash.status,
        sizing_mode="stretch_width")
    main = pn.Column(header, dash.tabs, sizing_mode="stretch_width")
    return pn.Row(sidebar, main, sizing_mode="stretch_both")
