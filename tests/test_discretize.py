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


def test_exact_matches_cont2discrete_and_van_loan_integral():
    sc = inscore.Scenario(h=0.05, discretization="exact")
    m = inscore.build_model(sc)
    cm = continuous_model(sc.T1, sc.T2)
    Ad, Bd, *_ = cont2discrete((cm["A"], cm["B"], cm["H"], np.zeros((2, 2))), sc.h, method="zoh")
    assert np.allclose(m.Phi, Ad, rtol=1e-12, atol=1e-15)
    assert np.allclose(m.Delta, Bd, rtol=1e-12, atol=1e-15)
    Q = cm["E"] @ np.diag([sc.q1, sc.q2, sc.q3, sc.q4]) @ cm["E"].T
    integral, _ = quad_vec(lambda s: expm(cm["A"] * s) @ Q @ expm(cm["A"] * s).T, 0, sc.h,
                           epsabs=1e-16, epsrel=1e-12)
    assert np.allclose(m.process_cov, integral, rtol=1e-9, atol=1e-16)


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
