"""Running a sweep's points: one point, and the serial, process-pool and Dask executors.

:func:`run_sweep` runs the points of a plan that are not in the output yet and writes
each row as it finishes (:mod:`inscore.sweep.store`); :func:`evaluate_point` is pure, so
a point gives the same row in this process, a pool worker or a Dask worker.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..evaluate.montecarlo import run_monte_carlo
from ..model.errors import InscoreValueError
from ..model.values import STATE_NAMES
from .fields import METRIC_COLUMNS
from .plan import SweepPlan, SweepPoint
from .store import open_output

__all__ = ["DASK_TIMEOUT", "SweepResult", "evaluate_point", "run_sweep"]

#: How long a Dask client waits for its scheduler.
DASK_TIMEOUT = "20s"


def evaluate_point(point: SweepPoint) -> dict[str, Any]:
    """Run one point's Monte Carlo and return its output row (never raises).

    A failure (any exception) gives a row with ``status = "failed"``, the reason in
    ``error`` and NaN metrics. Pure: the same point gives the same row on any worker.
    """
    row: dict[str, Any] = dict(point.params)
    row.update(runs=point.runs, seed=point.seed, settle=point.settle, status="ok", error="",
               steps=point.scenario.n_steps)
    try:
        mc = run_monte_carlo(point.scenario, runs=point.runs,
                             seed=np.random.SeedSequence(list(point.entropy)),
                             mode=point.mode, tuning=point.tuning)
        rmse, sigma = mc.rmse, mc.sigma
        for i, s in enumerate(STATE_NAMES):
            row[f"rmse_{s}"] = float(rmse[i])
        for i, s in enumerate(STATE_NAMES):
            row[f"sigma_{s}"] = float(sigma[i])
        ne = mc.nees[mc.t >= point.settle]
        ni = mc.nis[mc.t_aid >= point.settle]
        row["nees_mean"] = float(np.mean(ne)) if ne.size else math.nan
        row["nees_inside"] = mc.nees_inside(point.settle)
        row["nis_mean"] = float(np.mean(ni)) if ni.size else math.nan
        row["nis_inside"] = mc.nis_inside(point.settle)
        bad = [c for c in METRIC_COLUMNS[1:] if not math.isfinite(row[c])
               and not (c.startswith("nis") and ni.size == 0)]
        if bad:
            row["status"] = "failed"
            row["error"] = f"the filter diverged: {', '.join(bad)} are not finite"
    except Exception as exc:  # recorded, not lost: the sweep goes on
        row["status"] = "failed"
        row["error"] = f"{type(exc).__name__}: {exc}"
    for c in METRIC_COLUMNS[1:]:
        row.setdefault(c, math.nan)
    return row


def _iter_serial(points, cancel):
    for p in points:
        if cancel is not None and cancel.is_set():
            return
        yield evaluate_point(p)


def _init_worker() -> None:  # pragma: no cover (runs in the pool's processes)
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C


def _iter_pool(points, workers, cancel):
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    if threading.active_count() == 1 and "fork" in mp.get_all_start_methods():
        ctx = mp.get_context("fork")  # no threads to break: the fastest start, numba code inherited
    else:  # a threaded host (a server, a Dask client): fork is unsafe there
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["inscore.sweep"])
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker)
    try:
        pending = set()
        it = iter(points)
        # keep a bounded queue (2 per worker): cancel is prompt and memory stays flat
        for p in it:
            pending.add(ex.submit(evaluate_point, p))
            if len(pending) >= 2 * workers:
                break
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                yield fut.result()
            if cancel is not None and cancel.is_set():
                return
            for p in it:
                pending.add(ex.submit(evaluate_point, p))
                if len(pending) >= 2 * workers:
                    break
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


def _iter_dask(points, scheduler, cancel):
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise InscoreValueError("--scheduler needs Dask: pip install 'inscore[sweep]' (dask[distributed]).",
                                "scheduler") from None
    try:
        client = Client(scheduler, timeout=DASK_TIMEOUT)
    except (OSError, TimeoutError) as exc:
        raise InscoreValueError(f"--scheduler {scheduler!r}: cannot reach the Dask scheduler ({exc}).",
                                "scheduler") from None
    futures = []
    try:
        futures = client.map(evaluate_point, list(points), pure=False)
        for fut in as_completed(futures):
            yield fut.result()
            if cancel is not None and cancel.is_set():
                return
    finally:
        if futures:
            client.cancel(futures)
        client.close()


@dataclass
class SweepResult:
    """What :func:`run_sweep` did."""

    plan: SweepPlan
    rows: list[dict[str, Any]] = field(default_factory=list)
    """The rows computed by this call, in completion order."""
    skipped: int = 0
    """Points already in the output (not run again)."""
    seconds: float = 0.0
    cancelled: bool = False

    @property
    def failed(self) -> list[dict[str, Any]]:
        """The rows of this call whose point failed."""
        return [r for r in self.rows if r["status"] != "ok"]

    @property
    def run_steps(self) -> int:
        """Filter steps run by this call (runs x samples, summed over its points)."""
        return sum(int(r["runs"]) * int(r["steps"]) for r in self.rows)


def run_sweep(plan: SweepPlan, out: str | os.PathLike | None = None, workers: int | None = None,
              scheduler: str | None = None, progress: Callable[[int, int, dict], None] | None = None,
              cancel=None, retry_failed: bool = False) -> SweepResult:
    """Run the points of ``plan`` that are not in ``out`` yet; write each row as it finishes.

    ``workers``: processes of the local pool (default all cores; 1 runs in this
    process); ``scheduler``: a Dask scheduler address (``tcp://HOST:PORT``) instead
    of the local pool; ``progress(done, total, row)`` after each point;
    ``cancel``: a :class:`threading.Event`: set it to stop after the running points
    (their rows are kept); ``retry_failed``: run again the points recorded as failed.
    """
    t0 = time.perf_counter()
    writer, done_keys, _existing = (None, set(), []) if out is None else open_output(
        Path(out), plan, retry_failed)
    todo = [p for p in plan.points if p.key not in done_keys]
    result = SweepResult(plan=plan, skipped=len(plan.points) - len(todo))
    if workers is None:
        workers = os.cpu_count() or 1
    workers = int(workers)
    if workers < 1:
        raise InscoreValueError(f"--workers = {workers} is not allowed: it must be >= 1.", "workers")
    if scheduler is not None:
        it = _iter_dask(todo, scheduler, cancel)
    elif workers == 1 or len(todo) <= 1:
        it = _iter_serial(todo, cancel)
    else:
        it = _iter_pool(todo, min(workers, len(todo)), cancel)
    try:
        for row in it:
            if writer is not None:
                writer.write(row)
            result.rows.append(row)
            if progress is not None:
                progress(len(result.rows), len(todo), row)
    finally:
        if hasattr(it, "close"):
            it.close()
        if writer is not None:
            writer.close()
        result.seconds = time.perf_counter() - t0
        result.cancelled = len(result.rows) < len(todo)
    return result
