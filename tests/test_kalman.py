"""The covariance/gain cache: single-flight per key, shared by the modes and the runs."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

import inscore
import inscore.kalman as kal


def test_the_cache_is_single_flight_per_key(monkeypatch):
    """Two threads asking for the same model at once: one computes, the other waits for it."""
    sim = inscore.simulate(inscore.Scenario(duration=5), seed=0)
    model = inscore.build_model(sim.scenario)
    calls = []
    started = threading.Event()
    real = kal.sequence.compute_sequence

    def slow(*args, **kwargs):
        calls.append(threading.get_ident())
        started.set()
        time.sleep(0.3)  # the second caller arrives while this one computes
        return real(*args, **kwargs)

    monkeypatch.setattr(kal.sequence, "compute_sequence", slow)
    kal.clear_cache()
    out = {}

    def ask(name):
        out[name] = kal.covariance_sequence(model, sim.t.shape[0], sim.aid_index)

    first = threading.Thread(target=ask, args=("a",))
    first.start()
    assert started.wait(10)
    second = threading.Thread(target=ask, args=("b",))
    second.start()
    first.join(10)
    second.join(10)
    assert len(calls) == 1
    assert out["a"] is out["b"]
    assert not out["a"].P.flags.writeable


def test_a_failed_computation_is_raised_to_every_waiter_and_not_cached(monkeypatch):
    sim = inscore.simulate(inscore.Scenario(duration=2), seed=0)
    model = inscore.build_model(sim.scenario)
    calls = []

    def broken(*args, **kwargs):
        calls.append(1)
        raise MemoryError("no room")

    monkeypatch.setattr(kal.sequence, "compute_sequence", broken)
    kal.clear_cache()
    for _ in range(2):
        try:
            kal.covariance_sequence(model, sim.t.shape[0], sim.aid_index)
        except MemoryError:
            pass
        else:  # pragma: no cover
            raise AssertionError("the error was not raised")
    assert len(calls) == 2  # nothing cached, nothing left in flight
    monkeypatch.undo()
    seq = kal.covariance_sequence(model, sim.t.shape[0], sim.aid_index)
    assert np.all(np.isfinite(seq.P))


def test_a_sequence_up_to_half_the_cache_is_kept(monkeypatch):
    """A 1e6-step sequence (200 MB of a 512 MB cache) is kept, so a repeat run reuses it."""
    sim = inscore.simulate(inscore.Scenario(duration=10), seed=0)
    model = inscore.build_model(sim.scenario)
    size = kal.compute_sequence(model, sim.t.shape[0], sim.aid_index).P.nbytes
    monkeypatch.setattr(kal.sequence._CACHE, "max_bytes", int(size * 2.5))  # size is 40% of it
    kal.clear_cache()
    a = kal.covariance_sequence(model, sim.t.shape[0], sim.aid_index)
    assert kal.covariance_sequence(model, sim.t.shape[0], sim.aid_index) is a


def test_P_is_completed_when_first_read_and_equals_the_full_recursion():
    """run_filter does not write P's periodic copies; the first reader of P does, bitwise."""
    sim = inscore.simulate(inscore.Scenario(duration=60), seed=0)
    kal.clear_cache()
    est = inscore.run_filter(sim)
    seq = est.covariance
    assert not seq.complete and seq.nbytes == 25 * 8 * sim.t.shape[0] + seq.K.nbytes + seq.S.nbytes
    full = kal.compute_sequence(est.model, sim.t.shape[0], sim.aid_index, shortcut=False)
    assert full.complete
    assert np.array_equal(est.P, full.P) and seq.complete and est.P is seq.P
    assert not est.P.flags.writeable  # the cached, shared sequence stays read-only
    assert np.array_equal(est.sigma, np.sqrt(np.einsum("kii->ki", full.P)))


@pytest.mark.parametrize("outages", [(), ((20.0, 27.5),), ((5.0, 9.0), (30.0, 41.0))])
def test_variance_and_rows_equal_the_full_recursion_without_completing_P(outages):
    """The dashboard's bands and NEES read diag P and a subsample of P without the copies of P's
    repeated runs (Estimate.variance, CovarianceSequence.rows): bitwise the full recursion's."""
    sim = inscore.simulate(inscore.Scenario(duration=60, outages=outages), seed=0)
    kal.clear_cache()
    est = inscore.run_filter(sim)
    seq = est.covariance
    full = kal.compute_sequence(est.model, sim.t.shape[0], sim.aid_index, shortcut=False).P
    assert seq.source_rows(np.arange(full.shape[0])).max() < full.shape[0]
    rows, src = seq.stored()  # what the smoother reads: the same map, P's rows as written
    assert np.array_equal(src, seq.source_rows(np.arange(full.shape[0])))
    assert np.array_equal(rows[src], full)
    assert np.array_equal(est.variance, np.einsum("kii->ki", full)) and not est.variance.flags.writeable
    for index in (slice(0, None, 7), slice(3, None, 100), np.array([0, 5999, 4000, 17])):
        assert np.array_equal(seq.rows(index), full[index])
    assert np.array_equal(est.sigma, np.sqrt(np.einsum("kii->ki", full)))
    assert not seq.complete  # none of it wrote P's copies
    assert est.variance is seq.diagonal()  # computed once, shared by the three modes


def test_the_cache_key_tells_epoch_sets_apart():
    """The epochs enter the key in run-length form: sets that differ in one epoch, in where a
    gap changes, or only in their first epoch are different keys."""
    sim = inscore.simulate(inscore.Scenario(duration=10), seed=0)
    model = inscore.build_model(sim.scenario)
    N = sim.t.shape[0]
    base = np.arange(0, N - 5, 10)
    variants = [base, np.delete(base, 40), np.delete(base, 41), base[1:], base + 1, base[:-1],
                np.concatenate([base[:50], base[50:] + 1]), np.concatenate([base[:51], base[51:] + 1])]
    kal.clear_cache()
    seqs = [kal.covariance_sequence(model, N, v) for v in variants]
    assert len({id(s) for s in seqs}) == len(variants)
    assert kal.covariance_sequence(model, N, base.copy()) is seqs[0]
    with pytest.raises(ValueError, match="strictly increasing"):
        kal.covariance_sequence(model, N, np.array([0, 10, 10, 20]))
