"""The filters against an independent implementation, each other, and theory."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import predict as fp_predict
from filterpy.kalman import update as fp_update
from scipy.linalg import solve_discrete_are

import inscore

SCENARIOS = {
    "lab-euler": inscore.Scenario(duration=20),
    "lab-exact": inscore.Scenario(duration=20, discretization="exact"),
    "outage-euler": inscore.Scenario(duration=20, outages=((5.0, 9.0), (15.0, 20.0))),
    "outage-exact-sine": inscore.Scenario(duration=20, discretization="exact", profile="sine",
                                          outages=((3.0, 8.0),), T1=2.0, h=0.005, aid_interval=0.05),
    "step-slow-aiding": inscore.Scenario(duration=20, profile="step", aid_interval=1.0,
                                         x0=(1.0, -0.5, 0.1, 0.2, 0.0)),
}
TUNINGS = {
    "matched": inscore.Tuning(),
    "mistuned": inscore.Tuning(q_scale=0.1, r_scale=10.0, p0_scale=4.0,
                               x0=(0.5, 0.0, 0.0, 0.1, 0.0)),
}


def _filterpy_run(sim, model):
    """The same filter with FilterPy's predict/update (the oracle)."""
    N = sim.t.shape[0]
    j_of_k = dict(zip(sim.aid_index.tolist(), range(sim.aid_index.shape[0]), strict=True))
    x, P = model.x0.copy(), model.P0.copy()
    GQG = model.process_cov
    u = sim.u
    xs, Ps = np.empty((N, 5)), np.empty((N, 5, 5))
    for k in range(N):
        j = j_of_k.get(k)
        if j is not None:
            x, P = fp_update(x, P, sim.y[j], model.Rd, model.H)
        xs[k], Ps[k] = x, P
        x, P = fp_predict(x, P, model.Phi, GQG, u[k], model.Delta)
    return xs, Ps


def _rel_err(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


@pytest.mark.parametrize("tname", sorted(TUNINGS))
@pytest.mark.parametrize("sname", sorted(SCENARIOS))
def test_agrees_with_filterpy(sname, tname):
    sim = inscore.simulate(SCENARIOS[sname], seed=42)
    est = inscore.run_filter(sim, tuning=TUNINGS[tname])
    xs, Ps = _filterpy_run(sim, est.model)
    assert _rel_err(est.x_hat, xs) < 1e-9
    assert _rel_err(est.P, Ps) < 1e-9
    # per state too, so that a small state is not hidden behind a large one
    for i in range(5):
        assert np.max(np.abs(est.x_hat[:, i] - xs[:, i])) <= 1e-9 * np.max(np.abs(xs[:, i])) + 1e-15


@pytest.mark.parametrize("tname", sorted(TUNINGS))
@pytest.mark.parametrize("sname", sorted(SCENARIOS))
def test_direct_equals_both_indirect(sname, tname):
    """For this linear model the three filters are the same estimator: the error-state filter
    runs the same covariance recursion on y - H z, and z + dx_hat = x_hat because the INS z is
    propagated by the same Phi, Delta. The lab report's "indirect was worse" cannot happen."""
    sim = inscore.simulate(SCENARIOS[sname], seed=7)
    d = inscore.run_filter(sim, "direct", TUNINGS[tname])
    for mode in ("indirect-feedforward", "indirect-feedback"):
        e = inscore.run_filter(sim, mode, TUNINGS[tname])
        scale = np.max(np.abs(d.x_hat), axis=0)
        assert np.all(np.max(np.abs(e.x_hat - d.x_hat), axis=0) <= 1e-9 * scale + 1e-12), mode
        assert _rel_err(e.P, d.P) < 1e-9
        assert np.allclose(e.innovation, d.innovation, rtol=1e-9, atol=1e-9)


def test_compiled_loop_equals_numpy_reference():
    for sname, sc in SCENARIOS.items():
        sim = inscore.simulate(sc, seed=1)
        est = inscore.run_filter(sim, tuning=TUNINGS["mistuned"])
        m = est.model
        ref = inscore.reference_filter(m.Phi, m.Delta, m.Gamma, m.H, m.Qd, m.Rd, m.x0, m.P0,
                                       sim.u, sim.aid_index, sim.y)
        assert _rel_err(est.x_hat, ref["x_hat"]) < 1e-12, sname
        assert _rel_err(est.P, ref["P"]) < 1e-12, sname
        assert np.allclose(est.innovation, ref["innovation"], rtol=1e-12, atol=1e-13)
        assert np.allclose(est.S, ref["S"], rtol=1e-12, atol=0)


def test_timing_prior_then_update_then_propagate():
    sc = inscore.Scenario(duration=1, aid_interval=0.5)
    sim = inscore.simulate(sc, seed=0)
    est = inscore.run_filter(sim)
    m = est.model
    # step 0 is an aiding epoch: posterior of the prior x0, P0 with y(0)
    x, P, nu, S = inscore.update(m.x0, m.P0, sim.y[0], m.H, m.Rd)
    assert np.allclose(est.x_hat[0], x) and np.allclose(est.P[0], P)
    # step 1 is not: the prior, propagated with u(0)
    x1, P1 = inscore.predict(x, P, m.Phi, m.Delta, sim.u[0], m.process_cov)
    assert np.allclose(est.x_hat[1], x1) and np.allclose(est.P[1], P1)
    assert list(sim.aid_index) == [0, 50, 100]


def test_outage_grows_the_covariance_and_the_free_ins_drifts():
    sc = inscore.Scenario(duration=60, outages=((20.0, 40.0),))
    sim = inscore.simulate(sc, seed=3)
    est = inscore.run_filter(sim)
    k20, k40 = 2000, 3999
    assert np.all(np.diff(est.P[k20 + 1:k40, 0, 0]) > 0)  # position variance grows in the outage
    assert est.sigma[k40, 0] > 10 * est.sigma[k20 - 5, 0]
    assert est.sigma[-1, 0] < 2 * est.sigma[k20 - 5, 0]  # and recovers after it
    drift = np.abs(est.x_ins[:, 0] - sim.x)
    assert drift[-1] > 10 * np.abs(est.x_hat[-1, 0] - sim.x[-1])


@pytest.mark.parametrize("disc", ["euler", "exact"])
def test_single_rate_steady_state_is_the_dare_solution(disc):
    sc = inscore.Scenario(duration=60, aid_interval=0.01, discretization=disc)
    sim = inscore.simulate(sc, seed=0)
    est = inscore.run_filter(sim)
    m = est.model
    X = solve_discrete_are(m.Phi.T, m.H.T, m.process_cov, m.Rd)  # steady-state prior
    K = X @ m.H.T @ np.linalg.inv(m.H @ X @ m.H.T + m.Rd)
    post = (np.eye(5) - K @ m.H) @ X
    assert np.allclose(est.P[-1], post, rtol=1e-8, atol=1e-14)


def test_matched_filter_is_consistent_and_underestimated_q_is_not():
    sc = inscore.Scenario()
    mc = inscore.run_monte_carlo(sc, runs=50, seed=2024)
    assert mc.nees_inside(settle=1.0) >= 0.90
    assert mc.nis_inside(settle=1.0) >= 0.90
    assert np.all(np.abs(mc.rmse / mc.sigma - 1) < 0.1)
    bad = inscore.run_monte_carlo(sc, runs=50, seed=2024, tuning=inscore.Tuning(q_scale=0.01))
    assert bad.nees_inside(settle=1.0) < 0.5
    assert np.mean(bad.nees[bad.t >= 1]) > bad.nees_bounds[1]


def test_monte_carlo_modes_agree_and_reuse_the_gain_sequence(monkeypatch):
    sc = inscore.Scenario(duration=10)
    calls = []
    import inscore.kalman as kal

    real = kal.sequence.compute_sequence
    monkeypatch.setattr(kal.sequence, "compute_sequence", lambda *a: calls.append(1) or real(*a))
    kal.clear_cache()
    a = inscore.run_monte_carlo(sc, runs=8, seed=1, mode="direct")
    b = inscore.run_monte_carlo(sc, runs=8, seed=1, mode="indirect-feedback")
    c = inscore.run_monte_carlo(sc, runs=8, seed=1, mode="indirect-feedforward")
    assert len(calls) == 1  # 24 filter runs, one covariance/gain computation
    assert np.allclose(a.nees, b.nees, rtol=1e-9) and np.allclose(a.nees, c.nees, rtol=1e-6)
    # same seed, same numbers; the run i is simulate(seed=SeedSequence(seed).spawn(runs)[i])
    again = inscore.run_monte_carlo(sc, runs=8, seed=1)
    assert np.array_equal(a.nees, again.nees)
    child = np.random.SeedSequence(1).spawn(8)[3]
    sim = inscore.simulate(sc, seed=child)
    e = inscore.run_filter(sim)
    assert np.all(a.rmse_t[-1] ** 2 * 8 >= (sim.x_true[-1] - e.x_hat[-1]) ** 2 - 1e-12)


def test_monte_carlo_nees_and_sigma_are_those_of_each_runs_own_filter():
    """The Monte Carlo's P^-1 comes from the rows the recursion wrote (``stored()``) and its sigma
    from ``diagonal()``: the same as each run's own filter gives with its complete ``P``, with an
    outage and the fixed point of the recursion inside the run."""
    sc = inscore.Scenario(duration=12, outages=((4.0, 6.0),))
    runs = 3
    mc = inscore.run_monte_carlo(sc, runs=runs, seed=5)
    nees = np.zeros(sc.n_steps)
    for child in np.random.SeedSequence(5).spawn(runs):
        sim = inscore.simulate(sc, seed=child)
        est = inscore.run_filter(sim)
        err = sim.x_true - est.x_hat
        nees += np.einsum("ni,nij,nj->n", err, np.linalg.inv(est.P), err)
    np.testing.assert_allclose(mc.nees, nees / runs, rtol=1e-9)
    np.testing.assert_array_equal(mc.sigma_t, np.sqrt(np.einsum("kii->ki", est.P)))


def test_bad_mode_is_refused():
    sim = inscore.simulate(inscore.Scenario(duration=1))
    with pytest.raises(inscore.InscoreValueError, match="mode = 'kalman'.*direct"):
        inscore.run_filter(sim, mode="kalman")


@pytest.mark.parametrize("sname", sorted(SCENARIOS))
def test_periodic_shortcut_is_bitwise_the_full_recursion(sname):
    """The covariance loop copies a segment once the Riccati recursion is at a bitwise fixed
    point; that must give exactly the numbers the full computation gives."""
    import inscore.kalman as kal

    sc = SCENARIOS[sname].replace(duration=60)
    sim = inscore.simulate(sc, seed=0)
    m = inscore.build_model(sc)
    a = kal.compute_sequence(m, sim.t.shape[0], sim.aid_index, shortcut=True)
    b = kal.compute_sequence(m, sim.t.shape[0], sim.aid_index, shortcut=False)
    for x, y in ((a.P, b.P), (a.K, b.K), (a.S, b.S)):
        assert np.array_equal(x, y)


def test_non_block_models_use_the_reference_and_agree():
    import inscore.kalman as kal

    sim = inscore.simulate(inscore.Scenario(duration=5), seed=0)
    m = inscore.build_model(sim.scenario)
    P0 = m.P0.copy()
    P0[0, 3] = P0[3, 0] = 0.001  # couples the blocks: no fast path
    m2 = inscore.Model(Phi=m.Phi, Delta=m.Delta, Gamma=m.Gamma, H=m.H, Qd=m.Qd, Rd=m.Rd,
                       x0=m.x0, P0=P0, h=m.h)
    assert kal.is_block_model(m) and not kal.is_block_model(m2)
    est = inscore.run_filter(sim, model=m2)
    ref = inscore.reference_filter(m2.Phi, m2.Delta, m2.Gamma, m2.H, m2.Qd, m2.Rd, m2.x0, m2.P0,
                                   sim.u, sim.aid_index, sim.y)
    assert _rel_err(est.x_hat, ref["x_hat"]) < 1e-12 and _rel_err(est.P, ref["P"]) < 1e-12
    assert abs(est.P[0, 0, 3]) > 0


def test_the_free_ins_is_made_when_first_read_and_equals_the_generic_loop():
    import inscore.kalman as kal

    sim = inscore.simulate(inscore.Scenario(duration=20), seed=4)
    est = inscore.run_filter(sim)
    assert "x_ins" not in est.__dict__  # not computed by the run
    m = est.model
    z0 = np.array(m.x0, dtype=float)
    z0[[2, 4]] = 0.0
    ref = np.empty((sim.t.shape[0], 5))
    kal.state_loop(m.Phi, m.Delta, m.H, np.zeros((0, 5, 2)), z0, np.ascontiguousarray(sim.u),
                   np.zeros((0, 2)), np.zeros(sim.t.shape[0], dtype=np.bool_), ref, np.zeros((0, 2)))
    assert np.array_equal(est.x_ins, ref) and "x_ins" in est.__dict__
    ff = inscore.run_filter(sim, mode="indirect-feedforward")
    assert "x_ins" in ff.__dict__ and np.array_equal(ff.x_ins, ref)  # it needed it: kept


def test_block_feedback_kernel_equals_the_generic_loop():
    import inscore.kalman as kal

    sim = inscore.simulate(inscore.Scenario(duration=20, outages=((5.0, 9.0),)), seed=5)
    est = inscore.run_filter(sim, mode="indirect-feedback")
    m = est.model
    N = sim.t.shape[0]
    mask = np.zeros(N, dtype=np.bool_)
    mask[sim.aid_index] = True
    x, nu = np.empty((N, 5)), np.empty((sim.aid_index.shape[0], 2))
    seq = kal.covariance_sequence(m, N, sim.aid_index)
    kal.feedback_loop(m.Phi, m.Delta, m.H, seq.K, np.asarray(m.x0, float), np.ascontiguousarray(sim.u),
                      np.ascontiguousarray(sim.y), mask, x, nu)
    assert _rel_err(est.x_hat, x) < 1e-14 and _rel_err(est.innovation, nu) < 1e-14


def test_run_filter_reuses_the_buffers_of_an_estimate_it_is_given():
    sc = inscore.Scenario(duration=10)
    a = inscore.run_filter(inscore.simulate(sc, seed=1))
    fresh = inscore.run_filter(inscore.simulate(sc, seed=2), mode="indirect-feedback")
    x_buf, nu_buf = a.x_hat, a.innovation
    b = inscore.run_filter(inscore.simulate(sc, seed=2), mode="indirect-feedback", out=a)
    assert b.x_hat is x_buf and b.innovation is nu_buf
    assert np.array_equal(b.x_hat, fresh.x_hat) and np.array_equal(b.nis, fresh.nis)
    other = inscore.run_filter(inscore.simulate(sc.replace(duration=5), seed=2), out=b)
    assert other.x_hat is not x_buf and other.x_hat.shape[0] == 501  # wrong shape: a new array


@pytest.mark.parametrize("disc", ["euler", "exact"])
def test_block_kernels_equal_the_generic_loops_bitwise(disc):
    """Euler's block rows drop the terms with a coefficient of exactly 0 or 1 (the exact model's
    Phi and Delta have no such pattern and take the general rows): the numbers are the
    generic loop's, bit for bit, in the direct and the feedforward mode."""
    import inscore.kalman as kal

    sim = inscore.simulate(inscore.Scenario(duration=20, discretization=disc, outages=((5.0, 9.0),)),
                           seed=6)
    m = inscore.build_model(sim.scenario)
    N = sim.t.shape[0]
    mask = np.zeros(N, dtype=np.bool_)
    mask[sim.aid_index] = True
    seq = kal.covariance_sequence(m, N, sim.aid_index)
    u, y = np.ascontiguousarray(sim.u), np.ascontiguousarray(sim.y)
    for Delta in (m.Delta, np.zeros_like(m.Delta)):  # direct; the error state of the feedforward mode
        x, nu = np.empty((N, 5)), np.empty((sim.aid_index.shape[0], 2))
        kal.state_loop(m.Phi, Delta, m.H, seq.K, m.x0, u, y, mask, x, nu)
        xb, nub = np.empty((N, 5)), np.empty_like(nu)
        kal.direct_block(m.Phi, Delta, seq.K, m.x0, m.x0, u, y, sim.aid_index, xb, xb[:0], nub, False)
        assert np.array_equal(xb, x) and np.array_equal(nub, nu)


@pytest.mark.parametrize("disc", ["euler", "exact"])
def test_feedforward_in_one_pass_is_the_three_passes_bit_for_bit(disc):
    """feedforward_block (INS, error state, sum in one loop) against the free INS, then the
    direct loop on y - H z with Delta = 0, then e + z."""
    import inscore.kalman as kal

    sim = inscore.simulate(inscore.Scenario(duration=20, discretization=disc, outages=((5.0, 9.0),)),
                           seed=8)
    est = inscore.run_filter(sim, mode="indirect-feedforward", tuning=TUNINGS["mistuned"])
    m = est.model
    ins = inscore.free_ins(m, sim.u)
    e0 = m.x0 - ins[0]
    dy = np.ascontiguousarray(sim.y - ins[sim.aid_index] @ m.H.T)
    e, nu = np.empty_like(ins), np.empty((sim.aid_index.shape[0], 2))
    kal.direct_block(m.Phi, np.zeros_like(m.Delta), est.covariance.K, e0, e0, np.ascontiguousarray(sim.u),
                     dy, sim.aid_index, e, e[:0], nu, False)
    assert np.array_equal(est.x_hat, e + ins) and np.array_equal(est.innovation, nu)
    assert np.array_equal(est.x_ins, ins)


_ONE_VERSION = r"""
import json, numpy as np, inscore
from inscore import kalman
from inscore.evaluate import metrics
from inscore.kalman import quadratic, smoother_kernels
for disc in ("euler", "exact"):
    for outages in ((), ((2.0, 3.0),)):
        sc = inscore.Scenario(duration=6, discretization=disc, outages=outages)
        sim = inscore.simulate(sc, seed=1)
        for mode in inscore.MODES:
            est = inscore.run_filter(sim, mode=mode, tuning=inscore.Tuning(r_scale=1.5))
            est.x_ins, est.nis
            inscore.nees(sim.x_true, est.x_hat, est.P)
            inscore.nees(sim.x_true[::3], est.x_hat[::3], est.covariance.rows(slice(0, None, 3)))
            inscore.smooth(est)
            inscore.smooth(est, u=sim.u)
        inscore.run_monte_carlo(sc, runs=2)
kernels = {"kalman." + n: getattr(kalman, n) for n in ("direct_block", "feedback_block", "feedforward_block",
                                                     "cov_blocks", "mc_direct_block")}
kernels.update({"metrics._nees_blocks": metrics._nees_blocks, "quadratic._nis_2x2": quadratic._nis_2x2})
rts = ("gains_table", "cov_pass", "distinct_steps", "mean_pass", "mean_pass_blocks")
kernels.update({"smoother_kernels." + n: getattr(smoother_kernels, n) for n in rts})
print(json.dumps({k: [str(s) for s in f.signatures] for k, f in kernels.items()}))
"""


def test_every_engine_path_runs_one_compiled_version_of_each_kernel():
    """numba compiles a kernel once per argument type, and an array's type includes its layout
    and writability. The engine passes its kernels' inputs C-contiguous and read-only
    (inscore.arrays.readonly; Model stores its arrays so): Euler and exact, with and without an
    outage, every mode, NEES on all and on a subsample, both smoother passes and Monte Carlo run
    one version of each, the one ``warm_up`` compiles (the exact model's strided matrices, a
    writable copy of them and writable covariances were each a version of their own, compiled
    on a server's first request). A fresh interpreter, so only these calls count."""
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _ONE_VERSION], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    sigs = json.loads(out.stdout.strip().splitlines()[-1])
    assert all(len(v) >= 1 for v in sigs.values()), sigs  # each kernel was used
    many = {k: v for k, v in sigs.items() if len(v) > 1}
    assert many == {}, many
