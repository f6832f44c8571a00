"""The model tab: the lab's continuous A, B, E, H and the discrete Phi, Delta, Gamma, H, Qd,
Rd for the current h, T1, T2, q and r, Euler and exact side by side with their difference.

Every matrix comes from :func:`inscore.build_model` / :func:`inscore.continuous_model` (the one
source of these numbers); this view only typesets them (Bokeh's bundled MathJax).
"""

from __future__ import annotations

import numpy as np

import inscore

from . import RunLike, TabContext, TabView
from .common import MATRIX_CSS, equation, markdown, matrix_tex

__all__ = ["ModelView"]

TEXT = (
    "**What am I looking at?** The model the filter runs on, with the numbers of the current "
    "settings. Top: the continuous model of the lab (eq. 2, 6 and 9), `x' = A x + B u + E w`. "
    "Below: its discretization `x(k+1) = Φ x(k) + Δ u(k) + Γ w(k)` (eq. 10), once with forward "
    "Euler (the lab's eq. 11 and 13: `Φ = I + hA`, `Qd = hQ`) and once exactly for an IMU that "
    "samples (each reading held over the step, the biases decaying as `exp(-h/T)`, `Γ = I`), "
    "and the difference exact minus Euler. `Rd = R / h_aid` in both.\n\n"
    "**Try this:** make h larger (0.05 s) and watch the Euler-exact difference of Φ grow in the "
    "bias entries `1 - h/T` against `exp(-h/T)`; then raise T1 to 5 s and watch it shrink."
)


def _eq(label: str, body: str, number: str = "") -> str:
    """One equation as its own inline block, its lab number in front."""
    tag = rf"\text{{({number})}}\quad " if number else ""
    return equation(f"{tag}{label} = {body}", BLOCK)


def _matrices(sc, tuning) -> dict:
    """Every matrix of the view as numbers (``None`` where a discretization is refused)."""
    par = tuning.resolve(sc)
    cm = inscore.continuous_model(sc.T1, sc.T2)
    out = {"A": cm["A"], "B": cm["B"], "E": cm["E"], "H": cm["H"], "Q": np.diag(par["q"]),
           "R": np.diag(par["r"]), "euler": None, "exact": None, "euler_error": "", "exact_error": ""}
    for disc in ("euler", "exact"):
        try:
            out[disc] = inscore.build_model(sc.replace(discretization=disc), tuning)
        except inscore.InscoreValueError as exc:
            out[f"{disc}_error"] = str(exc)
    return out


#: Each equation is a block that wraps on a narrow screen.
BLOCK = "display:inline-block; margin:0 1.5em 0.4em 0; vertical-align:middle"


class ModelView(TabView):
    """Continuous and discrete matrices, Euler against exact."""

    title = "Model"
    text = TEXT
    math = True

    def build(self, ctx: TabContext):
        import panel as pn
        from bokeh.models import Div

        self.ctx = ctx
        style = {"overflow-x": "auto", "font-size": "95%"}
        kw = {"styles": style, "stylesheets": [MATRIX_CSS], "sizing_mode": "stretch_width"}
        self.continuous = Div(text="", **kw)
        self.euler = Div(text="", **kw)
        self.exact = Div(text="", **kw)
        self.diff = Div(text="", **kw)
        self.header = markdown("", sizing_mode="stretch_width")
        return pn.Column(
            self.header,
            markdown("### Continuous model (lab eq. 2, 6, 9)"), pn.pane.Bokeh(self.continuous),
            markdown("### Forward Euler (lab eq. 11, 13)"), pn.pane.Bokeh(self.euler),
            markdown("### Exact (an IMU that samples)"), pn.pane.Bokeh(self.exact),
            markdown("### Exact minus Euler"), pn.pane.Bokeh(self.diff),
            sizing_mode="stretch_width")

    def prepare(self, run: RunLike) -> dict:
        sc, tuning = run.scenario, run.tuning
        mats = _matrices(sc, tuning)
        d = 4
        cont = "".join([
            _eq(r"\dot{\mathbf x}", r"A\mathbf x + B\mathbf u + E\mathbf w,\quad "
                r"\mathbf x = [x, v, b_1, \theta, b_2]^T", "2a, 9"),
            _eq("A", matrix_tex(mats["A"], d), "9"),
            _eq("B", matrix_tex(mats["B"], d), "2b, 9") + _eq("E", matrix_tex(mats["E"], d), "6"),
            _eq("H", matrix_tex(mats["H"], d), "9, 10b"),
            _eq("Q", matrix_tex(mats["Q"], d), "12") + _eq("R", matrix_tex(mats["R"], d), "12"),
        ])

        def disc(m, err, numbers):
            if m is None:
                return f"<p>{err}</p>"
            return "".join([
                _eq(r"\Phi", matrix_tex(m.Phi, d), numbers[0]),
                _eq(r"\Delta", matrix_tex(m.Delta, d), numbers[1]),
                _eq(r"\Gamma", matrix_tex(m.Gamma, d), numbers[2]),
                _eq(r"Q_d", matrix_tex(m.Qd, d), numbers[3]),
                _eq(r"R_d", matrix_tex(m.Rd, d), "13"),
            ])

        eu, ex = mats["euler"], mats["exact"]
        diff_tex = "<p>Only one discretization is possible here.</p>"
        if eu is not None and ex is not None:
            dQ = ex.process_cov - eu.process_cov
            diff_tex = "".join([
                _eq(r"\Phi_{exact} - \Phi_{Euler}", matrix_tex(ex.Phi - eu.Phi, 3)),
                _eq(r"\Delta_{exact} - \Delta_{Euler}", matrix_tex(ex.Delta - eu.Delta, 3)),
                _eq(r"(\Gamma Q_d \Gamma^T)_{exact} - (\Gamma Q_d \Gamma^T)_{Euler}", matrix_tex(dQ, 3)),
            ])
        header = (f"h = {sc.h:g} s, T1 = {sc.T1:g} s, T2 = {sc.T2:g} s, aiding every "
                  f"{sc.aid_interval:g} s; the run uses **{sc.discretization}**.")
        return {"continuous": cont, "euler": disc(eu, mats["euler_error"], ("11a", "11b", "11c", "13")),
                "exact": disc(ex, mats["exact_error"], ("", "", "", "")), "diff": diff_tex,
                "header": header, "matrices": mats}

    def show(self, payload: dict) -> None:
        self.continuous.text = payload["continuous"]
        self.euler.text = payload["euler"]
        self.exact.text = payload["exact"]
        self.diff.text = payload["diff"]
        self.header.object = payload["header"]
