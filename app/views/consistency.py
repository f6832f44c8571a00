"""The consistency tab: Monte Carlo over seeds with the gains reused
(:func:`inscore.run_monte_carlo`): run-averaged NEES and NIS with their N-run chi-square bands,
and the RMSE over the runs against the filter's predicted sigma, per state over time."""

from __future__ import annotations

import json
import threading

import numpy as np

import inscore

from ..figures.common import OKABE_ITO, STATE_COLORS, STATE_LABELS, break_gaps, decimate, figure_for
from ..figures.plots import set_data
from . import RunLike, TabContext, TabView
from .common import markdown
from .inputs import RangeInput

__all__ = ["ConsistencyView"]

TEXT = (
    "**What am I looking at?** One run's NEES is too noisy to judge a filter; Bar-Shalom's test "
    "averages N independent runs (new seeds, the same gains). Top: the N-run average NEES "
    "`e' P⁻¹ e` (needs the truth) and NIS `ν' S⁻¹ ν` (does not). A consistent filter keeps them "
    "inside the dashed 95 % bands `chi2(N·n)/N` (n = 5 states, 2 measurements); the band narrows "
    "as N grows. Bottom: the RMSE over the runs of one state against the σ the filter predicts: "
    "they should lie on top of each other.\n\n"
    "**Try this:** set 200 runs, then set the filter's Q scale to 0.1: the NEES climbs out of its "
    "band and the RMSE rises above the predicted σ: the filter is overconfident."
)
DEFAULT_RUNS = 50
#: The figures' names for a lab step (``consistency.nees`` ...).
FIGURE_NAMES = ("nees", "nis", "rmse")
#: Seed of the Monte Carlo (run i uses SeedSequence(MC_SEED).spawn(N)[i]).
MC_SEED = 0


class ConsistencyView(TabView):
    """N-run NEES/NIS with chi-square bands; RMSE against predicted sigma."""

    title = "Consistency"
    text = TEXT

    def __init__(self) -> None:
        self.runs = DEFAULT_RUNS  # read by prepare (worker thread)
        self.state = 0
        self._cache: tuple | None = None
        self._lock = threading.Lock()

    def build(self, ctx: TabContext):
        import panel as pn
        from bokeh.models import ColumnDataSource

        self.ctx = ctx
        self.runs_slider = RangeInput(label="Monte Carlo runs N", start=1, end=200,
                                      value=self.runs, sizing_mode="stretch_width")
        self.runs_slider.param.watch(self._on_runs, "value")
        self.state_select = pn.widgets.Select(label="State for RMSE against σ",
                                              options={lab: i for i, lab in enumerate(STATE_LABELS)},
                                              value=0, sizing_mode="stretch_width")
        self.state_select.param.watch(self._on_state, "value")
        self.src = {}
        figs = []
        for key, title, unit in (("nees", "Run-averaged NEES with its N-run 95 % band", "NEES"),
                                 ("nis", "Run-averaged NIS with its N-run 95 % band", "NIS")):
            f = figure_for(title, unit, x_range=figs[0].x_range if figs else None)
            s = self.src[key] = ColumnDataSource({"t": [], "y": []})
            f.line("t", "y", source=s, color=OKABE_ITO["blue"], line_width=1.5, legend_label=f"mean {unit}")
            b = self.src[f"{key}_band"] = ColumnDataSource({"t": [], "lo": [], "hi": []})
            f.line("t", "lo", source=b, color=OKABE_ITO["vermillion"], line_dash="dashed", line_width=2,
                   legend_label="95 % band")
            f.line("t", "hi", source=b, color=OKABE_ITO["vermillion"], line_dash="dashed", line_width=2)
            figs.append(f)
        f = figure_for("RMSE over the runs against the predicted σ", "error", x_range=figs[0].x_range)
        self.src["rmse"] = ColumnDataSource({"t": [], "y": []})
        self.src["sigma"] = ColumnDataSource({"t": [], "y": []})
        self._rmse_line = f.line("t", "y", source=self.src["rmse"], color=STATE_COLORS[0], line_width=2,
                                 legend_label="RMSE over runs")
        f.line("t", "y", source=self.src["sigma"], color=OKABE_ITO["black"], line_dash="dashed",
               line_width=2, legend_label="predicted σ")
        figs.append(f)
        self._rmse_fig = f
        for g in figs:
            g.legend.click_policy = "hide"
        self.summary = markdown("", sizing_mode="stretch_width")
        self._panes = {n: pn.pane.Bokeh(g, sizing_mode="stretch_width")
                       for n, g in zip(FIGURE_NAMES, figs, strict=True)}
        return pn.Column(pn.Row(self.runs_slider, self.state_select, sizing_mode="stretch_width"),
                         self.summary, *self._panes.values(), sizing_mode="stretch_width")

    def figure_names(self) -> tuple[str, ...]:
        """The lab's names of the three figures: NEES, NIS, the RMSE against sigma."""
        return FIGURE_NAMES

    def figure_pane(self, name: str):
        """The pane of figure ``name`` (once built)."""
        return self._panes[name]

    def _on_runs(self, event) -> None:
        self.runs = int(event.new)
        self.ctx.rerun()

    def _on_state(self, event) -> None:
        self.state = int(event.new)
        self.ctx.rerun()

    def monte_carlo(self, run, runs: int):
        """The Monte Carlo of this run's scenario and tuning over ``runs`` seeds (cached: a state or
        a one-run seed change reuses it). The direct filter's compiled path; the three modes
        give the same numbers."""
        seed = MC_SEED  # the runs are the seeds: the one-run seed control does not change them
        key = (json.dumps(run.scenario.to_dict(), sort_keys=True, default=str),
               json.dumps(run.tuning.to_dict(), sort_keys=True, default=str), runs, seed)
        with self._lock:
            if self._cache is not None and self._cache[0] == key:
                return self._cache[1]
        mc = inscore.run_monte_carlo(run.scenario, runs=runs, seed=seed, mode="direct", tuning=run.tuning)
        with self._lock:
            self._cache = (key, mc)
        return mc

    def prepare(self, run: RunLike) -> dict:
        runs = int(np.clip(self.runs, 1, 200))
        i = int(np.clip(self.state, 0, 4))
        mc = self.monte_carlo(run, runs)
        per_sample, per_epoch = inscore.monte_carlo_series(mc)
        t = per_sample["t"]
        N, M = t.shape[0], per_epoch["t"].shape[0]
        cols: dict[str, dict] = {}
        for key, src, n in (("nees", per_sample, N), ("nis", per_epoch, M)):
            idx = decimate(n, src[key])
            cols[key] = {"t": src["t"][idx].astype(np.float32), "y": src[key][idx].astype(np.float32)}
            if key == "nis":
                cols[key] = break_gaps(cols[key])
            ends = np.array([src["t"][0], src["t"][-1]], dtype=np.float32) if n else np.zeros(0, np.float32)
            lo, hi = mc.nees_bounds if key == "nees" else mc.nis_bounds
            cols[f"{key}_band"] = {"t": ends, "lo": np.full(ends.shape, lo, np.float32),
                                   "hi": np.full(ends.shape, hi, np.float32)}
        name = inscore.STATE_NAMES[i]
        for key in ("rmse", "sigma"):
            y = per_sample[f"{key}_{name}"]
            idx = decimate(N, y)
            cols[key] = {"t": t[idx].astype(np.float32), "y": y[idx].astype(np.float32)}
        nees_in, nis_in = mc.nees_inside(1.0), mc.nis_inside(1.0)
        lo, hi = mc.nees_bounds
        summary = (f"**N = {runs} runs** (seed {mc.seed}): averaged NEES inside [{lo:.2f}, {hi:.2f}] "
                   f"{nees_in:.0%} of the time after 1 s, NIS inside [{mc.nis_bounds[0]:.2f}, "
                   f"{mc.nis_bounds[1]:.2f}] {nis_in:.0%} (95 % expected for a consistent filter). "
                   "RMSE / σ per state: "
                   + ", ".join(f"{s} {r / max(sg, 1e-300):.2f}" for s, r, sg in
                               zip(inscore.STATE_NAMES, mc.rmse, mc.sigma, strict=True)) + ".")
        return {"cols": cols, "summary": summary, "state": i, "unit": STATE_LABELS[i], "mc": mc}

    def show(self, payload: dict) -> None:
        for key, data in payload["cols"].items():
            set_data(self.src[key], data)  # only what changed goes to the browser
        i = payload["state"]
        self._rmse_line.glyph.line_color = STATE_COLORS[i]
        self._rmse_fig.yaxis.axis_label = payload["unit"]
        self._rmse_fig.title.text = f"RMSE over the runs against the predicted σ: {payload['unit']}"
        self.summary.object = payload["summary"]
