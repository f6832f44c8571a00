"""The step tab: one step of the filter with numbers. A slider picks an aiding epoch; the
page shows eq. 15-18 there, each quantity as its matrix or vector (:func:`inscore.filter_step`,
the lab's reference equations, equal to :func:`inscore.run_filter`'s arrays)."""

from __future__ import annotations

import numpy as np

import inscore

from . import RunLike, TabContext, TabView
from .common import MATRIX_CSS, equation, markdown, matrix_tex, vector_tex
from .inputs import RangeInput

__all__ = ["StepView"]

TEXT = (
    "**What am I looking at?** The Kalman filter of the lab at one aiding epoch, with the numbers "
    "of this run. From the prior `x̄, P̄` (eq. 14 at the start, eq. 18 from the step before), the "
    "innovation covariance `S` and the gain `K` (eq. 15), the update of the state (eq. 16) and of its "
    "covariance (eq. 17, Joseph form), and the prediction to the next sample (eq. 18; the report's "
    "`Φ + x̂` is a typo for `Φ x̂`). Move the slider through the epochs.\n\n"
    "**Try this:** compare epoch 0 with epoch 50: the gain shrinks as `P̄` does, and after an "
    "outage (switch one on) the first epoch has a large `P̄` and a gain close to 1 for position."
)


def _eq(body: str, number: str) -> str:
    return equation(rf"\text{{({number})}}\quad {body}")


def step_tex(st) -> dict[str, str]:
    """The LaTeX of one :class:`inscore.FilterStep`, by part."""
    d = 4
    return {
        "prior": _eq(rf"\bar{{\mathbf x}}({st.k}) = {vector_tex(st.x_prior, d)}, \quad "
                     rf"\bar P({st.k}) = {matrix_tex(st.P_prior, d)}", "14, 18"),
        "gain": _eq(rf"S = H \bar P H^T + R_d = {matrix_tex(st.S, d)}, \quad K = \bar P H^T S^{{-1}} = "
                    rf"{matrix_tex(st.K, d)}", "15"),
        "update": _eq(rf"\mathbf y - H \bar{{\mathbf x}} = {vector_tex(st.y, d)} - "
                      rf"{vector_tex(st.y - st.innovation, d)} = {vector_tex(st.innovation, d)}, \quad "
                      rf"\hat{{\mathbf x}} = \bar{{\mathbf x}} + K(\mathbf y - H\bar{{\mathbf x}}) = "
                      rf"{vector_tex(st.x_post, d)}", "16"),
        "cov": _eq(rf"\hat P = (I - KH)\bar P (I - KH)^T + K R_d K^T = {matrix_tex(st.P_post, d)}", "17"),
        "next": _eq(rf"\bar{{\mathbf x}}({st.k + 1}) = \Phi \hat{{\mathbf x}} + \Delta \mathbf u = "
                    rf"{vector_tex(st.x_next, d)}, \; \mathbf u = {vector_tex(st.u, d)}, \quad "
                    rf"\bar P({st.k + 1}) = \Phi \hat P \Phi^T + \Gamma Q_d \Gamma^T = "
                    rf"{matrix_tex(st.P_next, d)}", "18a, 18b"),
    }


class StepView(TabView):
    """Eq. 15-18 with numbers at the aiding epoch the slider picks."""

    title = "One step"
    text = TEXT
    math = True

    def __init__(self) -> None:
        self.epoch = 0  # read by prepare (worker thread); set on the document thread

    def build(self, ctx: TabContext):
        import panel as pn
        from bokeh.models import Div

        self.ctx = ctx
        self.slider = RangeInput(label="Aiding epoch j", start=0, end=1, value=0,
                                 sizing_mode="stretch_width")
        self.slider.param.watch(self._on_slider, "value")
        self.where = markdown("", sizing_mode="stretch_width")
        style = {"overflow-x": "auto"}
        self.divs = {k: Div(text="", styles=style, stylesheets=[MATRIX_CSS], sizing_mode="stretch_width")
                     for k in ("prior", "gain", "update", "cov", "next")}
        return pn.Column(self.slider,
                         self.where, *(pn.pane.Bokeh(d) for d in self.divs.values()),
                         sizing_mode="stretch_width")

    def _on_slider(self, event) -> None:
        if int(event.new) == self.epoch:  # show() moved the cursor to the epoch on screen
            return
        self.epoch = int(event.new)
        self.ctx.rerun()

    def prepare(self, run: RunLike) -> dict:
        est = run.est
        M = est.aid_index.shape[0]
        if M == 0:
            return {"M": 0, "j": 0, "where": "This run has no aiding epoch.", "tex": None, "step": None}
        j = int(np.clip(self.epoch, 0, M - 1))
        st = inscore.filter_step(est, run.sim, j)
        where = (f"Epoch j = {j} of {M}, sample k = {st.k}, t = {st.t:.3f} s. "
                 f"State order `[x, v, b1, θ, b2]`, measurements `[position, angle]`.")
        return {"M": M, "j": j, "where": where, "tex": step_tex(st), "step": st}

    def show(self, payload: dict) -> None:
        M = payload["M"]
        self.slider.end = max(1, M - 1)
        self.slider.disabled = M <= 1
        if self.slider.value != payload["j"]:
            self.epoch = payload["j"]
            self.slider.value = payload["j"]
        self.where.object = payload["where"]
        tex = payload["tex"] or {}
        for k, d in self.divs.items():
            d.text = tex.get(k, "")
