"""Prepare time of each mathematics tab (the worker-thread part of change-to-painted) on the
lab scenario with an outage: p50 and p95 over a few runs with a new seed each (the model's
covariance parts cached, as after a data-only change) and over new models (a slider moved).

    python benchmarks/math_views.py [--reps 15]
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time

import numpy as np

import inscore
from app.views import Run
from app.views.consistency import ConsistencyView
from app.views.gain import GainView
from app.views.innovations import InnovationsView
from app.views.model import ModelView
from app.views.smoother import SmootherView
from app.views.step import StepView


def make(seed: int, r1: float) -> Run:
    sc = inscore.Scenario(outages=((40.0, 50.0),), r1=r1)
    sim = inscore.simulate(sc, seed=seed)
    return Run(sc, inscore.Tuning(), "direct", sim, inscore.run_filter(sim), {"seed": seed})


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=15)
    args = ap.parse_args(argv)
    fresh = itertools.count(1)
    views = [ModelView(), StepView(), GainView(), InnovationsView(), ConsistencyView(), SmootherView()]
    for v in views:
        v.prepare(make(0, 0.001))  # compile / warm
    print(f"{'tab':<22} {'new seed p50':>12} {'p95':>8} {'new model p50':>14} {'p95':>8}   (ms)")
    for v in views:
        out = []
        for change in ("seed", "model"):
            ts = []
            for i in range(args.reps):
                run = make(i + 1, 0.001) if change == "seed" else make(1, 0.001 * (1 + 1e-3 * next(fresh)))
                t0 = time.perf_counter()
                v.prepare(run)
                ts.append(1e3 * (time.perf_counter() - t0))
            out += [np.percentile(ts, 50), np.percentile(ts, 95)]
        print(f"{v.title:<22} {out[0]:>12.1f} {out[1]:>8.1f} {out[2]:>14.1f} {out[3]:>8.1f}")
    print("consistency: runs =", views[4].runs, "(the slider's default); 200 runs:")
    views[4].runs = 200
    ts = []
    for i in range(max(3, args.reps // 3)):
        run = make(100 + i, 0.001)
        t0 = time.perf_counter()
        views[4].prepare(run)
        ts.append(1e3 * (time.perf_counter() - t0))
    print(f"{'Consistency (200)':<22} {np.percentile(ts, 50):>12.1f} {np.percentile(ts, 95):>8.1f}")


if __name__ == "__main__":
    from results import main_writing_results  # benchmarks/results.py: --write-results

    sys.exit(main_writing_results(main, "The mathematics tabs' worker thread (benchmarks/math_views.py)"))
