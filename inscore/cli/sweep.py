"""The ``inscore sweep`` command: parse, validate, run with a progress bar, summarise."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..kalman.modes import MODES
from ..model.errors import InscoreValueError
from ..sweep.execute import SweepResult, run_sweep
from ..sweep.fields import FIELDS
from ..sweep.grid import parse_grid, parse_set
from ..sweep.plan import SweepPlan, describe, plan_sweep
from ..sweep.store import open_output, read_sweep, row_key

__all__ = ["LineStream", "ProgressBar", "build_parser", "main"]


class LineStream:
    """A stream for tqdm that is not a terminal: each redraw becomes a line of its own."""

    def __init__(self, stream):
        self.stream = stream
        self._last = ""

    def write(self, text: str) -> None:
        text = text.replace("\r", "").rstrip("\n")
        if text.strip() and text != self._last:
            self.stream.write(text + "\n")
            self._last = text

    def flush(self) -> None:
        self.stream.flush()


class ProgressBar:
    """A :mod:`tqdm` bar on stderr, as a :func:`run_sweep` ``progress`` callback.

    On a terminal it redraws in place; into a file or a CI log it writes a line about every
    10 % of the points, not one per point. The failed points are counted beside it.
    """

    def __init__(self, total: int, stream=None):
        from tqdm import tqdm

        stream = stream or sys.stderr
        tty = getattr(stream, "isatty", lambda: False)()
        self.failed = 0
        self._bar = tqdm(total=total, file=stream if tty else LineStream(stream), dynamic_ncols=tty,
                         ascii=not tty, mininterval=0.1 if tty else 0.0,
                         miniters=1 if tty else max(1, total // 10), smoothing=0.1,
                         bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} points{postfix} "
                                    "[{elapsed}<{remaining}]")

    def __call__(self, done: int, total: int, row: dict) -> None:
        if row["status"] != "ok":
            self.failed += 1
            self._bar.set_postfix(failed=self.failed, refresh=False)
        self._bar.update(done - self._bar.n)

    def close(self) -> None:
        """End the bar's line (idempotent)."""
        self._bar.close()


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser of ``inscore sweep``."""
    fl = ", ".join(FIELDS)
    p = argparse.ArgumentParser(
        prog="inscore sweep",
        description="Monte Carlo sweep over a grid of scenario/tuning fields. Each point runs --runs "
                    "simulations + filters and writes one row: RMSE and predicted sigma per state, "
                    "averaged NEES/NIS and the fraction inside their 95% bands. Resumable: points "
                    "already in --out are skipped.",
        epilog=f"Fields: {fl}. Example: inscore sweep --grid q_scale=0.01:100:9:log "
               f"--grid r_scale=0.01:100:9:log --runs 50 --out sweep.csv")
    p.add_argument("--grid", action="append", default=[], metavar="NAME=START:STOP:COUNT[:log|lin]",
                   help="a swept field: COUNT values from START to STOP (lin by default), or a list "
                        "NAME=a,b,c; repeat for more dimensions")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a field fixed for every point, e.g. --set h=0.005; repeatable")
    p.add_argument("--runs", type=int, default=50, metavar="N", help="Monte Carlo runs per point "
                   "(default 50)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0); each point's seed is "
                   "derived from it and the point")
    p.add_argument("--mode", choices=MODES, default=None, help="filter (default direct)")
    p.add_argument("--settle", type=float, default=1.0, metavar="S",
                   help="skip the first S seconds in the NEES/NIS figures (default 1)")
    p.add_argument("--out", type=Path, required=True, metavar="FILE.csv|FILE.parquet",
                   help="output file; appended to and resumed from")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help=f"local worker processes (default all cores: {os.cpu_count()}; 1 runs in "
                        f"this process)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run on this Dask distributed scheduler instead of the local pool")
    p.add_argument("--retry-failed", action="store_true",
                   help="run again the points the output records as failed")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _summary(res: SweepResult, all_rows: list[dict[str, Any]], plan: SweepPlan) -> str:
    lines = []
    n = len(plan.points)
    rate = res.run_steps / res.seconds if res.seconds > 0 else float("nan")
    lines.append(f"{len(res.rows)} points run in {res.seconds:.1f} s ({rate / 1e6:.3g} M run-steps/s), "
                 f"{res.skipped} already done, {n} in the grid")
    keys = {p.key for p in plan.points}
    rows = [r for r in all_rows if row_key(r, plan.param_names) in keys]
    ok = [r for r in rows if r["status"] == "ok"]
    bad = [r for r in rows if r["status"] != "ok"]
    swept = [name for name, _ in plan.grids]
    if ok:
        show = lambda r: describe({k: r[k] for k in swept})  # noqa: E731
        best = min(ok, key=lambda r: r["rmse_x"])
        cons = max(ok, key=lambda r: (r["nees_inside"], -abs(r["nees_mean"] - 5)))
        lines.append(f"lowest position RMSE: {best['rmse_x']:.4g} m at {show(best)} "
                     f"(NEES inside {100 * best['nees_inside']:.0f}%)")
        lines.append(f"most consistent: NEES inside its band {100 * cons['nees_inside']:.0f}% of the "
                     f"time (mean {cons['nees_mean']:.3g}; 5 when consistent) at {show(cons)}")
    if bad:
        lines.append(f"{len(bad)} points failed (the error column says why; --retry-failed runs them "
                     f"again), e.g. {describe({k: bad[0][k] for k in swept})}: {bad[0]['error']}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``inscore sweep ARGS``; returns the exit code.

    0: every point of the grid is in the output and ok; 1: some points failed (recorded);
    2: bad input (nothing run); 130: interrupted (what finished is written; run the same
    command again to resume).
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    try:
        ns = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        plan = plan_sweep([parse_grid(g) for g in ns.grid], dict(parse_set(s) for s in ns.set),
                          runs=ns.runs, seed=ns.seed, mode=ns.mode, settle=ns.settle)
        if ns.workers is not None and ns.workers < 1:
            raise InscoreValueError(f"--workers = {ns.workers} is not allowed: it must be >= 1.",
                                    "workers")
        # check the output before starting: columns, suffix, folder
        writer, done, _rows = open_output(ns.out, plan, ns.retry_failed)
        writer.close()
    except InscoreValueError as exc:
        print(f"inscore sweep: error: {exc}", file=sys.stderr)
        return 2
    for w in plan.warnings:
        print(f"inscore sweep: warning: {w}", file=sys.stderr)
    todo = sum(p.key not in done for p in plan.points)
    where = f"Dask at {ns.scheduler}" if ns.scheduler else \
        f"{ns.workers or os.cpu_count()} local worker(s)"
    print(f"inscore sweep: {len(plan.points)} points x {plan.points[0].runs} runs "
          f"({plan.run_steps / 1e6:.3g} M run-steps), {len(plan.points) - todo} already in {ns.out}; "
          f"running {todo} on {where}", file=sys.stderr)
    bar = None if ns.quiet else ProgressBar(todo)
    code = 0
    try:
        res = run_sweep(plan, out=ns.out, workers=ns.workers, scheduler=ns.scheduler, progress=bar,
                        retry_failed=ns.retry_failed)
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        print(f"\ninscore sweep: interrupted; the finished points are in {ns.out}: run the same command "
              f"again to resume.", file=sys.stderr)
        return 130
    except InscoreValueError as exc:
        print(f"inscore sweep: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if bar is not None:
            bar.close()
    all_rows = read_sweep(ns.out)
    print(_summary(res, all_rows, plan))
    print(f"wrote {ns.out}")
    keys = {p.key for p in plan.points}
    if any(r["status"] != "ok" for r in all_rows if row_key(r, plan.param_names) in keys):
        code = 1
    return code

