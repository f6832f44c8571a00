"""Smoother speed next to the filter's: steps/s of ``inscore.smooth`` and ``inscore.run_filter``
on the lab model, 1e5 and 1e6 steps, one process, one core.

    python benchmarks/smoother.py            # 1e5 and 1e6 steps
    python benchmarks/smoother.py --quick    # 1e4 and 1e5, a smoke test

Two figures per size:

* warm: the model's covariance part is cached (a new seed, another mode, a Monte Carlo run):
  the filter runs its state recursion, the smoother its backward pass over the means;
* cold: a new model every repetition (a slider moved), so the filter computes its covariance
  and gain sequence and the smoother its gains and ``P_s`` as well.

Exits 1 if a warm smoother pass on the largest size costs more than 2x a warm filter pass
(the target; the margin is the target itself, the machine may be busy).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import itertools  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import inscore  # noqa: E402

_FRESH = itertools.count(1)


def _median(fn, reps):
    fn()
    ts = []
    for i in range(reps):
        t0 = time.perf_counter()
        fn(i)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def bench(n_steps: int, reps: int) -> tuple[float, float, float, float]:
    """``(filter warm, smoother warm, filter cold, smoother cold)`` in steps/s."""
    sc = inscore.Scenario(duration=(n_steps - 1) * 0.01, outages=((30.0, 40.0),))
    sim = inscore.simulate(sc, seed=1)
    est = inscore.run_filter(sim)
    inscore.smooth(est)
    f_warm = _median(lambda i=0: inscore.run_filter(sim), reps)
    s_warm = _median(lambda i=0: inscore.smooth(est), reps)

    def tuning(i):  # a new filter model every call: nothing cached
        return inscore.Tuning(r_scale=1.0 + 1e-7 * next(_FRESH))

    def filter_cold(i=0):
        inscore.run_filter(sim, tuning=tuning(i))

    def both_cold(i=0):
        inscore.smooth(inscore.run_filter(sim, tuning=tuning(i)))

    f_cold = _median(filter_cold, reps)
    fs_cold = _median(both_cold, reps)
    N = sim.t.shape[0]
    return N / f_warm, N / s_warm, N / f_cold, N / max(fs_cold - f_cold, 1e-12)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes (1e4, 1e5 steps)")
    args = ap.parse_args(argv)
    sizes = (10_001, 100_001) if args.quick else (100_001, 1_000_001)
    print(f"{'steps':>10} {'filter warm':>14} {'smoother warm':>14} {'ratio':>6}   "
          f"{'filter cold':>14} {'smoother cold':>14} {'ratio':>6}")
    print(" " * 11 + "(steps/s; ratio = smoother time / filter time)")
    ok = True
    for n in sizes:
        fw, sw, fc, sc_ = bench(n, reps=5 if n <= 200_000 else 3)
        print(f"{n:>10,} {fw / 1e6:>12.1f} M {sw / 1e6:>12.1f} M {fw / sw:>6.2f}   "
              f"{fc / 1e6:>12.1f} M {sc_ / 1e6:>12.1f} M {fc / sc_:>6.2f}")
        if n == sizes[-1]:
            ok = fw / sw <= 2.0
    print("target: a warm smoother pass on the largest size <= 2x a warm filter pass:",
          "met" if ok else "NOT met")
    return 0 if ok else 1


if __name__ == "__main__":
    from results import main_writing_results  # benchmarks/results.py: --write-results

    sys.exit(main_writing_results(main, 'RTS smoother speed (benchmarks/smoother.py)'))
