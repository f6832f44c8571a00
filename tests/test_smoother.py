"""The RTS smoother against an independent oracle (the whole problem solved as one batch
least-squares problem), FilterPy, Monte Carlo consistency and the three filter modes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from filterpy.kalman import rts_smoother
from scipy.linalg import qr, solve_triangular

import inscore

OUTAGE = {
    "euler": inscore.Scenario(duration=5.0, T1=2.0, T2=1.0, outages=((2.0, 3.0),)),
    "exact": inscore.Scenario(duration=5.0, T1=2.0, T2=1.0, outages=((2.0, 3.0),),
                              discretization="exact"),
}


def _sqrt_psd(C):
    w, V = np.linalg.eigh(C)
    return V * np.sqrt(np.clip(w, 0.0, None))


def batch_posterior(model, u, aid_index, y):
    """Posterior mean and marginal variances of every state, solving for ``x0`` and all the
    process-noise samples at once: ``x0 = m0 + L0 z0``, ``w_k = L z_{k+1}`` with ``z ~ N(0, I)``
    (``L0 L0' = P0``, ``L L' = Qd``), weighted measurements ``Rd^-1/2 (y - H x)``. Least squares by
    QR; the posterior covariance of ``z`` is ``(R'R)^-1``."""
    N = u.shape[0]
    n, p = model.Phi.shape[0], model.Qd.shape[0]
    nz = n + (N - 1) * p
    L0, GL = _sqrt_psd(model.P0), model.Gamma @ _sqrt_psd(model.Qd)
    c = np.empty((N, n))
    T = np.zeros((N, n, nz))  # x_k = c_k + T_k z
    c[0], T[0, :, :n] = model.x0, L0
    for k in range(N - 1):
        c[k + 1] = model.Phi @ c[k] + model.Delta @ u[k]
        T[k + 1] = model.Phi @ T[k]
        T[k + 1, :, n + k * p:n + (k + 1) * p] += GL
    W = np.diag(1.0 / np.sqrt(np.diag(model.Rd)))
    A_meas = np.concatenate([W @ model.H @ T[k] for k in aid_index])
    b_meas = np.concatenate([W @ (yj - model.H @ c[k]) for k, yj in zip(aid_index, y, strict=True)])
    A = np.vstack([np.eye(nz), A_meas])
    b = np.concatenate([np.zeros(nz), b_meas])
    Q, R = qr(A, mode="economic")
    z = solve_triangular(R, Q.T @ b)
    x_s = c + T @ z
    Z = solve_triangular(R, T.reshape(N * n, nz).T, trans="T")  # R^-T T_k'
    var_s = np.einsum("ij,ij->j", Z, Z).reshape(N, n)
    return x_s, var_s


@pytest.mark.parametrize("disc", sorted(OUTAGE))
def test_equals_batch_least_squares(disc):
    sc = OUTAGE[disc]
    sim = inscore.simulate(sc, seed=3)
    est = inscore.run_filter(sim)
    assert sim.t.shape[0] == 501 and sim.aid_index.shape[0] < 51  # ~500 steps, with an outage
    sm = inscore.smooth(est)
    x_b, var_b = batch_posterior(est.model, sim.u, sim.aid_index, sim.y)
    scale = np.max(np.abs(x_b), axis=0)
    assert np.all(np.max(np.abs(sm.x_s - x_b), axis=0) <= 1e-8 * scale)
    assert np.max(np.abs(np.einsum("kii->ki", sm.P_s) / var_b - 1.0)) < 1e-8
    # and the smoother is not the filter: across the outage it uses the data after it
    mid = (sim.t > 2.0) & (sim.t < 3.0)
    assert np.all(sm.sigma_s[mid, 0] < 0.8 * est.sigma[mid, 0])


def _filterpy_smooth(est):
    N = est.x_hat.shape[0]
    Fs = np.repeat(est.model.Phi[None], N, axis=0)
    Qs = np.repeat(est.model.process_cov[None], N, axis=0)
    x, P, _, _ = rts_smoother(est.x_hat.copy(), np.array(est.P), Fs, Qs)
    return x, P


def test_filterpy_agrees_without_input():
    sim = inscore.simulate(OUTAGE["euler"], seed=5)
    still = dataclasses.replace(sim, a_m=np.zeros_like(sim.a_m), omega_m=np.zeros_like(sim.omega_m))
    est = inscore.run_filter(still)
    sm = inscore.smooth(est)
    x_fp, P_fp = _filterpy_smooth(est)
    assert np.all(np.max(np.abs(sm.x_s - x_fp), axis=0) <= 1e-9 * np.max(np.abs(x_fp), axis=0))
    assert np.max(np.abs(sm.P_s - P_fp)) <= 1e-9 * np.max(np.abs(P_fp))


def test_filterpy_ignores_the_input():
    """FilterPy's rts_smoother predicts ``Phi x`` (no ``Delta u``): with the IMU driving the state
    it compares the future smoothed state with the wrong prediction. Our smoother given ``u = 0``
    reproduces FilterPy's numbers exactly, which shows that the input is the whole difference."""
    sim = inscore.simulate(OUTAGE["euler"], seed=5)
    est = inscore.run_filter(sim)
    sm = inscore.smooth(est)
    x_fp, P_fp = _filterpy_smooth(est)
    rms = lambda x: np.sqrt(np.mean((x - sim.x_true) ** 2, axis=0))  # noqa: E731
    err_filter, err_ours, err_fp = rms(est.x_hat), rms(sm.x_s), rms(x_fp)
    assert np.all(np.max(np.abs(sm.x_s - x_fp) / sm.sigma_s, axis=0) > 3.0)  # far outside sigma
    assert np.all(err_fp > 1.4 * err_ours)
    assert err_fp[0] > err_filter[0]  # its position is worse than not smoothing at all
    assert np.max(np.abs(sm.P_s - P_fp)) <= 1e-9 * np.max(np.abs(P_fp))  # covariances: same
    no_input = inscore.smooth(est, u=np.zeros_like(sim.u))
    assert np.all(np.max(np.abs(no_input.x_s - x_fp), axis=0) <= 1e-9 * np.max(np.abs(x_fp), axis=0))
    # the default (the filter's prior recovered from the estimate) equals Phi x_hat + Delta u
    explicit = inscore.smooth(est, u=sim.u)
    assert np.all(np.max(np.abs(explicit.x_s - sm.x_s), axis=0)
                  <= 1e-9 * np.max(np.abs(sm.x_s), axis=0))


def test_monte_carlo_consistency():
    sc = inscore.Scenario(duration=20.0, outages=((8.0, 11.0),))
    runs = 50
    nees_sum = np.zeros(sc.n_steps)
    se_f = np.zeros(5)
    se_s = np.zeros(5)
    for seed in np.random.SeedSequence(11).spawn(runs):
        sim = inscore.simulate(sc, seed=seed)
        est = inscore.run_filter(sim)
        sm = inscore.smooth(est)
        nees_sum += inscore.nees(sim.x_true, sm.x_s, sm.P_s)
        se_f += np.sum((sim.x_true - est.x_hat) ** 2, axis=0)
        se_s += np.sum((sim.x_true - sm.x_s) ** 2, axis=0)
    lo, hi = inscore.chi2_bounds(5, runs)
    inside = np.mean((nees_sum / runs >= lo) & (nees_sum / runs <= hi))
    assert inside >= 0.90
    rmse_f, rmse_s = np.sqrt(se_f / (runs * sc.n_steps)), np.sqrt(se_s / (runs * sc.n_steps))
    assert np.all(rmse_s <= rmse_f * (1.0 + 3.0 / np.sqrt(runs)))
    assert np.all(np.einsum("kii->ki", sm.P_s) <= np.einsum("kii->ki", est.P) * (1 + 1e-12))


@pytest.mark.parametrize("disc", sorted(OUTAGE))
def test_three_modes_give_the_same_smoothed_result(disc):
    sim = inscore.simulate(OUTAGE[disc], seed=9)
    ref = inscore.smooth(inscore.run_filter(sim, "direct"))
    scale = np.max(np.abs(ref.x_s), axis=0)
    for mode in ("indirect-feedforward", "indirect-feedback"):
        sm = inscore.smooth(inscore.run_filter(sim, mode))
        assert sm.mode == mode
        assert np.all(np.max(np.abs(sm.x_s - ref.x_s), axis=0) <= 1e-9 * scale), mode
        assert sm.P_s is ref.P_s  # the covariance part is computed once per model


def test_gains_and_shapes():
    sc = inscore.Scenario(duration=30.0)
    est = inscore.run_filter(inscore.simulate(sc, seed=1))
    sm = inscore.smooth(est)
    N = sc.n_steps
    assert sm.x_s.shape == (N, 5) and sm.P_s.shape == (N, 5, 5) and sm.C.shape == (N - 1, 5, 5)
    assert sm.sigma_s.shape == (N, 5)
    # the filter's steady state repeats bitwise, so a longer run adds no distinct gains
    longer = inscore.smooth(inscore.run_filter(inscore.simulate(sc.replace(duration=90.0), seed=1)))
    assert longer.gain_table.shape[0] <= sm.gain_table.shape[0] + sc.aid_every < N
    Phi, GQG = est.model.Phi, est.model.process_cov
    for k in (0, 7, 10, 1234, N - 2):  # C_k = P_k Phi' Pbar_{k+1}^-1, from the definition
        Pbar = Phi @ est.P[k] @ Phi.T + GQG
        C = est.P[k] @ Phi.T @ np.linalg.inv(Pbar)
        np.testing.assert_allclose(sm.C[k], C, rtol=1e-9, atol=1e-12)
    P_s = np.array(est.P[-1])  # the covariance recursion in numpy, step by step
    for k in range(N - 2, -1, -1):
        Pbar = Phi @ est.P[k] @ Phi.T + GQG
        C = est.P[k] @ Phi.T @ np.linalg.inv(Pbar)
        P_s = est.P[k] + C @ (P_s - Pbar) @ C.T
        if k % 250 == 0:
            np.testing.assert_allclose(sm.P_s[k], P_s, rtol=1e-10, atol=1e-15)
    np.testing.assert_array_equal(sm.x_s[-1], est.x_hat[-1])
    assert set(sm.arrays()) == {"x_s", "P_s"} and sm.arrays()["P_s"].shape == (N, 5, 5)
    cols = sm.columns()
    assert len(cols) == 10 and np.array_equal(cols["xs_b1"], sm.x_s[:, 2])
    np.testing.assert_array_equal(cols["sigma_s_theta"], sm.sigma_s[:, 3])
    np.testing.assert_array_equal(sm.P_s[-1], est.P[-1])


def test_bad_input_names_the_parameter():
    est = inscore.run_filter(inscore.simulate(inscore.Scenario(duration=1.0)))
    with pytest.raises(inscore.InscoreValueError, match="u has shape"):
        inscore.smooth(est, u=np.zeros((3, 2)))


@pytest.mark.parametrize("disc", sorted(OUTAGE))
def test_block_mean_pass_with_the_filters_gains_equals_the_general_pass(disc):
    """The lab's blocks take mean_pass_blocks (x_bar = x_hat - K nu with the filter's own K);
    an estimate without its covariance sequence takes the general pass, which recomputes K nu
    from P: the same numbers to rounding."""
    sim = inscore.simulate(OUTAGE[disc].replace(duration=30.0), seed=11)
    est = inscore.run_filter(sim)
    fast = inscore.smooth(est)

    class NoSequence:  # the estimate's fields, no covariance attribute
        def __getattr__(self, name):
            if name == "covariance":
                raise AttributeError(name)
            return getattr(est, name)

    slow = inscore.smooth(NoSequence())
    np.testing.assert_allclose(fast.x_s, slow.x_s, rtol=1e-12, atol=1e-13 * np.max(np.abs(slow.x_s)))
    assert not np.array_equal(fast.x_s, est.x_hat)


def test_the_steady_state_rows_are_read_without_being_written_and_equal_the_full_pass():
    """A cold smoother reads the filter's covariances as stored (its steady-state copies not
    written out) and leaves its own steady-state rows of ``P_s`` unwritten until ``P_s`` is
    read; the variances, ``P_s`` and ``x_s`` are bitwise those of the pass over the complete
    ``P``. 60 s with an outage: steady states before, between and after."""
    from inscore.kalman import sequence
    from inscore.kalman.smoother import clear_cache

    sim = inscore.simulate(inscore.Scenario(duration=60.0, outages=((20.0, 25.0),)), seed=3)
    clear_cache()
    sequence.clear_cache()
    est = inscore.run_filter(sim)
    assert not est.covariance.complete  # the filter's steady state is stored once
    lazy = inscore.smooth(est)
    variance = lazy.variance
    assert not est.covariance.complete  # ... and the smoother did not write it out
    assert np.array_equal(lazy.sigma_s, np.sqrt(variance))
    P_s = lazy.P_s  # now written in full
    assert np.array_equal(variance, np.einsum("kii->ki", P_s))

    clear_cache()
    _ = est.P  # the complete P: every step's row is its own
    full = inscore.smooth(est)
    assert full.P_s is not P_s
    assert np.array_equal(full.P_s, P_s) and np.array_equal(full.x_s, lazy.x_s)
    assert np.array_equal(full.variance, variance)
