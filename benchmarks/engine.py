"""Engine speed: inscore against FilterPy on the same filter, one process, one core.

    python benchmarks/engine.py            # full run
    python benchmarks/engine.py --quick    # smaller sizes, for a smoke test
    python benchmarks/engine.py --before REV   # "before" = the engine at git REV

"Before" figures come from the engine as it was at ``--before`` (default: :data:`BEFORE_REV`,
the engine with generic loops), extracted from git into a temporary package and run in the
same process, so before, after and FilterPy are measured under the same load.

Prints steps/s of inscore's run_filter (the lab model, 1e5 steps, covariance
included, the covariance cache cleared before every repetition) and of FilterPy's
predict/update loop on identical inputs, their ratio; the lab default scenario
simulated and filtered in all three modes; a 1e7-step run with its peak memory; and
what the first call costs in a fresh process, with and without numba's cache.
Exits 1 if the ratio is below half the 500x target (a generous margin).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import inscore  # noqa: E402

TARGET_RATIO = 500.0
#: The engine with generic loops (eager free INS, generic indirect loops, fresh output arrays).
BEFORE_REV = "f6c3bb2"


def load_before(rev):
    """The ``inscore`` package at git ``rev`` (every ``.py`` file below ``inscore/``) as a
    separate module ``inscore_before``."""
    import importlib.util

    root = subprocess.run(["git", "rev-parse", "--show-toplevel"], capture_output=True, text=True,
                          check=True).stdout.strip()
    folder = tempfile.mkdtemp(prefix="inscore_before_")
    pkg = os.path.join(folder, "inscore_before")
    names = subprocess.run(["git", "-C", root, "ls-tree", "-r", "--name-only", rev, "inscore/"],
                           capture_output=True, text=True, check=True).stdout.split()
    for name in names:
        if not name.endswith(".py"):
            continue
        text = subprocess.run(["git", "-C", root, "show", f"{rev}:{name}"], capture_output=True,
                              text=True, check=True).stdout
        path = os.path.join(pkg, os.path.relpath(name, "inscore"))
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, "w") as f:
            f.write(text)
    spec = importlib.util.spec_from_file_location("inscore_before", os.path.join(pkg, "__init__.py"),
                                                  submodule_search_locations=[pkg])
    mod = importlib.util.module_from_spec(spec)
    sys.modules["inscore_before"] = mod
    spec.loader.exec_module(mod)
    return mod


def _median_time(fn, reps):
    fn()
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def _paired_median_times(fa, fb, reps):
    """Median times of ``fa`` and ``fb``, run alternately (a busy machine slows both alike)."""
    fa()
    fb()
    ta, tb = [], []
    for _ in range(reps):
        for fn, ts in ((fa, ta), (fb, tb)):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
    return float(np.median(ta)), float(np.median(tb))


def _cold_run(sim, engine):
    cache = sys.modules[engine.__name__ + ".kalman"]

    def run():
        cache.clear_cache()  # covariance and gains recomputed every time
        engine.run_filter(sim)

    return run


def bench_inscore(sim, reps, engine=inscore):
    """Steps/s of ``engine.run_filter`` with the covariance cache cleared every time."""
    return sim.t.shape[0] / _median_time(_cold_run(sim, engine), reps)


def bench_repeat(sim, reps):
    """Seconds per repeat run (cache warm), fresh output arrays vs ``out=`` the last estimate."""
    fresh = _median_time(lambda: inscore.run_filter(sim), reps)
    state = {"est": inscore.run_filter(sim)}

    def reuse():
        state["est"] = inscore.run_filter(sim, out=state["est"])

    return fresh, _median_time(reuse, reps)


def bench_filterpy(sim, model):
    from filterpy.kalman import KalmanFilter
    from filterpy.kalman import predict as fp_predict
    from filterpy.kalman import update as fp_update

    N = sim.t.shape[0]
    aid = dict(zip(sim.aid_index.tolist(), range(sim.aid_index.shape[0]), strict=True))
    GQG = model.process_cov
    u, y = sim.u, sim.y  # (sim.u is a property that stacks a new array: take it once)

    kf = KalmanFilter(dim_x=5, dim_z=2, dim_u=2)
    kf.F, kf.B, kf.Q, kf.R, kf.H = model.Phi, model.Delta, GQG, model.Rd, model.H
    kf.x, kf.P = model.x0.copy(), model.P0.copy()
    xs = np.empty((N, 5))
    t0 = time.perf_counter()
    for k in range(N):
        j = aid.get(k)
        if j is not None:
            kf.update(y[j])
        xs[k] = kf.x
        kf.predict(u=u[k])
    obj = N / (time.perf_counter() - t0)

    x, P = model.x0.copy(), model.P0.copy()
    t0 = time.perf_counter()
    for k in range(N):
        j = aid.get(k)
        if j is not None:
            x, P = fp_update(x, P, y[j], model.Rd, model.H)
        x, P = fp_predict(x, P, model.Phi, GQG, u[k], model.Delta)
    funcs = N / (time.perf_counter() - t0)
    return obj, funcs, xs


def _lab_three_modes(engine):
    sc = engine.Scenario()
    cache = sys.modules[engine.__name__ + ".kalman"]

    def run():
        cache.clear_cache()
        sim = engine.simulate(sc, seed=1)
        for mode in engine.MODES:
            engine.run_filter(sim, mode=mode)

    return run


def bench_lab_three_modes(reps, engine=inscore):
    """Seconds for the lab default simulated and filtered in all three modes (cold cache)."""
    return _median_time(_lab_three_modes(engine), reps)


_BIG = """
import json, resource, time
import inscore
sc = inscore.Scenario(duration={duration}, h={h})
t0 = time.perf_counter()
sim = inscore.simulate(sc, seed=0)
t1 = time.perf_counter()
est = inscore.run_filter(sim)
t2 = time.perf_counter()
print(json.dumps({{"steps": sc.n_steps, "simulate": t1 - t0, "filter": t2 - t1,
                  "peak_rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6}}))
"""

_FIRST = """
import json, time
t0 = time.perf_counter()
import inscore
t1 = time.perf_counter()
est = inscore.run_filter(inscore.simulate(inscore.Scenario(), seed=0))
t2 = time.perf_counter()
est = inscore.run_filter(inscore.simulate(inscore.Scenario(), seed=1))
t3 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "first": t2 - t1, "second": t3 - t2}))
"""


def _child(code, env=None):
    e = dict(os.environ)
    e.update(env or {})
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=e,
                         check=True, timeout=900)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    """Run the benchmark and print its figures; exit code 1 if far below target."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes (a smoke test)")
    ap.add_argument("--before", default=BEFORE_REV, metavar="REV", help=f"git revision of the "
                    f"'before' engine (default {BEFORE_REV}: the engine with generic loops)")
    ns = ap.parse_args(argv)
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core
    except (AttributeError, OSError):
        pass
    before = load_before(ns.before)
    print(f"inscore at HEAD against the engine at {ns.before} ('before') and FilterPy, one process, "
          f"one core, same run (load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    ratio = math.inf
    agree = 0.0
    smoother_ratio = 0.0
    for steps in ((10_000,) if ns.quick else (100_000, 1_000_000)):
        sc = inscore.Scenario(duration=(steps - 1) * 0.01)
        sim = inscore.simulate(sc, seed=0)
        sim_b = before.simulate(before.Scenario(duration=(steps - 1) * 0.01), seed=0)
        model = inscore.build_model(sc)
        reps = 5 if ns.quick or steps > 100_000 else 30
        t_now, t_before = _paired_median_times(_cold_run(sim, inscore), _cold_run(sim_b, before), reps)
        ins, ins_b = steps / t_now, steps / t_before
        # FilterPy: the best of its passes (the machine may be busy; be generous to it)
        passes = [bench_filterpy(sim, model) for _ in range(1 if ns.quick or steps > 100_000 else 3)]
        fp = max(max(p[0], p[1]) for p in passes)
        est = inscore.run_filter(sim)
        fp_x = passes[0][2]
        agree = max(agree, float(np.max(np.abs(est.x_hat - fp_x)) / np.max(np.abs(fp_x))))
        ratio = min(ratio, ins / fp)
        print(f"filter, lab model, {steps:,} steps, covariance included:")
        print(f"  inscore run_filter, before  {ins_b / 1e6:10.2f} M steps/s   ({ins_b / fp:6.0f}x FilterPy)")
        print(f"  inscore run_filter, now     {ins / 1e6:10.2f} M steps/s   ({ins / fp:6.0f}x FilterPy; "
              f"target >= {TARGET_RATIO:.0f}x)")
        print(f"  FilterPy, faster loop       {fp / 1e3:10.1f} k steps/s   (max relative difference of "
              f"the estimates {agree:.1e})")
        inscore.smooth(est)  # the smoother's covariance part is cached per model, like the filter's
        t_fw, t_sm = _paired_median_times(lambda: inscore.run_filter(sim),  # noqa: B023
                                          lambda: inscore.smooth(est), 5)  # noqa: B023
        print(f"  inscore smooth (RTS, warm)  {steps / t_sm / 1e6:10.2f} M steps/s   (smoother pass / filter "
              f"pass: {t_sm / t_fw:.2f}x warm, {t_sm * ins / steps:.2f}x the cold filter; target <= 2x)")
        if steps == 1_000_000:
            smoother_ratio = t_sm / t_fw
        t_reads = []
        for _ in range(3):  # the median of three (memory traffic is what a busy machine slows most)
            inscore.kalman.clear_cache()
            fresh = inscore.run_filter(sim)
            t0 = time.perf_counter()
            fresh.P  # noqa: B018  (completes the shared sequence's periodic copies, once)
            t_reads.append(time.perf_counter() - t0)
            del fresh
        t_p = float(np.median(t_reads))
        print(f"  first read of Estimate.P (writes its {steps * 200 / 1e6:.0f} MB of periodic copies, once "
              f"per model): {t_p * 1e3:.1f} ms; run_filter + that read: {(steps / ins + t_p) * 1e3:.1f} ms")
        if steps == 1_000_000 or ns.quick:
            sim2 = inscore.simulate(sc, seed=1)  # a new seed of the same model: covariance reused
            sim2_b = before.simulate(before.Scenario(duration=sc.duration), seed=1)
            inscore.run_filter(sim)
            before.run_filter(sim_b)
            t_now, t_before = _paired_median_times(lambda: inscore.run_filter(sim2),  # noqa: B023
                                                   lambda: before.run_filter(sim2_b), 7)  # noqa: B023
            print(f"  new seed, same model: before {t_before * 1e3:.1f} ms, now {t_now * 1e3:.1f} ms "
                  f"({t_before / t_now:.1f}x)")
            fresh, reuse = bench_repeat(sim2, 3 if ns.quick else 10)
            print(f"  repeat run, covariance cached: fresh arrays {fresh * 1e3:.1f} ms, out= the last "
                  f"estimate {reuse * 1e3:.1f} ms ({fresh / reuse:.2f}x)")

    reps = 20 if ns.quick else 100
    lab, lab_b = _paired_median_times(_lab_three_modes(inscore), _lab_three_modes(before), reps)
    print(f"lab default (1e4 steps) simulated + filtered in all three modes: before {lab_b * 1e3:.2f} ms, "
          f"now {lab * 1e3:.2f} ms (target <= 5 ms)")

    big_h = 1e-3 if ns.quick else 1e-4
    big = _child(_BIG.format(duration=1000.0, h=big_h))
    print(f"{big['steps']:,} steps: simulate {big['simulate']:.2f} s, filter {big['filter']:.2f} s, "
          f"peak resident memory {big['peak_rss_gb']:.2f} GB (limit {inscore.MAX_STEPS:,} steps)")

    with tempfile.TemporaryDirectory() as cold:
        c = _child(_FIRST, {"NUMBA_CACHE_DIR": cold})
        w = _child(_FIRST, {"NUMBA_CACHE_DIR": cold})
    print(f"fresh process, empty numba cache: import {c['import']:.2f} s, first run "
          f"{c['first']:.2f} s (compiles), second {c['second'] * 1e3:.1f} ms")
    print(f"fresh process, warm numba cache:  import {w['import']:.2f} s, first run "
          f"{w['first'] * 1e3:.0f} ms, second {w['second'] * 1e3:.1f} ms")
    if agree > 1e-9:
        print("FAIL: inscore and FilterPy disagree")
        return 1
    if smoother_ratio:
        print(f"smoother pass / filter pass at 1e6 steps (warm, median): {smoother_ratio:.2f}x "
              f"(target <= 2x: {'met' if smoother_ratio <= 2.0 else 'NOT met'})")
    if ratio < TARGET_RATIO / 2:
        print(f"FAIL: ratio {ratio:.0f}x is below half the target")
        return 1
    return 0


if __name__ == "__main__":
    from results import main_writing_results  # benchmarks/results.py: --write-results

    sys.exit(main_writing_results(main, 'Engine speed (benchmarks/engine.py)'))
