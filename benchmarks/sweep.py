"""Sweep and Monte Carlo speed, in run-steps per second (one filter step of one run).

    python benchmarks/sweep.py [--quick]

Prints:

1. the state recursion alone (``inscore.kalman.state_loop_batch``, the gain sequence
   reused) on pre-simulated inputs, 100 runs x 1e4 steps, one thread (target >= 50 M
   run-steps/s per core);
2. a 100-run x 1e4-step Monte Carlo (``inscore.run_monte_carlo``), split into its parts
   (simulation, recursion, NEES/NIS/RMSE accumulation), to show where the time goes;
3. a small sweep (4 x 4 points x 25 runs x 1e4 steps) locally on 1 and 2 workers and
   through a Dask ``LocalCluster`` on 127.0.0.1 with 2 workers, and the scaling ratio.

With ``--store`` it prints instead the cost of the sweep's storage at 1e5 points (the
choice made in ``inscore.sweep.store``): SQLite journal, ``pyarrow.dataset`` part files and
the former CSV journal folded into the Parquet file every 5 s -- write cost, reading back
for a resume, and points lost when the writer is killed with SIGKILL.

Every figure is the best of a few repeats after a warm-up (numba compiled, covariance
cached, pool started where the pool is not what is measured).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

import inscore
from inscore.kalman import covariance_sequence, mc_direct_block, state_loop_batch
from inscore.simulate import aiding_epochs
from inscore.sweep import parse_grid, plan_sweep, run_sweep


def best(fn, repeat=3):
    """Best wall time of ``repeat`` calls of ``fn`` (s), after one warm-up call."""
    fn()
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts)


def inputs(runs=100, sc=None):
    """Pre-simulated inputs of the state recursion for ``runs`` runs of ``sc``."""
    sc = sc or inscore.Scenario()
    model = inscore.build_model(sc)
    idx, keep = aiding_epochs(sc)
    aid = idx[keep]
    seq = covariance_sequence(model, sc.n_steps, aid)
    sims = [inscore.simulate(sc, seed=i) for i in range(runs)]
    u = np.stack([s.u for s in sims])
    y = np.stack([s.y for s in sims])
    x_true = np.stack([s.x_true for s in sims])
    return sc, model, seq, aid, u, y, x_true


def bench_kernel(runs=100):
    """Run-steps/s of the engine's compiled state recursion alone."""
    sc, model, seq, aid, u, y, _ = inputs(runs)
    N, M = sc.n_steps, aid.shape[0]
    x_out = np.empty((runs, N, 5))
    innov = np.empty((runs, M, 2))
    x0 = np.asarray(model.x0, dtype=float)
    t = best(lambda: state_loop_batch(model.Phi, model.Delta, seq.K, x0, u, y, aid, x_out, innov), 5)
    return runs * N / t


def bench_mc(runs=100):
    """Run-steps/s of run_monte_carlo and of its parts."""
    sc = inscore.Scenario()
    N = sc.n_steps
    t_mc = best(lambda: inscore.run_monte_carlo(sc, runs=runs, seed=1))
    t_sim = best(lambda: [inscore.simulate(sc, seed=i) for i in range(runs)])
    _, model, seq, aid, u, y, x_true = inputs(runs, sc)
    x_out = np.empty((runs, N, 5))
    innov = np.empty((runs, aid.shape[0], 2))
    x0 = np.asarray(model.x0, dtype=float)
    t_rec = best(lambda: state_loop_batch(model.Phi, model.Delta, seq.K, x0, u, y, aid, x_out, innov))
    Pinv = np.linalg.inv(np.asarray(seq.P))
    Sinv = np.linalg.inv(np.asarray(seq.S))

    def acc():
        e = x_true - x_out
        np.einsum("rni,nij,rnj->n", e, Pinv, e)
        np.einsum("rni,rni->ni", e, e)
        np.einsum("rmi,mij,rmj->m", innov, Sinv, innov)

    t_acc = best(acc)
    t_stack = best(lambda: (np.stack([x_true[i] for i in range(runs)]),
                            np.stack([u[i] for i in range(runs)])))
    return {"mc": t_mc, "simulate": t_sim, "recursion": t_rec, "nees/nis/rmse": t_acc,
            "stack copies": t_stack, "run_steps": runs * N}


def bench_fused(runs=100):
    """Recursion + accumulation: a recursion then numpy einsum passes, against the engine's fused
    pass (``inscore.kalman.mc_direct_block``, what ``run_monte_carlo`` runs)."""
    sc, model, seq, aid, u, y, x_true = inputs(runs)
    N, M = sc.n_steps, aid.shape[0]
    Pinv = np.linalg.inv(np.asarray(seq.P))
    Sinv = np.linalg.inv(np.asarray(seq.S))
    x0 = np.asarray(model.x0, dtype=float)
    x_out = np.empty((runs, N, 5))
    innov = np.empty((runs, M, 2))

    def engine():
        state_loop_batch(model.Phi, model.Delta, seq.K, x0, u, y, aid, x_out, innov)
        e = x_true - x_out
        return (np.einsum("rni,nij,rnj->n", e, Pinv, e), np.einsum("rni,rni->ni", e, e),
                np.einsum("rmi,mij,rmj->m", innov, Sinv, innov))

    def fused():
        out = (np.zeros(N), np.zeros((N, 5)), np.zeros(M))
        mc_direct_block(model.Phi, model.Delta, seq.K, x0, u, y, aid, x_true, Pinv, Sinv, *out)
        return out

    a, b = engine(), fused()
    ok = all(np.allclose(p, q, rtol=1e-9, atol=0) for p, q in zip(a, b, strict=True))
    return runs * N / best(engine), runs * N / best(fused), ok


def bench_hardware():
    """Throughput of 2 processes relative to 1, for numpy-heavy work (simulate) and the kernel."""
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(2) as ex:
        list(ex.map(_hw_task, ["warm", "warm"]))
        out = {}
        for kind in ("simulate", "kernel"):
            t1 = ex.submit(_hw_task, kind).result()
            t2 = max(ex.map(_hw_task, [kind, kind]))
            out[kind] = 2 * t1 / t2
    return out


def _hw_task(kind):
    sc = inscore.Scenario()
    if kind == "warm":
        bench_kernel(2)
        return 0.0
    t0 = time.perf_counter()
    if kind == "simulate":
        for i in range(200):
            inscore.simulate(sc, seed=i)
    else:
        bench_kernel(50)
    return time.perf_counter() - t0


def bench_sweep(workers=None, scheduler=None, runs=25, count=4):
    """Run-steps/s of a ``count`` x ``count`` q_scale x r_scale sweep (1e4 steps per run)."""
    plan = plan_sweep([parse_grid(f"q_scale=0.1:10:{count}:log"), parse_grid(f"r_scale=0.1:10:{count}:log")],
                      runs=runs, seed=0)
    t0 = time.perf_counter()
    res = run_sweep(plan, workers=workers, scheduler=scheduler)
    t = time.perf_counter() - t0
    assert len(res.rows) == count * count and not res.failed
    return plan.run_steps / t, t, res.rows


# --------------------------------------------------------------------------- storage
def _rows(n):
    """``n`` synthetic sweep rows (distinct q_scale) with the real columns."""
    plan = plan_sweep([parse_grid("q_scale=1,2")], {"duration": 2.0}, runs=1, settle=0.5)
    template = run_sweep(plan, workers=1).rows[0]
    rows = []
    for i in range(n):
        r = dict(template)
        r["q_scale"] = float(i + 1)
        rows.append(r)
    return plan.columns, rows


def _parts_write(folder, columns, rows, batch):
    """pyarrow.dataset part files: one Parquet file per ``batch`` rows."""
    import pyarrow.parquet as pq

    from inscore.sweep import store

    folder.mkdir(exist_ok=True)
    for i in range(0, len(rows), batch):
        pq.write_table(store.arrow_table(rows[i:i + batch], columns), folder / f"part-{i:08d}.parquet")


def _parts_read(folder):
    import pyarrow.dataset as ds

    return ds.dataset(folder, format="parquet").to_table().num_rows


def _killed_writer(kind, path, columns, rows, conn):  # pragma: no cover (forked)
    from inscore.sweep import store

    if kind in ("sqlite", "csv"):
        w = store.SqliteJournal(path, columns) if kind == "sqlite" else store.CsvAppender(path, columns)
        for r in rows:
            w.write(r)
            conn.send(1)
    else:  # parts of 1000 rows: a row counts as written when its batch is
        import pyarrow.parquet as pq

        path.mkdir(exist_ok=True)
        for i in range(0, len(rows), 1000):
            for _ in rows[i:i + 1000]:
                conn.send(1)
            pq.write_table(store.arrow_table(rows[i:i + 1000], columns), path / f"part-{i:08d}.parquet")


def _loss_after_sigkill(kind, tmp, columns, rows, after=0.5):
    """Rows reported finished minus rows readable, after a SIGKILL ``after`` s into writing."""
    import multiprocessing
    import signal

    from inscore.sweep import store

    ctx = multiprocessing.get_context("fork")
    path = tmp / {"sqlite": "k.sqlite", "csv": "k.csv", "parts": "k.parts"}[kind]
    a, b = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_killed_writer, args=(kind, path, columns, rows, b))
    proc.start()
    b.close()
    time.sleep(after)
    os.kill(proc.pid, signal.SIGKILL)
    proc.join()
    done = 0
    while a.poll():
        try:
            done += a.recv()
        except EOFError:
            break
    if kind == "sqlite":
        j = store.SqliteJournal(path)
        have = len(j.rows())
        j.close()
    elif kind == "csv":
        have = len(store.read_sweep(path)) if path.exists() else 0
    else:
        have = _parts_read(path) if path.exists() and any(path.iterdir()) else 0
    return done, have


def _write_all(writer, rows, close=False):
    """Seconds to write every row through ``writer`` (and close it)."""
    t0 = time.perf_counter()
    for r in rows:
        writer.write(r)
    if close:
        writer.close()
    return time.perf_counter() - t0


def bench_store(n=100_000):
    """Print the storage figures at ``n`` points."""
    import tempfile
    from pathlib import Path

    import pyarrow.parquet as pq

    from inscore.sweep import store

    columns, rows = _rows(n)
    print(f"\nsweep storage, {n:,} points ({len(columns)} columns), one process")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        t_csv = _write_all(store.CsvAppender(tmp / "a.csv", columns), rows, close=True)
        w = store.ParquetWriter(tmp / "a.parquet", columns)
        t_sql = _write_all(w, rows)
        t0 = time.perf_counter()
        j = store.SqliteJournal(store.journal_path(tmp / "a.parquet"))  # what a resume reads
        back = len(j.rows())
        j.close()
        t_sql_read = time.perf_counter() - t0
        t0 = time.perf_counter()
        w.close()
        t_close = time.perf_counter() - t0
        m = n // 10
        t0 = time.perf_counter()
        _parts_write(tmp / "p1", columns, rows[:m], 1)
        t_p1 = (time.perf_counter() - t0) * n / m
        t0 = time.perf_counter()
        assert _parts_read(tmp / "p1") == m
        t_p1_read = (time.perf_counter() - t0) * n / m
        t0 = time.perf_counter()
        _parts_write(tmp / "p1000", columns, rows, 1000)
        t_p1000 = time.perf_counter() - t0
        t0 = time.perf_counter()
        pq.write_table(store.arrow_table(rows, columns), tmp / "fold.parquet")
        t_fold = time.perf_counter() - t0
        t0 = time.perf_counter()
        assert len(store.read_sweep(tmp / "a.csv")) == n
        t_csv_read = time.perf_counter() - t0
        print(f"  {'store':<44}{'write all':>11}{'per point':>11}{'read back':>11}")
        for name, tw, tr in (
                ("CSV output, a flushed line per point", t_csv, t_csv_read),
                ("SQLite journal, a commit per point (chosen)", t_sql, t_sql_read),
                ("  + its one Parquet write at the end", t_close, float("nan")),
                ("dataset part files, 1 point each (x10 est.)", t_p1, t_p1_read),
                ("dataset part files, 1000 points each", t_p1000, float("nan")),
                ("old: one 5-s fold of all rows to Parquet", t_fold, float("nan"))):
            read = f"{tr:>10.2f}s" if tr == tr else f"{'-':>11}"
            print(f"  {name:<44}{tw:>10.2f}s{1e6 * tw / n:>9.1f}us{read}")
        print(f"  old journal: a sweep writing {n:,} points over T seconds rewrote the whole file every "
              f"5 s: ~T/5 folds of up to {t_fold:.2f} s each (quadratic in the rows)")
        print(f"  read back {back:,} rows from SQLite")
        print("  SIGKILL 0.5 s into writing (rows reported finished / rows readable after the kill):")
        for kind in ("csv", "sqlite", "parts"):
            done, have = _loss_after_sigkill(kind, tmp, columns, rows)
            print(f"    {kind:<7} {done:>7,} finished / {have:>7,} readable: "
                  f"{max(0, done - have):,} lost")


def main(argv=None):
    """Print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sweep (for a smoke test)")
    ap.add_argument("--store", action="store_true", help="only the storage figures at 1e5 points")
    a = ap.parse_args(argv)
    print(f"inscore {inscore.__version__}, {os.cpu_count()} cores, numpy {np.__version__}")
    if a.store:
        bench_store(10_000 if a.quick else 100_000)
        return

    k = bench_kernel()
    print("\n1. state recursion alone (state_loop_batch, gains reused, 100 runs x 1e4 steps, 1 thread)")
    print(f"   {k / 1e6:8.1f} M run-steps/s   (target >= 50 M/s per core: "
          f"{'met' if k >= 50e6 else 'NOT met'})")

    m = bench_mc()
    rs = m.pop("run_steps")
    print("\n2. run_monte_carlo, 100 runs x 1e4 steps, 1 process")
    print(f"   {rs / m['mc'] / 1e6:8.2f} M run-steps/s   ({1e3 * m['mc']:.0f} ms per call)")
    for part in ("simulate", "recursion", "nees/nis/rmse", "stack copies"):
        print(f"     {part:<15} {1e3 * m[part]:7.1f} ms  ({100 * m[part] / m['mc']:4.0f}% of the call)")

    eng, fus, ok = bench_fused()
    print("\n   recursion + NEES/NIS/RMSE sums, 100 runs x 1e4 steps:")
    print(f"     loop, then numpy einsum:           {eng / 1e6:7.1f} M run-steps/s")
    print(f"     engine's fused pass (one numba):   {fus / 1e6:7.1f} M run-steps/s  ({fus / eng:.0f}x; "
          f"same sums to 1e-9: {ok})")

    hw = bench_hardware()
    print("\n   this machine, throughput of 2 processes / 1 process (2.0 = linear):")
    print(f"     numpy-heavy simulate(): {hw['simulate']:.2f}x    "
          f"compiled state recursion: {hw['kernel']:.2f}x")

    runs, count = (10, 3) if a.quick else (50, 6)
    r1, t1, rows1 = bench_sweep(workers=1, runs=runs, count=count)
    r2, t2, rows2 = bench_sweep(workers=2, runs=runs, count=count)
    print(f"\n3. sweep {count}x{count} points x {runs} runs x 1e4 steps")
    print(f"   local, 1 worker : {r1 / 1e6:6.2f} M run-steps/s  ({t1:.2f} s)")
    print(f"   local, 2 workers: {r2 / 1e6:6.2f} M run-steps/s  ({t2:.2f} s, incl. starting the pool)"
          f"  speed-up {t1 / t2:.2f}x")
    try:
        from dask.distributed import LocalCluster
    except ImportError:
        print("   Dask: not installed (pip install 'inscore[sweep]')")
    else:
        with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                          processes=True) as cluster:
            bench_sweep(scheduler=cluster.scheduler_address, runs=2, count=2)  # warm the workers
            rd, td, rowsd = bench_sweep(scheduler=cluster.scheduler_address, runs=runs, count=count)
        key = lambda r: (r["q_scale"], r["r_scale"])  # noqa: E731
        same = sorted(rowsd, key=key) == sorted(rows1, key=key) == sorted(rows2, key=key)
        print(f"   Dask LocalCluster, 2 workers: {rd / 1e6:6.2f} M run-steps/s  ({td:.2f} s)"
              f"  speed-up {t1 / td:.2f}x; results identical to local: {same}")


if __name__ == "__main__":
    from results import main_writing_results  # benchmarks/results.py: --write-results

    sys.exit(main_writing_results(main, 'Sweeps and Monte Carlo (benchmarks/sweep.py)'))
