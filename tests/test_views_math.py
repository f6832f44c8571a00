"""The mathematics tabs, server side: build each view, prepare it from a real run, show it,
and check that the sources and panes hold the engine's numbers."""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

import inscore
from app.views import Run, TabView
from app.views.consistency import ConsistencyView
from app.views.gain import GainView
from app.views.innovations import InnovationsView
from app.views.model import ModelView
from app.views.smoother import SmootherView
from app.views.step import StepView


class Ctx:
    def __init__(self):
        self.reruns = 0

    def rerun(self):
        self.reruns += 1


def make_run(tuning=None, **changes) -> Run:
    sc = inscore.Scenario(**{"duration": 20.0, "outages": ((8.0, 11.0),), **changes})
    tuning = inscore.Tuning() if tuning is None else tuning
    sim = inscore.simulate(sc, seed=2)
    return Run(sc, tuning, "direct", sim, inscore.run_filter(sim, tuning=tuning), {"seed": 2})


@pytest.fixture(scope="module")
def run():
    return make_run()


def _shown(view, run):
    ctx = Ctx()
    content = view.build(ctx)
    assert content is not None
    payload = view.prepare(run)
    view.show(payload)
    return ctx, payload


def _numbers(tex: str) -> np.ndarray:
    """The numbers of a LaTeX string (``a\\cdot 10^{b}`` read as ``aeb``)."""
    tex = re.sub(r"\\cdot 10\^\{(-?\d+)\}", r"e\1", tex)
    return np.array([float(x) for x in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", tex)])


_GRID = re.compile(r'<span class="mx" style="grid-template-columns:repeat\((\d+),auto\)">'
                   r"((?:<span>[^<]*(?:<sup>[^<]*</sup>)?</span>)*)</span>")


def _grids(html: str) -> list[np.ndarray]:
    """Every matrix grid of ``html`` as numbers, in its shape (the page shows
    ``a · 10<sup>b</sup>`` and the minus sign U+2212)."""
    out = []
    for m in _GRID.finditer(html):
        cells = re.findall(r"<span>(.*?)</span>", m[2].replace("<sup>", "e").replace("</sup>", ""))
        values = [float(c.replace("\u2212", "-").replace("\u2009·\u200910e", "e")) for c in cells]
        out.append(np.array(values).reshape(-1, int(m[1])))
    return out


def _block(html: str, label: str) -> np.ndarray:
    """The matrix that follows ``label =`` in an equation's HTML, as numbers (flat)."""
    start = html.index(label + " = ")
    return _grids(html[start:])[0].ravel()


def test_every_view_is_a_tabview():
    for cls in (ModelView, StepView, GainView, InnovationsView, ConsistencyView, SmootherView):
        assert issubclass(cls, TabView) and cls.title
        assert "What am I looking at?" in cls.text and "Try this" in cls.text


def test_model_view_shows_build_model(run):
    view = ModelView()
    _, payload = _shown(view, run)
    eu = inscore.build_model(run.scenario.replace(discretization="euler"), run.tuning)
    ex = inscore.build_model(run.scenario.replace(discretization="exact"), run.tuning)
    assert view.euler.text == payload["euler"] and view.exact.text == payload["exact"]
    for tex, m in ((view.euler.text, eu), (view.exact.text, ex)):
        np.testing.assert_allclose(_block(tex, r"\Phi"), m.Phi.ravel(), rtol=1e-3, atol=0)
        np.testing.assert_allclose(_block(tex, "Q_d"), m.Qd.ravel(), rtol=1e-3, atol=0)
        np.testing.assert_allclose(_block(tex, "R_d"), m.Rd.ravel(), rtol=1e-3)
    dPhi = _block(view.diff.text, r"\Phi_{exact} - \Phi_{Euler}")
    diff = ex.Phi - eu.Phi  # rounding residue (below 1e-12 of the largest entry) is shown as 0
    np.testing.assert_allclose(dPhi, diff.ravel(), rtol=1e-2, atol=1e-12 * np.max(np.abs(diff)))
    A = inscore.continuous_model(run.scenario.T1, run.scenario.T2)["A"]
    np.testing.assert_allclose(_block(view.continuous.text, "A"), A.ravel(), rtol=1e-3)
    assert "(11a)" in view.euler.text and "(13)" in view.euler.text and r"\(" in view.euler.text
    # Euler refused (h >= 2 T): the view says why and still shows exact
    bad = run.scenario.replace(discretization="exact", T2=0.004)
    p = view.prepare(Run(bad, run.tuning, "direct", run.sim, run.est))
    assert "T2" in p["euler"] and r"\Phi" in p["exact"]


def test_step_view_equals_run_filter(run):
    view = StepView()
    ctx, payload = _shown(view, run)
    M = run.est.aid_index.shape[0]
    assert view.slider.end == M - 1 and payload["j"] == 0
    view.epoch = 57
    payload = view.prepare(run)
    view.show(payload)
    st = payload["step"]
    k = int(run.est.aid_index[57])
    np.testing.assert_allclose(st.x_post, run.est.x_hat[k], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(st.P_post, run.est.P[k], rtol=1e-10, atol=1e-15)
    assert view.slider.value == 57 and f"k = {k}" in view.where.object
    np.testing.assert_allclose(_grids(view.divs["cov"].text)[-1], run.est.P[k], rtol=1e-3, atol=0)
    K = inscore.covariance_sequence(run.est.model, run.est.P.shape[0], run.est.aid_index).K[57]
    np.testing.assert_allclose(_grids(view.divs["gain"].text)[-1], K, rtol=1e-3)
    # the text a screen reader reads (the visually hidden alternative) holds the same numbers
    alt = view.divs["gain"].text.split("=")[-1]
    np.testing.assert_allclose(_numbers(alt), K.ravel(), rtol=1e-3)
    view.epoch = 10**6  # clipped to the last epoch
    assert view.prepare(run)["j"] == M - 1


def test_gain_view_dare_lines(run):
    view = GainView()
    _, payload = _shown(view, run)
    m = run.est.model
    a = run.scenario.aid_every
    Phi_m = np.linalg.matrix_power(m.Phi, a)
    Q_m = sum(np.linalg.matrix_power(m.Phi, i) @ m.process_cov @ np.linalg.matrix_power(m.Phi, i).T
              for i in range(a))
    P = solve_discrete_are(Phi_m.T, m.H.T, Q_m, m.Rd)
    K = P @ m.H.T @ np.linalg.inv(m.H @ P @ m.H.T + m.Rd)
    np.testing.assert_allclose(view.src["ss_prior0"].data["y"], np.sqrt(P[0, 0]), rtol=1e-6)
    np.testing.assert_allclose(view.src["Kss2"].data["y"], K[2, 0], rtol=1e-6)
    np.testing.assert_allclose(view.src["Kss4"].data["y"], K[4, 1], rtol=1e-6)
    gh = inscore.gain_history(run.est)
    k0 = np.asarray(view.src["K0"].data["y"])
    assert np.isnan(k0).sum() == 1  # the line breaks once, at the outage
    np.testing.assert_allclose(k0[~np.isnan(k0)], gh.K[:, 0, 0], rtol=1e-6)
    assert f"{gh.settle_epochs} epochs" in view.settle.object


def test_innovations_view(run):
    view = InnovationsView()
    _, payload = _shown(view, run)
    w = inscore.whiteness(run.est.innovation, run.est.S)
    np.testing.assert_allclose(view.src["acf0"].data["y"], w.acf[1:, 0], rtol=1e-6)
    np.testing.assert_allclose(view.src["bound"].data["hi"], w.bound, rtol=1e-6)
    hi = np.asarray(view.src["band1"].data["hi"])
    np.testing.assert_allclose(hi[~np.isnan(hi)], 2 * np.sqrt(run.est.S[:, 1, 1]), rtol=1e-6)
    assert view.verdict.object.startswith("**White")
    bad = make_run(inscore.Tuning(q_scale=0.01), duration=100.0)
    view.show(view.prepare(bad))
    assert view.verdict.object.startswith("**Coloured")


def test_consistency_view(run):
    view = ConsistencyView()
    view.runs = 20
    _, payload = _shown(view, run)
    mc = inscore.run_monte_carlo(run.scenario, runs=20, seed=0, tuning=run.tuning)
    lo, hi = inscore.chi2_bounds(5, 20)
    np.testing.assert_allclose(view.src["nees_band"].data["lo"], lo, rtol=1e-6)
    np.testing.assert_allclose(view.src["nees_band"].data["hi"], hi, rtol=1e-6)
    idx = np.searchsorted(mc.t.astype(np.float32), view.src["nees"].data["t"])
    np.testing.assert_allclose(view.src["nees"].data["y"], mc.nees[idx], rtol=1e-5)
    assert "N = 20 runs" in view.summary.object
    view.state = 2
    p = view.prepare(run)
    assert p["mc"] is payload["mc"]  # a state change reuses the Monte Carlo
    other_seed = Run(run.scenario, run.tuning, "direct", run.sim, run.est, {"seed": 9})
    assert view.prepare(other_seed)["mc"] is payload["mc"]  # and so does the one-run seed
    view.show(p)
    np.testing.assert_allclose(view.src["sigma"].data["y"][0], mc.sigma_t[0, 2], rtol=1e-6)
    assert "b1" in view._rmse_fig.title.text


def test_smoother_view(run):
    view = SmootherView()
    _, payload = _shown(view, run)
    sm = inscore.smooth(run.est)
    t = view.src["smooth"].data["t"]
    idx = np.searchsorted(run.est.t.astype(np.float32), t)
    np.testing.assert_allclose(view.src["smooth"].data["y"], sm.x_s[idx, 0], rtol=1e-5, atol=1e-6)
    assert view.src["outage"].data == {"x0": [8.0], "x1": [11.0]}
    rmse_s = inscore.rmse(run.sim.x_true, sm.x_s)
    assert f"{rmse_s[0]:.4g}" in view.table.object and "smoothed RMSE" in view.table.object
    # the smoothed band is narrower than the filter's inside the outage
    band_s, band_f = view.src["eband_s"].data, view.src["eband_f"].data
    mid = (band_s["t"] > 9) & (band_s["t"] < 10)
    assert np.all(band_s["hi"][mid] < band_f["hi"][mid])


def test_a_view_sends_only_the_sources_that_changed(run):
    """``app.figures.plots.set_data`` in the views' ``show``: the same payload again sends nothing, and a
    T1 move (the position channel only: the model's channels are decoupled) leaves the angle
    channel's gains and sigmas of the gain tab as they were."""
    from bokeh.document import Document

    view = GainView()
    doc = Document()
    doc.add_root(view.build(Ctx()).get_root(doc))
    view.show(view.prepare(run))
    sources = {id(s): k for k, s in view.src.items()}
    sent = []
    doc.on_change(lambda e: sent.append(sources[id(e.model)]) if id(getattr(e, "model", None)) in sources
                  else None)
    view.show(view.prepare(run))
    assert sent == []
    view.show(view.prepare(make_run(T1=2.0)))
    parts = ("K", "Kss", "prior", "post", "ss_prior", "ss_post")
    assert set(sent) == {f"{p}{i}" for i in (0, 1, 2) for p in parts}


def test_an_equation_shows_its_matrices_as_grids_and_its_symbols_as_tex():
    """``equation``: each matrix of numbers becomes a grid of the same numbers (rows and
    columns kept, ``a·10^b`` written as such), the TeX between them is left to MathJax inline,
    and TeX whose parts are not whole around a matrix goes to MathJax as one equation."""
    from app.views.common import equation, equation_html, matrix_tex

    A = np.array([[1.0, -4.967e-5, 0.0], [2.5e-9, 0.16, -0.01]])
    b = np.array([[0.5], [-3.0]])
    tex = rf"\Phi = {matrix_tex(A)}, \quad \mathbf y = {matrix_tex(b)}"
    html = equation_html(tex)
    grids = _grids(html)
    assert [g.shape for g in grids] == [(2, 3), (2, 1)]
    np.testing.assert_allclose(grids[0], A, rtol=1e-3)
    np.testing.assert_allclose(grids[1], b)
    # one part per group kept on a line: "Phi = [A]," and "y = [b]" wrap as wholes
    groups = re.findall(r'<span class="eq">(.*?)</span>(?= <span class="eq">|$)', html)
    assert len(groups) == 2 and groups[0].startswith(r"\(\Phi = \)") and groups[0].endswith(r"\(,\)")
    assert groups[1].startswith(r"\(\mathbf y = \)")
    assert "bmatrix" not in html and "$$" not in html
    assert "−4.967\u2009·\u200910<sup>−5</sup>" in html  # as typeset: minus sign, raised exponent
    # the visible part is hidden from screen readers, which read the text alternative
    full = equation(tex)
    assert '<span aria-hidden="true">' + html + "</span>" in full
    assert "Phi = [1 , -4.967e-5 , 0 ; 2.5e-9 , 0.16 , -0.01]" in full
    # braces open across a matrix: MathJax gets the whole equation
    whole = rf"\left( {matrix_tex(A)} \right)"
    assert equation_html(whole) == f"$$ {whole} $$"
    assert equation_html(r"\dot x = A x") == r"$$ \dot x = A x $$"  # no matrix, display math
