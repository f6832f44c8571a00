"""Discretization against the report's equations and closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad_vec
from scipy.linalg import expm
from scipy.signal import cont2discrete

import inscore
from inscore.discretize import continuous_model


def test_euler_matches_report_eq_4_7_11():
    h, T1, T2 = 0.01, 0.5, 0.2
    m = inscore.build_model(inscore.Scenario(h=h, T1=T1, T2=T2))
    # eq. 4: the [x, v] and theta part of Phi and Delta
    assert np.array_equal(m.Phi[np.ix_([0, 1, 3], [0, 1, 3])],
                          np.array([[1, h, 0], [0, 1, 0], [0, 0, 1]]))
    assert np.array_equal(m.Delta, np.array([[0, 0], [h, 0], [0, 0], [0, h], [0, 0]]))
    # eq. 7: the biases
    assert m.Phi[2, 2] == 1 - h / T1 and m.Phi[4, 4] == 1 - h / T2
    # eq. 11: Phi = I + hA with the report's A; the bias columns carry -h because the bias
    # adds to the reading here (a_m = a + b1), the report's A has +1 (a_m = a - b1).
    A_report = np.zeros((5, 5))
    A_report[0, 1] = A_report[1, 2] = A_report[3, 4] = 1.0
    A_report[2, 2], A_report[4, 4] = -1 / T1, -1 / T2
    sign = np.ones((5, 5))
    sign[1, 2] = sign[3, 4] = -1.0
    assert np.array_equal(m.Phi, np.eye(5) + h * A_report * sign)
    # eq. 13: Qd = hQ, Rd = R / h_aid
    sc = inscore.Scenario()
    assert np.allclose(m.Qd, h * np.diag([sc.q1, sc.q2, sc.q3, sc.q4]), rtol=0, atol=0)
    assert np.allclose(m.Rd, np.diag([sc.r1, sc.r2]) / sc.aid_interval, rtol=1e-15)
    # Gamma = E maps w1..w4 onto v, b1, theta, b2
    assert np.array_equal(np.abs(m.Gamma), np.eye(5)[:, [1, 2, 3, 4]])


@pytest.mark.parametrize("T,q,h", [(0.5, 0.16, 0.01), (0.2, 0.1, 0.05), (3.0, 2.0, 0.7)])
def test_exact_gauss_markov_closed_form(T, q, h):
    phi, var = inscore.gauss_markov(T, q, h, "exact")
    assert phi == pytest.approx(np.exp(-h / T), rel=1e-15)
    sigma2 = q * T / 2
    assert var == pytest.approx(sigma2 * (1 - np.exp(-2 * h / T)), rel=1e-13)
    # and the same numbers from the 5-state exact model
    m = inscore.build_model(inscore.Scenario(T1=T, q2=q, h=h, aid_interval=h,
                                             discretization="exact"))
    assert m.Phi[2, 2] == pytest.approx(np.exp(-h / T), rel=1e-13)
    assert m.process_cov[2, 2] == pytest.approx(sigma2 * (1 - np.exp(-2 * h / T)), rel=1e-10)


def _sampled_imu_model(h, T1, T2, q):
    """The exact model of an IMU that samples, written out entry by entry (the derivation in
    inscore.discretize.exact and docs/model-discretization.md)."""
    q1, q2, q3, q4 = q
    Phi = np.eye(5)
    Phi[0, 1] = h
    Phi[0, 2] = -h * h / 2
    Phi[1, 2] = -h
    Phi[2, 2] = np.exp(-h / T1)
    Phi[3, 4] = -h
    Phi[4, 4] = np.exp(-h / T2)
    Delta = np.array([[h * h / 2, 0], [h, 0], [0, 0], [0, h], [0, 0]])
    Qd = np.zeros((5, 5))
    Qd[0, 0] = q1 * h**3 / 4
    Qd[0, 1] = Qd[1, 0] = q1 * h**2 / 2
    Qd[1, 1] = q1 * h
    Qd[2, 2] = q2 * T1 / 2 * -np.expm1(-2 * h / T1)
    Qd[3, 3] = q3 * h
    Qd[4, 4] = q4 * T2 / 2 * -np.expm1(-2 * h / T2)
    return Phi, Delta, Qd


@pytest.mark.parametrize("h, T1, T2", [(0.01, 0.5, 0.2), (0.05, 0.25, 0.01), (0.1, 0.02, 0.01),
                                       (0.1, 0.02, 0.1), (1e-4, 1e4, 1e4)])
def test_exact_is_the_sampled_imu_closed_form(h, T1, T2):
    """h/T from 1e-8 to 10 (the parameter table's extremes) and h/T = 5."""
    q = (0.01, 0.16, 0.0025, 0.1)
    sc = inscore.Scenario(h=h, T1=T1, T2=T2, q1=q[0], q2=q[1], q3=q[2], q4=q[3], duration=1.0,
                          aid_interval=h, discretization="exact")
    m = inscore.build_model(sc)
    Phi, Delta, Qd = _sampled_imu_model(h, T1, T2, q)
    np.testing.assert_allclose(m.Phi, Phi, rtol=1e-12, atol=0)
    np.testing.assert_allclose(m.Delta, Delta, rtol=1e-12, atol=0)
    np.testing.assert_allclose(m.Qd, Qd, rtol=1e-10, atol=0)
    assert np.array_equal(m.Gamma, np.eye(5)) and np.array_equal(m.process_cov, m.Qd)
    # Qd symmetric positive semi-definite, of rank 4 (the held sample moves x and v together)
    assert np.array_equal(m.Qd, m.Qd.T)
    ev = np.linalg.eigvalsh(m.Qd / np.abs(m.Qd).max())
    assert ev.min() >= -1e-12 and np.sum(ev > 1e-12) == 4
    # the kinematic block and Delta are scipy's zero-order hold of the kinematics
    cm = continuous_model(T1, T2)
    Ad, Bd, *_ = cont2discrete((cm["A"], cm["B"], cm["H"], np.zeros((2, 2))), h, method="zoh")
    kin = np.ix_([0, 1, 3], [0, 1, 3])
    np.testing.assert_allclose(m.Phi[kin], Ad[kin], rtol=1e-12, atol=0)
    np.testing.assert_allclose(m.Delta, Bd, rtol=1e-12, atol=1e-300)


def test_exact_bias_variance_is_the_continuous_gauss_markov_integral():
    """The biases are continuous Gauss-Markov processes: their block of Qd is the integral
    int_0^h e^(-2s/T) q ds, here by quadrature (an oracle independent of Van Loan)."""
    sc = inscore.Scenario(h=0.05, T1=0.03, T2=0.4, discretization="exact")
    m = inscore.build_model(sc)
    for i, T, q in ((2, sc.T1, sc.q2), (4, sc.T2, sc.q4)):
        integral, _ = quad_vec(lambda s, T=T, q=q: q * np.exp(-2 * s / T), 0, sc.h, epsrel=1e-13)
        assert m.Qd[i, i] == pytest.approx(integral, rel=1e-11)
        assert m.Phi[i, i] == pytest.approx(float(expm(np.array([[-sc.h / T]]))[0, 0]), rel=1e-14)


def test_exact_tends_to_euler_to_first_order():
    """Phi, Delta and Gamma Qd Gamma' of exact and Euler differ by O(h^2): ten times smaller
    h, a hundred times smaller difference."""
    def diffs(h):
        sc = inscore.Scenario(h=h, aid_interval=10 * h, duration=1.0)
        eu = inscore.build_model(sc)
        ex = inscore.build_model(sc.replace(discretization="exact"))
        return [np.abs(ex.Phi - eu.Phi).max(), np.abs(ex.Delta - eu.Delta).max(),
                np.abs(ex.process_cov - eu.process_cov).max()]

    for d1, d2 in zip(diffs(1e-3), diffs(1e-4), strict=True):
        assert d1 / d2 == pytest.approx(100, rel=0.05)


def test_exact_refuses_a_noise_that_drives_both_a_bias_and_the_kinematics():
    cm = continuous_model(0.5, 0.2)
    E = cm["E"].copy()
    E[2, 0] = 1.0  # w1 would also drive b1
    with pytest.raises(inscore.InscoreValueError, match="bias and the kinematics"):
        inscore.exact(cm["A"], cm["B"], E, np.eye(4), 0.01)
    Q = np.eye(4)
    Q[0, 1] = Q[1, 0] = 0.5  # w1 correlated with b1's noise
    with pytest.raises(inscore.InscoreValueError, match="bias and the kinematics"):
        inscore.exact(cm["A"], cm["B"], cm["E"], Q, 0.01)


def _bias_scenario(ratio: float, disc: str) -> inscore.Scenario:
    """h = 0.1 s, T1 = T2 = h / ratio, the lab's bias sigmas (0.2 m/s^2, 0.1 rad/s) at every T,
    aiding every step, 600 steps."""
    h = 0.1
    T = h / ratio
    return inscore.Scenario(h=h, T1=T, T2=T, q2=2 * 0.04 / T, q4=2 * 0.01 / T, duration=60.0,
                            aid_interval=h, discretization=disc)


@pytest.mark.parametrize("ratio, disc", [(r, "exact") for r in (0.25, 0.5, 1, 2, 5)]
                         + [(r, "euler") for r in (0.25, 0.5, 1)])
def test_truth_and_filter_share_their_statistics_at_every_h_over_T(ratio, disc):
    """200 runs: the averaged NEES (5 states) and NIS (2 measurements), after the first tenth,
    have their chi-square means within 2 % and stay inside their 95 % bands >= 90 % of the time
    (Euler only where it is allowed, h < 2T)."""
    sc = _bias_scenario(ratio, disc)
    mc = inscore.run_monte_carlo(sc, runs=200, seed=0)
    settle = sc.duration / 10
    assert mc.nees_bounds == inscore.chi2_bounds(5, runs=200)
    assert mc.nis_bounds == inscore.chi2_bounds(2, runs=200)
    assert np.mean(mc.nees[mc.t >= settle]) == pytest.approx(5.0, rel=0.02)
    assert mc.nees_inside(settle) >= 0.9
    assert np.mean(mc.nis[mc.t_aid >= settle]) == pytest.approx(2.0, rel=0.02)
    assert mc.nis_inside(settle) >= 0.9


def test_direct_equals_both_indirect_for_exact_at_h_over_T_5():
    """The three filters stay one estimator on the exact model where it differs most from Euler."""
    sc = _bias_scenario(5, "exact").replace(duration=20.0, aid_interval=0.3, outages=((5.0, 8.0),))
    sim = inscore.simulate(sc, seed=3)
    d = inscore.run_filter(sim, "direct")
    scale = np.max(np.abs(d.x_hat), axis=0)
    for mode in ("indirect-feedforward", "indirect-feedback"):
        e = inscore.run_filter(sim, mode)
        assert np.all(np.max(np.abs(e.x_hat - d.x_hat), axis=0) <= 1e-9 * scale + 1e-12), mode
        assert np.max(np.abs(e.P - d.P)) <= 1e-9 * np.max(np.abs(d.P))
        np.testing.assert_allclose(e.innovation, d.innovation, rtol=1e-9, atol=1e-9)


def test_euler_inflation_factor_is_the_stationary_variance_ratio():
    h, T, q = 0.05, 0.2, 0.1
    phi, var = inscore.gauss_markov(T, q, h, "euler")
    assert var / (1 - phi**2) / (q * T / 2) == pytest.approx(inscore.euler_variance_inflation(h, T))
    assert inscore.euler_variance_inflation(0.4, 0.2) == np.inf


def test_equal_scenarios_share_one_read_only_model():
    a = inscore.build_model(inscore.Scenario(duration=7.0))
    assert inscore.build_model(inscore.Scenario(duration=7.0), inscore.Tuning()) is a
    assert inscore.build_model(inscore.Scenario(duration=7.0), inscore.Tuning(q_scale=2.0)) is not a
    for name, arr in a.arrays().items():
        assert not arr.flags.writeable, name
    assert not a.process_cov.flags.writeable and a.process_cov is a.process_cov
