"""Metrics against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

import inscore
from inscore.evaluate.metrics import quadratic_form


def test_chi2_bounds_single_and_averaged():
    lo, hi = inscore.chi2_bounds(5)
    assert lo == pytest.approx(0.8312116, rel=1e-6) and hi == pytest.approx(12.832502, rel=1e-6)
    lo50, hi50 = inscore.chi2_bounds(5, runs=50)
    assert lo50 == pytest.approx(stats.chi2.ppf(0.025, 250) / 50)
    assert hi50 == pytest.approx(stats.chi2.ppf(0.975, 250) / 50)
    assert lo < lo50 < 5 < hi50 < hi


@pytest.mark.parametrize("dof, runs, confidence", [(1, 1, 0.95), (5, 1, 0.95), (5, 50, 0.95), (2, 200, 0.99),
                                                   (10, 1000, 0.5)])
def test_chi2_bounds_are_scipy_stats_to_the_last_bit(dof, runs, confidence):
    """chi2_bounds leaves scipy.stats out (a server process's start) and gives its numbers."""
    a = 1 - confidence
    assert inscore.chi2_bounds(dof, runs, confidence) == tuple(
        float(b) for b in stats.chi2.ppf([a / 2, 1 - a / 2], runs * dof) / runs)


@pytest.mark.parametrize("kw, name", [({"confidence": 1.0}, "confidence"),
                                      ({"confidence": 0.0}, "confidence"), ({"runs": 0}, "dof")])
def test_chi2_bounds_refuse_a_bad_argument_by_name(kw, name):
    with pytest.raises(ValueError, match=name):
        inscore.chi2_bounds(5, **kw)


def test_nees_nis_rmse_fraction():
    P = np.array([np.diag([1.0, 4.0]), np.diag([2.0, 2.0])])
    e = np.array([[1.0, 2.0], [2.0, 0.0]])
    assert np.allclose(inscore.nees(e, np.zeros_like(e), P), [2.0, 2.0])
    assert np.allclose(inscore.nis(e, P), [2.0, 2.0])
    assert np.allclose(inscore.rmse(e, 0 * e), [np.sqrt(2.5), np.sqrt(2.0)])
    assert inscore.fraction_inside(np.array([0.5, 1.5, 3.0]), (1.0, 2.0)) == pytest.approx(1 / 3)
    assert np.isnan(inscore.fraction_inside(np.array([]), (1.0, 2.0)))


def test_summarize_matches_its_parts():
    sim = inscore.simulate(inscore.Scenario(duration=30), seed=4)
    est = inscore.run_filter(sim)
    s = inscore.summarize(est, sim, settle=1.0)
    keep = est.t >= 1.0
    assert np.allclose(s.rmse, inscore.rmse(sim.x_true[keep], est.x_hat[keep]))
    ne = inscore.nees(sim.x_true[keep], est.x_hat[keep], est.P[keep])
    assert s.nees_mean == pytest.approx(ne.mean())
    assert 0.85 < s.nees_inside <= 1.0 and 0.85 < s.nis_inside <= 1.0
    assert np.allclose(est.nis, inscore.nis(est.innovation, est.S))


def test_compiled_nees_equals_the_batched_solve_and_falls_back():
    sim = inscore.simulate(inscore.Scenario(duration=20, outages=((5.0, 8.0),)), seed=1)
    est = inscore.run_filter(sim)
    fast = inscore.nees(sim.x_true, est.x_hat, est.P)
    slow = inscore.evaluate.metrics.quadratic_form(sim.x_true - est.x_hat, np.asarray(est.P))
    assert np.allclose(fast, slow, rtol=1e-12)
    P = np.array(est.P)
    P[:, 0, 4] = P[:, 4, 0] = 1e-6  # not block diagonal: the general path
    assert np.allclose(inscore.nees(sim.x_true, est.x_hat, P),
                       inscore.evaluate.metrics.quadratic_form(sim.x_true - est.x_hat, P), rtol=1e-12)
    P = np.array(est.P)
    P[3] = np.diag([1.0, 1.0, 0.0, 1.0, 1.0])  # singular: pseudo-inverse, no exception
    assert np.isfinite(inscore.nees(sim.x_true, est.x_hat, P)[3])


def test_nis_compiled_loop_is_the_closed_form_bit_for_bit():
    rng = np.random.default_rng(3)
    nu = rng.standard_normal((500, 2))
    A = rng.standard_normal((500, 2, 2))
    S = A @ A.transpose(0, 2, 1) + 0.1 * np.eye(2)
    S[7] = 0.0  # a diverged run: inf/nan, no warning, no exception
    a, b, c, d = S[:, 0, 0], S[:, 0, 1], S[:, 1, 0], S[:, 1, 1]
    n1, n2 = nu[:, 0], nu[:, 1]
    with np.errstate(all="ignore"):
        want = (d * n1 * n1 - (b + c) * n1 * n2 + a * n2 * n2) / (a * d - b * c)
    got = inscore.nis(nu, S)
    assert np.array_equal(got, want, equal_nan=True) and np.isnan(got[7])
    assert np.allclose(got[:7], quadratic_form(nu[:7], S[:7]), rtol=1e-10)
