"""The analysis functions against the filter's arrays, scipy's DARE and seeded mistunings."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

import inscore

OUT = inscore.Scenario(duration=30.0, T1=5.0, outages=((10.0, 14.0),))


@pytest.fixture(scope="module")
def run():
    sim = inscore.simulate(OUT, seed=4)
    return sim, inscore.run_filter(sim, mode="indirect-feedback")


def test_filter_step_equals_run_filter(run):
    sim, est = run
    K = inscore.covariance_sequence(est.model, sim.t.shape[0], est.aid_index).K
    M = est.aid_index.shape[0]
    after_outage = int(np.searchsorted(sim.t_aid, 14.0))
    for j in (0, 1, 5, after_outage, M // 2, M - 1):
        st = inscore.filter_step(est, sim, j)
        k = st.k
        assert k == est.aid_index[j] and st.t == est.t[k]
        np.testing.assert_allclose(st.x_post, est.x_hat[k], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(st.P_post, est.P[k], rtol=1e-10, atol=1e-15)
        np.testing.assert_allclose(st.innovation, est.innovation[j], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(st.S, est.S[j], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(st.K, K[j], rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(st.x_post - st.K @ st.innovation, st.x_prior, rtol=1e-12, atol=1e-12)
        if k + 1 < sim.t.shape[0]:
            np.testing.assert_allclose(st.x_next, est.x_hat[k + 1], rtol=1e-10, atol=1e-12)
            np.testing.assert_allclose(st.P_next, est.P[k + 1], rtol=1e-10, atol=1e-15)
    with pytest.raises(inscore.InscoreValueError, match="epoch"):
        inscore.filter_step(est, sim, M)


def _dare(model, m):
    Phi_m = np.linalg.matrix_power(model.Phi, m)
    Q_m = sum(np.linalg.matrix_power(model.Phi, i) @ model.process_cov
              @ np.linalg.matrix_power(model.Phi, i).T for i in range(m))
    return solve_discrete_are(Phi_m.T, model.H.T, Q_m, model.Rd)


@pytest.mark.parametrize("disc", ["euler", "exact"])
def test_steady_state_equals_dare(disc):
    sc = inscore.Scenario(duration=60.0, discretization=disc)
    sim = inscore.simulate(sc, seed=1)
    est = inscore.run_filter(sim)
    gh = inscore.gain_history(est)
    P_ref = _dare(est.model, sc.aid_every)
    np.testing.assert_allclose(gh.steady.P_prior, P_ref, rtol=1e-9, atol=1e-15)
    # the filter converges to it: its last prior and gain
    np.testing.assert_allclose(gh.sigma_prior[-1], np.sqrt(np.diag(P_ref)), rtol=1e-9)
    np.testing.assert_allclose(gh.sigma_post[-1], gh.steady.sigma_post, rtol=1e-9)
    np.testing.assert_allclose(gh.K[-1], gh.steady.K, rtol=1e-9, atol=1e-14)
    # "settled": within 1 % from that epoch on, not at the epoch before
    s = gh.settle_epochs
    assert 1 <= s < 200
    big = np.abs(gh.steady.K) > 1e-9 * np.max(np.abs(gh.steady.K))  # the structural zeros are out

    def rel(j):
        return np.max(np.abs(gh.K[j][big] - gh.steady.K[big]) / np.abs(gh.steady.K[big]))

    assert rel(s) <= 0.01 < rel(s - 1)
    assert gh.settle_time == pytest.approx(est.t[est.aid_index[s]])


def test_settling_depends_on_the_model():
    """Noisier aiding (larger r1) is averaged over more epochs: the gain settles later."""
    def settle(**kw):
        sim = inscore.simulate(inscore.Scenario(duration=60.0, **kw), seed=0)
        return inscore.gain_history(inscore.run_filter(sim)).settle_epochs
    assert settle(r1=1e-5) < settle() < settle(r1=0.1)
    assert settle(aid_interval=0.02) > settle(aid_interval=0.5)


def test_gain_history_with_outage(run):
    sim, est = run
    gh = inscore.gain_history(est)
    gap = np.flatnonzero(np.diff(gh.t_aid) > 1.0)[0] + 1  # first epoch after the outage
    # the prior sigma of position jumps after the outage, the update brings it down
    assert gh.sigma_prior[gap, 0] > 3 * gh.sigma_prior[gap - 1, 0]
    assert np.all(gh.sigma_post <= gh.sigma_prior + 1e-15)
    assert gh.K.shape == (est.aid_index.shape[0], 5, 2)


def _innovations(tuning, seed=2):
    sc = inscore.Scenario(duration=100.0)
    est = inscore.run_filter(inscore.simulate(sc, seed=seed), tuning=tuning)
    return inscore.whiteness(est.innovation, est.S)


@pytest.mark.parametrize("seed", [2, 3, 4])
def test_whiteness_quiet_when_matched(seed):
    w = _innovations(inscore.Tuning(), seed)
    assert w.white, w.verdict
    assert w.verdict.startswith("White")
    assert w.lags[-1] == 50 and w.acf[0].tolist() == [1.0, 1.0]
    assert np.all(w.outside <= 8)
    assert w.bound == pytest.approx(1.96 / np.sqrt(1001))


@pytest.mark.parametrize("tuning", [inscore.Tuning(q_scale=0.01), inscore.Tuning(r_scale=100.0),
                                    inscore.Tuning(q_scale=100.0)], ids=["Q/100", "R*100", "Q*100"])
def test_whiteness_fires_when_mistuned(tuning):
    w = _innovations(tuning)
    assert not w.white
    assert w.verdict.startswith("Coloured")
    assert np.min(w.p_value) < 1e-4 and np.max(w.outside) >= 3
    from scipy import stats

    assert w.p_value.tolist() == stats.chi2.sf(w.q_stat, w.lags[-1]).tolist()  # scipy.special's, same bits


def test_whiteness_bad_input():
    with pytest.raises(inscore.InscoreValueError, match="max_lag"):
        inscore.whiteness(np.zeros((10, 2)), np.ones((10, 2, 2)), max_lag=0)


def test_monte_carlo_series_matched_inside_mistuned_outside():
    sc = inscore.Scenario(duration=20.0)
    good = inscore.run_monte_carlo(sc, runs=40, seed=1)
    bad = inscore.run_monte_carlo(sc, runs=40, seed=1, tuning=inscore.Tuning(q_scale=0.05))
    for mc, inside in ((good, True), (bad, False)):
        per_sample, per_epoch = inscore.monte_carlo_series(mc)
        assert len({v.shape[0] for v in per_sample.values()}) == 1
        assert len({v.shape[0] for v in per_epoch.values()}) == 1
        assert per_sample["nees_lo"][0] == pytest.approx(inscore.chi2_bounds(5, 40)[0])
        keep = per_sample["t"] >= 1.0
        frac = np.mean((per_sample["nees"][keep] >= per_sample["nees_lo"][keep])
                       & (per_sample["nees"][keep] <= per_sample["nees_hi"][keep]))
        ratio = per_sample["rmse_x"][keep].mean() / per_sample["sigma_x"][keep].mean()
        nis_frac = np.mean((per_epoch["nis"] >= per_epoch["nis_lo"])
                           & (per_epoch["nis"] <= per_epoch["nis_hi"]))
        if inside:
            assert frac >= 0.9 and nis_frac >= 0.9 and 0.8 < ratio < 1.2
        else:
            assert frac < 0.3 and nis_frac < 0.5 and ratio > 1.5
