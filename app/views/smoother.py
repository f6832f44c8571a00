"""The smoother tab: the fixed-interval RTS smoother (:func:`inscore.smooth`, the input
included) over the filter's estimate and error, with both +-2 sigma bands, outages shaded,
and an RMSE table with a smoothed column."""

from __future__ import annotations

import numpy as np

import inscore

from ..figures.common import OKABE_ITO, STATE_LABELS, envelope, figure_for, line_cols, outage_cols
from ..figures.plots import set_data
from ..figures.specs import SMOOTH_COLOR as SMOOTH
from ..figures.specs import SMOOTHED
from . import RunLike, TabContext, TabView
from .common import markdown

__all__ = ["SmootherView", "rmse_table"]

TEXT = (
    "**What am I looking at?** The filter estimates each state from the data up to now; the "
    "Rauch-Tung-Striebel smoother goes back over the run and uses the data after it as well "
    "(`x_s(k) = x̂(k) + C(k) (x_s(k+1) - x̄(k+1))`, with `x̄(k+1) = Φ x̂(k) + Δ u(k)`: the IMU input "
    "is part of the backward prediction). Top: truth (black), filter (blue) and smoother "
    "(long-dashed vermillion), each with its ±2σ band. Bottom: the errors with the same bands. "
    "Inside an outage (grey) the filter's band grows until the aiding returns; the smoother's "
    "stays narrow because it knows where the vehicle was afterwards: the textbook case of using "
    "the future. The table compares the RMSE of both.\n\n"
    "**Try this:** pick b1, raise T1 to 5 s: the filter's bias estimate lags and wanders, the "
    "smoothed bias locks on to the truth."
)
FILTER = OKABE_ITO["blue"]


def rmse_table(sim, est, sm) -> str:
    """Markdown table: RMSE of filter and smoother, and their RMS predicted sigma, per state."""
    rows = ["| state | filter RMSE | smoothed RMSE | filter σ | smoothed σ |",
            "|---|---|---|---|---|"]
    e_f = inscore.rmse(sim.x_true, est.x_hat)
    e_s = inscore.rmse(sim.x_true, sm.x_s)
    s_f = np.sqrt(np.mean(est.sigma**2, axis=0))
    s_s = np.sqrt(np.mean(sm.sigma_s**2, axis=0))
    for i, lab in enumerate(STATE_LABELS):
        rows.append(f"| {lab} | {e_f[i]:.4g} | {e_s[i]:.4g} | {s_f[i]:.4g} | {s_s[i]:.4g} |")
    return "\n".join(rows)


#: The figures' names for a lab step (``smoother.estimate``, ``smoother.error``).
FIGURE_NAMES = ("estimate", "error")


class SmootherView(TabView):
    """Smoothed estimate and error with +-2 sigma over the filter's, and the RMSE table."""

    title = "Smoother"
    text = TEXT

    def __init__(self) -> None:
        self.state = 0  # read by prepare (worker thread)

    def build(self, ctx: TabContext):
        import panel as pn
        from bokeh.models import ColumnDataSource

        self.ctx = ctx
        self.select = pn.widgets.Select(label="State", options={lab: i for i, lab in enumerate(STATE_LABELS)},
                                        value=0, sizing_mode="stretch_width")
        self.select.param.watch(self._on_state, "value")
        self.src = {k: ColumnDataSource({"t": [], "y": []}) for k in
                    ("truth", "est", "smooth", "err_f", "err_s")}
        for k in ("band_f", "band_s", "eband_f", "eband_s"):
            self.src[k] = ColumnDataSource({"t": [], "lo": [], "hi": []})
        self.src["outage"] = ColumnDataSource({"x0": [], "x1": []})
        self.figs = []
        for kind in ("est", "err"):
            f = figure_for("Estimate" if kind == "est" else "Error", STATE_LABELS[0],
                           x_range=self.figs[0].x_range if self.figs else None)
            f.vstrip(x0="x0", x1="x1", source=self.src["outage"], fill_color="#888888", fill_alpha=0.18,
                     line_alpha=0, legend_label="outage")
            pre = "" if kind == "est" else "e"
            f.varea("t", "lo", "hi", source=self.src[f"{pre}band_f"], fill_color=FILTER, fill_alpha=0.2,
                    legend_label="filter ±2σ")
            f.varea("t", "lo", "hi", source=self.src[f"{pre}band_s"], fill_color=SMOOTH, fill_alpha=0.25,
                    legend_label="smoother ±2σ")
            if kind == "est":
                f.line("t", "y", source=self.src["truth"], color=OKABE_ITO["black"], line_width=1.5,
                       legend_label="truth")
            f.line("t", "y", source=self.src["est" if kind == "est" else "err_f"], color=FILTER,
                   line_width=1.5, legend_label="filter")
            f.line("t", "y", source=self.src["smooth" if kind == "est" else "err_s"], color=SMOOTH,
                   line_width=2, line_dash=SMOOTHED[1], legend_label="smoother")
            f.legend.click_policy = "hide"
            self.figs.append(f)
        self.table = markdown("", sizing_mode="stretch_width")
        self._panes = {n: pn.pane.Bokeh(f, sizing_mode="stretch_width")
                       for n, f in zip(FIGURE_NAMES, self.figs, strict=True)}
        return pn.Column(self.select, *self._panes.values(),
                         markdown("### RMSE of the filter and of the smoother"), self.table,
                         sizing_mode="stretch_width")

    def figure_names(self) -> tuple[str, ...]:
        """The lab's names of the two figures: the estimates and the errors."""
        return FIGURE_NAMES

    def figure_pane(self, name: str):
        """The pane of figure ``name`` (once built)."""
        return self._panes[name]

    def _on_state(self, event) -> None:
        self.state = int(event.new)
        self.ctx.rerun()

    def prepare(self, run: RunLike) -> dict:
        sim, est = run.sim, run.est
        sm = run.smoothed  # shared with the other tabs and the summary table
        i = int(np.clip(self.state, 0, 4))
        t = np.asarray(est.t)
        truth, xf, xs = sim.x_true[:, i], est.x_hat[:, i], sm.x_s[:, i]
        sf, ss = est.sigma[:, i], sm.sigma_s[:, i]
        ef, es = xf - truth, xs - truth
        cols = {"truth": line_cols(t, truth), "est": line_cols(t, xf), "smooth": line_cols(t, xs),
                "err_f": line_cols(t, ef), "err_s": line_cols(t, es),
                "band_f": envelope(t, xf - 2 * sf, xf + 2 * sf),
                "band_s": envelope(t, xs - 2 * ss, xs + 2 * ss),
                "eband_f": envelope(t, -2 * sf, 2 * sf), "eband_s": envelope(t, -2 * ss, 2 * ss),
                "outage": outage_cols(run.scenario.outages)}
        return {"cols": cols, "table": rmse_table(sim, est, sm), "state": i, "smoothed": sm}

    def show(self, payload: dict) -> None:
        for key, data in payload["cols"].items():
            set_data(self.src[key], data)  # only what changed goes to the browser
        lab = STATE_LABELS[payload["state"]]
        self.figs[0].title.text = f"Filter and smoother estimates of {lab} with ±2σ"
        self.figs[1].title.text = f"Errors in {lab} (estimate minus truth) with ±2σ"
        for f in self.figs:
            f.yaxis.axis_label = lab
        self.table.object = payload["table"]
