"""Cost of the Allan view: an hour-long still recording at h and at h/10, ADEV, closed form.

    python benchmarks/allan.py            # 20 repetitions per case
    python benchmarks/allan.py --quick    # 5 repetitions

Times ``AllanView.prepare`` (the worker-thread part of the tab: two recordings drawn, four
overlapping ADEVs, closed forms, the -1/2 line), with its curve cache cleared and a new seed
every repetition (so every repetition draws and computes; only Greenhall's edf, which depends
on the lengths alone, stays cached as in a dashboard after its first Allan view), for the lab
IMU and two grades at h = 0.01 s, and the lab at h = 0.005 s, and prints p50 / p95 in ms
against the dashboard's latency target (p95 <= 500 ms for 1e6 steps).
Also the parts: drawing the errors (``still_errors``) and the ADEV of one series.
Exits 1 if a p95 is over twice the target (a generous margin for a busy machine).
"""

from __future__ import annotations

import argparse
import sys
import time
from types import SimpleNamespace

import numpy as np

import inscore
from app.views import allan as view_mod
from inscore.sensors.allan import allan_of_series, still_errors

TARGET_P95_MS = 500.0


def _times(fn, reps):
    fn(10_000)
    out = []
    for i in range(reps):
        t0 = time.perf_counter()
        fn(i)
        out.append(1e3 * (time.perf_counter() - t0))
    return np.percentile(out, 50), np.percentile(out, 95)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    reps = 5 if ap.parse_args(argv).quick else 20
    view = view_mod.AllanView()
    view.build(SimpleNamespace(rerun=lambda: None))
    worst = 0.0
    print(f"Allan view, 1 h still recording + h/10 over {3600 * view_mod.FINE_FRACTION:g} s, "
          f"{reps} repetitions (ms)")
    cases = (("lab", 0.01), ("consumer", 0.01), ("tactical", 0.01), ("lab", 0.005))
    for name, h in cases:
        sc = inscore.SENSOR_GRADES[name].scenario(h=h, duration=10.0)

        def once(i, sc=sc):
            view_mod._sensor_curves.cache_clear()
            run = SimpleNamespace(scenario=sc, tuning=None, mode="direct", sim=None, est=None,
                                  values={"seed": i + 1})
            view.prepare(run)

        p50, p95 = _times(once, reps)
        worst = max(worst, p95)
        n = int(3600 / h) + 1
        print(f"  {name:<9} h = {h:<6g} {n:>9,} samples: prepare p50 {p50:6.0f}  p95 {p95:6.0f}"
              f"  (target p95 <= {TARGET_P95_MS:.0f})")
    sc = inscore.Scenario()
    p50, _ = _times(lambda i: still_errors(sc, seed=i, duration=3600.0), reps)
    a, _g = still_errors(sc, seed=0, duration=3600.0)
    q50, _ = _times(lambda i: allan_of_series(a, sc.h), reps)
    print(f"  parts at h = 0.01: still_errors (2 series of 360,001) {p50:.0f} ms, "
          f"ADEV of one series {q50:.0f} ms")
    ok = worst <= 2 * TARGET_P95_MS
    print(f"worst p95 {worst:.0f} ms: {'ok' if worst <= TARGET_P95_MS else 'over the target'}"
          f"{'' if ok else ' by more than 2x'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
