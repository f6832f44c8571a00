"""Simulation statistics at fixed seeds, determinism and the independent noise streams.

Tolerances: a sample variance of n independent normals has relative standard error
sqrt(2/n); we allow 5 standard errors, so a correct simulation fails with
probability < 1e-6 (and the seeds are fixed, so the tests are deterministic).
"""

from __future__ import annotations

import numpy as np
import pytest

import inscore


def _close_var(sample, expected, n_eff):
    tol = 5 * np.sqrt(2.0 / n_eff)
    assert abs(np.var(sample) / expected - 1) < tol, (np.var(sample), expected, tol)


def test_same_seed_same_numbers_and_other_seed_others():
    sc = inscore.Scenario(duration=5)
    a, b, c = inscore.simulate(sc, seed=3), inscore.simulate(sc, seed=3), inscore.simulate(sc, seed=4)
    for name in ("x", "v", "theta", "b1", "b2", "a_m", "omega_m", "y"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
        assert not np.array_equal(getattr(a, name), getattr(c, name))


def test_kept_draws_give_the_numbers_of_drawing_them_again():
    """The draws are kept by seed and length (``inscore.simulate._DRAWS``): a run from kept
    draws equals one drawn afresh from ``seed_streams``, bit for bit; a caller's SeedSequence
    is spawned from the same way either way, and a seed of None is never kept."""
    import importlib

    sim = importlib.import_module("inscore.simulate")
    sc = inscore.Scenario(duration=5, T1=2.0, outages=((1.0, 2.0),))
    sim._DRAWS.clear()
    fresh = inscore.simulate(sc, seed=11)
    assert len(sim._DRAWS) == 1
    kept = inscore.simulate(sc.replace(T1=0.7, q1=0.04), seed=11)  # other variances, same draws
    rng = sim.seed_streams(11)
    w = {name: rng[name].standard_normal(n) for name, n in
         (("init", 5), ("w1", sc.n_steps), ("w2", sc.n_steps - 1))}
    for run in (fresh, kept):
        s, T1, q1 = run.scenario, run.scenario.T1, run.scenario.q1
        x0 = np.asarray(s.x0) + np.sqrt(np.asarray(s.P0_diag())) * w["init"]
        phi, var = inscore.gauss_markov(T1, s.q2, s.h, s.discretization)
        b1 = sim.gauss_markov_series(x0[2], phi, var, w["w2"])
        assert np.array_equal(run.b1, b1)
        assert np.array_equal(run.a_m, run.a + b1 + np.sqrt(q1 / s.h) * w["w1"])
    assert np.array_equal(fresh.b2, kept.b2) and np.array_equal(fresh.y, kept.y)
    assert len(sim._DRAWS) == 1
    ss_a, ss_b = np.random.SeedSequence(5), np.random.SeedSequence(5)
    sim._DRAWS.clear()
    inscore.simulate(sc, seed=ss_a)  # drawn
    inscore.simulate(sc, seed=ss_b)  # kept
    assert ss_a.n_children_spawned == ss_b.n_children_spawned == 7
    assert np.array_equal(inscore.simulate(sc, seed=ss_a).x, inscore.simulate(sc, seed=ss_b).x)
    inscore.simulate(sc, seed=None)
    assert len(sim._DRAWS) == 2  # SeedSequence(5) with 0 and with 7 children spawned; not None
    drawn = sim._DRAWS.get((sim._seed_key(np.random.SeedSequence(5)), sc.n_steps, 51))
    assert drawn is not None and not drawn.w1.flags.writeable  # (read-only: shared by runs)


def test_a_run_too_long_to_keep_gives_the_numbers_of_a_kept_one(monkeypatch):
    """Over the caches' limits (draws over half of ``_DRAWS``' budget, truth inputs over
    ``_TRUTH_CACHE_MAX`` samples) the draws are made as they are read and the truth is summed in
    place: the same numbers, bit for bit, and nothing kept."""
    import importlib

    sim = importlib.import_module("inscore.simulate")
    sc = inscore.Scenario(duration=20, discretization="exact", outages=((3.0, 4.0),))
    sim._DRAWS.clear()
    kept = inscore.simulate(sc, seed=9)
    monkeypatch.setattr(sim._DRAWS, "max_bytes", 0)
    monkeypatch.setattr(sim, "_TRUTH_CACHE_MAX", 0)
    sim._DRAWS.clear()
    long = inscore.simulate(sc, seed=9)
    assert len(sim._DRAWS) == 0
    for name in ("x", "v", "theta", "b1", "b2", "a_m", "omega_m", "y", "aid_index"):
        assert np.array_equal(getattr(kept, name), getattr(long, name)), name


def test_each_noise_source_has_its_own_stream():
    base = inscore.Scenario(duration=5)
    s0 = inscore.simulate(base, seed=1)
    s1 = inscore.simulate(base.replace(q1=0.04), seed=1)  # only the accelerometer noise changes
    assert np.array_equal(s0.b1, s1.b1) and np.array_equal(s0.b2, s1.b2)
    assert np.array_equal(s0.omega_m, s1.omega_m) and np.array_equal(s0.y, s1.y)
    assert np.allclose(s1.a_m - s1.a - s1.b1, 2 * (s0.a_m - s0.a - s0.b1), rtol=1e-12)
    s2 = inscore.simulate(base.replace(outages=((1.0, 2.0),)), seed=1)
    keep = np.isin(s0.aid_index, s2.aid_index)
    assert np.array_equal(s0.y[keep], s2.y)  # an outage removes epochs, reshuffles nothing


@pytest.mark.parametrize("disc", ["euler", "exact"])
def test_stationary_bias_variance(disc):
    # 200 runs of 4 s, each bias drawn from the stationary prior: the variance across runs at
    # any time is the stationary one. At t = 4 s the samples of different runs are independent.
    sc = inscore.Scenario(duration=4, discretization=disc)
    vb1, vb2 = sc.stationary_variances()
    if disc == "exact":
        assert vb1 == pytest.approx(sc.q2 * sc.T1 / 2, rel=1e-12)
    end = np.array([[s.b1[-1], s.b2[-1]] for s in
                    (inscore.simulate(sc, seed=(7, i)) for i in range(400))])
    _close_var(end[:, 0], vb1, 400)
    _close_var(end[:, 1], vb2, 400)
    # and along one long run, with the effective number of independent samples N h / (2 T)
    long = inscore.simulate(inscore.Scenario(duration=4000, discretization=disc), seed=11)
    _close_var(long.b1, vb1, 4000 / (2 * sc.T1))
    _close_var(long.b2, vb2, 4000 / (2 * sc.T2))


def test_imu_and_aiding_noise_variances():
    sc = inscore.Scenario(duration=500)
    s = inscore.simulate(sc, seed=5)
    n = s.t.shape[0]
    _close_var(s.a_m - s.a - s.b1, sc.q1 / sc.h, n)
    _close_var(s.omega_m - s.omega - s.b2, sc.q3 / sc.h, n)
    m = s.aid_index.shape[0]
    _close_var(s.y[:, 0] - s.x[s.aid_index], sc.r1 / sc.aid_interval, m)
    _close_var(s.y[:, 1] - s.theta[s.aid_index], sc.r2 / sc.aid_interval, m)
    # changing h does not change the physics: the velocity random walk sqrt(q1 t) is the same
    for h in (0.01, 0.001):
        sch = sc.replace(h=h, duration=1.0, profile="still", q2=0.0, P0=(1e-9,) * 5)
        ends = np.array([np.cumsum(h * (inscore.simulate(sch, seed=(3, i)).a_m[:-1]))[-1]
                         for i in range(300)])
        _close_var(ends, sc.q1 * 1.0, 300)


@pytest.mark.parametrize("disc", ["euler", "exact"])
def test_truth_is_the_euler_integration(disc):
    sc = inscore.Scenario(duration=20, profile="sine", discretization=disc)
    s = inscore.simulate(sc, seed=2)
    h = sc.h
    assert np.allclose(np.diff(s.v), h * s.a[:-1], rtol=0, atol=1e-12)
    assert np.allclose(np.diff(s.theta), h * s.omega[:-1], rtol=0, atol=1e-12)
    dx = h * s.v[:-1] + (0.5 * h * h * s.a[:-1] if disc == "exact" else 0)
    assert np.allclose(np.diff(s.x), dx, rtol=0, atol=1e-12)
    # the lab profile: a = 0.5 sin t up to 50 s, then 0; omega = 0.2 cos t
    lab = inscore.simulate(inscore.Scenario(), seed=0)
    assert np.allclose(lab.a, np.where(lab.t <= 50, 0.5 * np.sin(lab.t), 0.0))
    assert np.allclose(lab.omega, 0.2 * np.cos(lab.t))


@pytest.mark.parametrize("disc", ["euler", "exact"])
def test_truth_is_the_filters_model_step_by_step(disc):
    """The truth obeys x[k+1] = Phi x[k] + Delta u[k] + noise with the model's own Phi and Delta,
    at h/T = 5 (Euler: 1, near its largest allowed): the noise is the IMU sample's (exact:
    -h^2/2 and -h times it on x and v, -h on theta; Euler: -h on v and theta, none on x) and
    the biases' innovations, of the model's covariance (sample variances within 5 standard
    errors), and independent of the state."""
    h = 0.1
    T = 0.02 if disc == "exact" else 0.1
    sc = inscore.Scenario(h=h, T1=T, T2=T, q2=0.08 / T, q4=0.02 / T,
                          duration=500, profile="sine", discretization=disc)
    s = inscore.simulate(sc, seed=4)
    m = inscore.build_model(sc)
    r = s.x_true[1:] - s.x_true[:-1] @ m.Phi.T - s.u[:-1] @ m.Delta.T
    e1 = (s.a_m - s.a - s.b1)[:-1]  # the IMU samples' white noise
    e3 = (s.omega_m - s.omega - s.b2)[:-1]
    scale = np.abs(s.x_true).max(axis=0)
    kin = {"exact": (-h * h / 2 * e1, -h * e1, -h * e3), "euler": (0 * e1, -h * e1, -h * e3)}[disc]
    for i, expected in zip((0, 1, 3), kin, strict=True):
        np.testing.assert_allclose(r[:, i], expected, rtol=0, atol=1e-12 * scale[i])
    n = r.shape[0]
    C = m.process_cov
    for i in (1, 2, 3, 4):
        _close_var(r[:, i], C[i, i], n)
    if disc == "exact":
        _close_var(r[:, 0], C[0, 0], n)
        assert C[0, 1] ** 2 == pytest.approx(C[0, 0] * C[1, 1], rel=1e-12)  # x, v move together
    # the noise of step k is independent of the state at k (5 standard errors of a correlation)
    for i in range(5):
        for j in range(5):
            if np.std(r[:, i]) > 0:
                assert abs(np.corrcoef(r[:, i], s.x_true[:-1, j])[0, 1]) < 5 / np.sqrt(n)


def test_aiding_epochs_and_outages():
    sc = inscore.Scenario(duration=10, outages=((2.0, 3.0), (7.5, 10.0)))
    s = inscore.simulate(sc, seed=0)
    t = s.t_aid
    assert np.all(np.diff(s.aid_index) % 10 == 0) and s.aid_index[0] == 0
    assert not np.any((t >= 2.0 - 1e-9) & (t < 3.0 - 1e-9))
    assert not np.any(t >= 7.5 - 1e-9)
    assert np.isclose(t, 3.0).any() and np.isclose(t, 1.9).any()
    assert s.y.shape == (t.shape[0], 2)


@pytest.mark.parametrize("profile", sorted(inscore.PROFILES))
def test_profiles_run(profile):
    s = inscore.simulate(inscore.Scenario(duration=3, profile=profile), seed=0)
    assert s.a.shape == s.t.shape and np.all(np.isfinite(s.a_m))
    if profile == "still":
        assert not s.a.any() and not s.omega.any()


def test_gauss_markov_loop_is_lfilter_bit_for_bit():
    from scipy.signal import lfilter

    from inscore.simulate import gauss_markov_series

    rng = np.random.default_rng(5)
    n = rng.standard_normal(20_000)
    for phi, var in ((0.98, 0.0016), (float(np.exp(-0.01 / 0.2)), 0.01), (0.95, 0.0)):
        e = np.concatenate([[0.3], np.sqrt(var) * n])
        assert np.array_equal(gauss_markov_series(0.3, phi, var, n), lfilter([1.0], [1.0, -phi], e))
