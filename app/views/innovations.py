"""The innovations tab: each innovation with its +-2 sqrt(S) band, its normalised
autocorrelation up to lag 50 with the 95 % whiteness bounds, and the verdict
(:func:`inscore.whiteness`)."""

from __future__ import annotations

import numpy as np

import inscore

from ..figures.common import OKABE_ITO, break_gaps, decimate, figure_for
from ..figures.plots import set_data
from . import RunLike, TabContext, TabView
from .common import markdown

__all__ = ["InnovationsView"]

TEXT = (
    "**What am I looking at?** The innovations `ν = y - H x̄`: what each aiding measurement tells "
    "the filter that it did not already predict. Top: each innovation with the band `±2√S` the "
    "filter expects (eq. 15's `S = H P̄ Hᵀ + R_d`); about 95 % of the points belong inside. Bottom: "
    "their normalised autocorrelation up to lag 50 epochs. A matched filter's innovations are white: "
    "every lag but 0 stays inside `±1.96/√M` (dashed) about 95 % of the time. A mistuned `Q` or `R` "
    "leaves information in the innovations, and they become coloured.\n\n"
    "**Try this:** set the filter's Q scale to 0.01: the filter trusts its model too much, the "
    "innovations drift slowly and the autocorrelation stays high for many lags."
)
NAMES = (("position", "m"), ("angle", "rad"))
COLORS = (OKABE_ITO["blue"], OKABE_ITO["vermillion"])


class InnovationsView(TabView):
    """Innovations with their band, autocorrelation with its bounds, verdict."""

    title = "Innovations"
    text = TEXT

    def build(self, ctx: TabContext):
        import panel as pn
        from bokeh.models import ColumnDataSource

        self.ctx = ctx
        self.src = {}
        figs = []
        for i, (name, unit) in enumerate(NAMES):
            f = figure_for(f"{name.capitalize()} innovation with ±2√S", f"ν ({unit})",
                           x_range=figs[0].x_range if figs else None)
            b = self.src[f"band{i}"] = ColumnDataSource({"t": [], "lo": [], "hi": []})
            f.varea("t", "lo", "hi", source=b, fill_color=COLORS[i], fill_alpha=0.18,
                    legend_label="±2√S")
            s = self.src[f"nu{i}"] = ColumnDataSource({"t": [], "y": []})
            f.scatter("t", "y", source=s, color=COLORS[i], size=3, legend_label=f"ν {name}")
            figs.append(f)
        f = figure_for("Normalised autocorrelation of the innovations", "ρ(lag)", x_label="lag (epochs)")
        for i, (name, _) in enumerate(NAMES):
            s = self.src[f"acf{i}"] = ColumnDataSource({"lag": [], "y": [], "zero": []})
            f.segment(x0="lag", y0="zero", x1="lag", y1="y", source=s, color=COLORS[i], line_width=3,
                      legend_label=name)
        bnd = self.src["bound"] = ColumnDataSource({"lag": [], "lo": [], "hi": []})
        f.line("lag", "hi", source=bnd, color=OKABE_ITO["black"], line_dash="dashed",
               legend_label="±1.96/√M")
        f.line("lag", "lo", source=bnd, color=OKABE_ITO["black"], line_dash="dashed")
        figs.append(f)
        for g in figs:
            g.legend.click_policy = "hide"
        self.verdict = markdown("", sizing_mode="stretch_width")
        return pn.Column(self.verdict,
                         *(pn.pane.Bokeh(g, sizing_mode="stretch_width") for g in figs),
                         sizing_mode="stretch_width")

    def prepare(self, run: RunLike) -> dict:
        est = run.est
        M = est.aid_index.shape[0]
        cols: dict[str, dict] = {}
        t = np.asarray(est.t)[est.aid_index]
        for i in range(2):
            nu = est.innovation[:, i]
            sd = np.sqrt(est.S[:, i, i])
            idx = decimate(M, nu)
            cols[f"nu{i}"] = {"t": t[idx].astype(np.float32), "y": nu[idx].astype(np.float32)}
            bidx = decimate(M, sd)
            cols[f"band{i}"] = break_gaps({"t": t[bidx], "lo": -2 * sd[bidx], "hi": 2 * sd[bidx]})
        if M < 3:
            for i in range(2):
                cols[f"acf{i}"] = {"lag": [], "y": [], "zero": []}
            cols["bound"] = {"lag": [], "lo": [], "hi": []}
            return {"cols": cols, "verdict": "Too few aiding epochs for a whiteness test.", "white": None}
        w = inscore.whiteness(est.innovation, est.S)
        lags = w.lags[1:].astype(np.float32)
        for i in range(2):
            shift = -0.15 if i == 0 else 0.15
            cols[f"acf{i}"] = {"lag": lags + shift, "y": w.acf[1:, i].astype(np.float32),
                               "zero": np.zeros_like(lags)}
        ends = np.array([0.5, w.lags[-1] + 0.5], dtype=np.float32)
        cols["bound"] = {"lag": ends, "lo": np.full(2, -w.bound, np.float32),
                         "hi": np.full(2, w.bound, np.float32)}
        inside = [float(np.mean(np.abs(est.innovation[:, i]) <= 2 * np.sqrt(est.S[:, i, i])))
                  for i in range(2)]
        verdict = (f"**{w.verdict}** Inside ±2√S: position {inside[0]:.0%}, angle {inside[1]:.0%} "
                   f"of {M} epochs (about 95 % expected).")
        return {"cols": cols, "verdict": verdict, "white": w.white, "whiteness": w}

    def show(self, payload: dict) -> None:
        for key, data in payload["cols"].items():
            set_data(self.src[key], data)  # only what changed goes to the browser
        self.verdict.object = payload["verdict"]
