"""The gain tab: K(t) per state and measurement, sqrt(diag P) before and after each update
(log axis), the steady state of the DARE as dashed lines, and when the filter settles
(:func:`inscore.gain_history`)."""

from __future__ import annotations

import numpy as np

import inscore

from ..figures.common import OKABE_ITO, STATE_COLORS, STATE_LABELS, break_gaps, decimate, figure_for
from ..figures.plots import set_data
from . import RunLike, TabContext, TabView
from .common import markdown

__all__ = ["GainView"]

TEXT = (
    "**What am I looking at?** How the filter learns. Top: the Kalman gain `K` (eq. 15) of each "
    "state at every aiding epoch, for the position measurement (x, v, b1) and the angle measurement "
    "(θ, b2). Bottom: the standard deviation `sqrt(diag P)` of each state just before (prior, thin) "
    "and just after (posterior, thick) each update, on a log axis. The dashed lines are the steady "
    "state from the discrete algebraic Riccati equation (`scipy.linalg.solve_discrete_are` over one "
    "aiding interval): the filter converges to them. What sets the settling time: a noisier aiding "
    "(larger r) is averaged over more epochs; more frequent aiding settles in fewer seconds; longer "
    "bias correlation times T1, T2 make the biases observable.\n\n"
    "**Try this:** raise T1 to 5 s and watch K for b1 grow and its sigma fall: the accelerometer "
    "bias becomes observable and the filter locks on."
)

#: (state, measurement column) pairs that carry a gain in the lab's model.
POS_STATES, ANG_STATES = (0, 1, 2), (3, 4)
SIGMA_GROUPS = (("σ of x, v, b1 (prior thin, posterior thick)", POS_STATES),
                ("σ of θ, b2 (prior thin, posterior thick)", ANG_STATES))


class GainView(TabView):
    """Gain and covariance convergence with the DARE steady state."""

    title = "Gain and covariance"
    text = TEXT

    def build(self, ctx: TabContext):
        import panel as pn
        from bokeh.models import ColumnDataSource

        self.ctx = ctx
        self.src = {}
        figs = []
        for states, name in ((POS_STATES, "position"), (ANG_STATES, "angle")):
            f = figure_for(f"Kalman gain K for the {name} measurement (eq. 15)",
                           "K (state unit / meas. unit)", x_range=figs[0].x_range if figs else None)
            for i in states:
                s = self.src[f"K{i}"] = ColumnDataSource({"t": [], "y": []})
                f.line("t", "y", source=s, color=STATE_COLORS[i], line_width=2,
                       legend_label=f"K {STATE_LABELS[i].split()[0]}")
                d = self.src[f"Kss{i}"] = ColumnDataSource({"t": [], "y": []})
                f.line("t", "y", source=d, color=STATE_COLORS[i], line_dash="dashed", line_width=1.5)
            f.legend.click_policy = "hide"
            f.legend.location = "top_right"
            figs.append(f)
        for title, states in SIGMA_GROUPS:
            f = figure_for(title, "σ (state unit)", y_log=True, x_range=figs[0].x_range)
            for i in states:
                for part, width in (("prior", 1), ("post", 2.5)):
                    s = self.src[f"{part}{i}"] = ColumnDataSource({"t": [], "y": []})
                    f.line("t", "y", source=s, color=STATE_COLORS[i], line_width=width,
                           legend_label=STATE_LABELS[i] if part == "post" else f"{STATE_LABELS[i]} prior")
                for part, width in (("prior", 1), ("post", 2)):
                    d = self.src[f"ss_{part}{i}"] = ColumnDataSource({"t": [], "y": []})
                    f.line("t", "y", source=d, color=STATE_COLORS[i], line_dash="dashed", line_width=width)
            f.legend.click_policy = "hide"
            figs.append(f)
        self.settle = markdown("", sizing_mode="stretch_width")
        self.settle.styles = {"color": OKABE_ITO["black"]}
        return pn.Column(self.settle,
                         *(pn.pane.Bokeh(f, sizing_mode="stretch_width") for f in figs),
                         sizing_mode="stretch_width")

    def prepare(self, run: RunLike) -> dict:
        gh = inscore.gain_history(run.est)
        t = gh.t_aid
        M = t.shape[0]
        cols: dict[str, dict] = {}
        span = np.array([t[0], t[-1]], dtype=np.float32) if M else np.zeros(0, np.float32)
        for i in range(5):
            m = 0 if i in POS_STATES else 1
            k = gh.K[:, i, m]
            idx = decimate(M, k)
            cols[f"K{i}"] = break_gaps({"t": t[idx], "y": k[idx]})
            for part, sig in (("prior", gh.sigma_prior[:, i]), ("post", gh.sigma_post[:, i])):
                idx = decimate(M, sig)
                cols[f"{part}{i}"] = break_gaps({"t": t[idx], "y": sig[idx]})
            ss = gh.steady
            for key, v in ((f"Kss{i}", None if ss is None else ss.K[i, m]),
                           (f"ss_prior{i}", None if ss is None else ss.sigma_prior[i]),
                           (f"ss_post{i}", None if ss is None else ss.sigma_post[i])):
                cols[key] = _flat(span, v)
        return {"cols": cols, "settle": settle_text(gh, run.scenario), "history": gh}

    def show(self, payload: dict) -> None:
        for key, data in payload["cols"].items():
            set_data(self.src[key], data)  # only what changed goes to the browser
        self.settle.object = payload["settle"]


def _flat(span: np.ndarray, value) -> dict[str, np.ndarray]:
    """A dashed steady-state line over ``span`` (none when there is no steady state)."""
    if value is None or span.shape[0] == 0:
        return {"t": np.zeros(0, np.float32), "y": np.zeros(0, np.float32)}
    return {"t": span, "y": np.full(2, value, np.float32)}


def settle_text(gh, sc) -> str:
    """One line: when the gains settle, and the steady-state sigma of the biases."""
    if gh.steady is None:
        return "The Riccati equation has no steady state here (a zero noise density?)."
    if gh.settle_epochs is None:
        return (f"The gains do not settle to within {gh.tol:.0%} of the steady state before the run "
                "ends or the first outage.")
    ss = gh.steady
    return (f"**Settled after {gh.settle_epochs} epochs** (t = {gh.settle_time:.2f} s): every gain within "
            f"{gh.tol:.0%} of the DARE steady state. Steady posterior σ: x {ss.sigma_post[0]:.3g} m, "
            f"b1 {ss.sigma_post[2]:.3g} m/s², θ {ss.sigma_post[3]:.3g} rad, b2 {ss.sigma_post[4]:.3g} rad/s "
            f"(aiding every {sc.aid_interval:g} s, T1 = {sc.T1:g} s, T2 = {sc.T2:g} s, "
            f"r1 = {sc.r1:g}, r2 = {sc.r2:g}).")
