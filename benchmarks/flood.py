"""Floods against the class server, at full size, and what a real student sees meanwhile.

    .venv/bin/python benchmarks/flood.py                                   # this checkout
    git worktree add --detach /tmp/before <commit>                         # a checkout to compare
    .venv/bin/python benchmarks/flood.py --repo /tmp/before --write-results

Each checkout (this one, and ``--repo DIR``, served as ``python -m app`` with DIR first on
``PYTHONPATH``) runs a 2-process server on a free loopback port (4 pages prepared ahead per
worker, unused sessions discarded after 3 s), both started at the beginning. Then, flood by
flood, each server in turn (the order alternating from one flood to the next; before each
measure the server has its prepared pages ready), the flood of ``tests/support/flood.py`` runs
from 127.0.0.2 while ``/liveness`` is polled every 0.2 s and a student (127.0.0.1) moves a slider
in one tab and opens the page every 3 s in another:

- ``idle``: 2,000 TCP connections that send nothing, kept open for 12 s;
- ``slow``: 200 connections sending a page request's headers a byte a second, 12 s;
- ``static``: 1,000 GETs of ``/static/js/bokeh.min.js`` with a new query string each, 4 at a
  time (at most 60 s);
- ``pages``: 50 page GETs a second for 10 s, none of which opens its websocket;
- ``websocket``: 200 websocket upgrades, half cut before the end of their headers, half
  naming a session no page made (a server that builds a document for each of those is busy
  for minutes), never read, 12 s;
- ``emfile``: the router's open-files limit lowered to 40 above what it has open, and 500 idle
  connections kept past it for 10 s, so that its ``accept`` fails with EMFILE (last: a server
  it ends is not started again).

Before each measure every server's processes are quiet (at most 60 s of waiting: a flood may
leave a server busy after it, which would be counted against the next one's figures). For each
it prints ``/liveness`` at its worst, the student's page-open p95 and change-to-data
p95, and the server's open files and resident memory (all its processes; the workers' from
``/inscore-metrics`` after a garbage collection) before the flood and once it has closed what
the flood opened and discarded its sessions (at most 30 s after). The criteria of issue 25:
``/liveness`` <= 1 s, page open p95 <= 5 s, change p95 <= 500 ms, and the files and memory back
to their level. ``--write-results`` rewrites this benchmark's section of
``benchmarks/RESULTS.md`` (the file is made if missing; other sections are kept). Every wait is
bounded; each server is stopped by its PID.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]  # benchmarks.load; support (tests/support)

from machine import speed_line  # noqa: E402
from support import flood as F  # noqa: E402
from support.server import ServerProcess  # noqa: E402

RESULTS = ROOT / "benchmarks" / "RESULTS.md"
SECTION = "## Floods (benchmarks/flood.py)"
PREPARED = 4
KINDS = ("idle", "slow", "static", "pages", "websocket", "emfile")
TARGETS = {"liveness": 1.0, "page": 5.0, "change": 0.5}


def make_flood(kind: str, server: ServerProcess, quick: bool) -> F.Flood:
    """The flood ``kind`` at full size (``quick``: a tenth of the counts, shorter)."""
    k = 10 if quick else 1
    host, port = "127.0.0.1", server.port
    if kind == "idle":
        return F.IdleConnections(host, port, count=2000 // k, duration=12)
    if kind == "slow":
        return F.SlowHeaders(host, port, count=200 // k, duration=12)
    if kind == "websocket":
        return F.UnfinishedWebsockets(host, port, count=200 // k, duration=12)
    if kind == "pages":
        return F.UnopenedPages(host, port, rate=50 / k, duration=10)
    if kind == "static":
        return F.StaticQueries(host, port, count=1000 // k, concurrency=4, duration=60)
    if kind == "emfile":
        return F.AcceptErrors(host, port, pid=server.proc.pid, count=500 // k, spare=40, duration=10)
    raise ValueError(kind)


def wait_quiet(servers, timeout: float = 60.0, busy: float = 25.0) -> float:
    """Wait (bounded) until the servers' processes together use under ``busy`` % of a core over
    a second; the seconds waited."""
    import psutil

    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        procs = []
        for s in servers:
            if s.alive():
                with contextlib.suppress(psutil.NoSuchProcess):
                    root = psutil.Process(s.proc.pid)
                    procs += [root, *root.children()]
        for p in procs:
            with contextlib.suppress(psutil.NoSuchProcess):
                p.cpu_percent(None)
        time.sleep(1.0)
        total = 0.0
        for p in procs:
            with contextlib.suppress(psutil.NoSuchProcess):
                total += p.cpu_percent(None)
        if total < busy:
            break
    return time.monotonic() - t0


def _commit(repo: Path) -> str:
    try:
        return subprocess.run(["git", "-C", str(repo), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=10).stdout.strip() or "?"
    except (OSError, subprocess.TimeoutExpired):
        return "?"


def _ms(x: float) -> str:
    return "-" if x != x else f"{1e3 * x:.0f} ms"


def _s(x: float) -> str:
    return "-" if x != x else f"{x:.2f} s"


def row(name: str, fig: F.FloodFigures) -> list[str]:
    """One table row of a flood's figures on the checkout ``name``."""
    after_fds = fig.fds("after") if fig.after else "-"
    after_rss = f"{fig.rss('after') / F.MIB:.0f}" if fig.after else "-"
    ok = (fig.alive and not fig.errors and fig.liveness_max <= TARGETS["liveness"]
          and fig.page_p95 <= TARGETS["page"] and fig.change_p95 <= TARGETS["change"]
          and bool(fig.after) and fig.fds("after") <= fig.fds("before") + 4)
    notes = "" if fig.alive else "server exited"
    if fig.errors:
        notes += ("; " if notes else "") + f"{len(fig.errors)} student errors"
    return [fig.kind, name, _ms(fig.liveness_max), f"{_s(fig.page_p95)} (n={len(fig.page_open)})",
            f"{_ms(fig.change_p95)} (n={len(fig.changes)})", f"{fig.fds('before')} -> {after_fds}",
            f"{fig.rss('before') / F.MIB:.0f} -> {after_rss}", "yes" if ok else "no", notes or "-"]


HEADER = ["flood", "checkout", "/liveness max", "page open p95", "change p95", "open files", "RSS MiB",
          "meets criteria", "notes"]


def table(rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repo", type=Path, default=None, help="another checkout to flood in the same run")
    p.add_argument("--only", default=",".join(KINDS),
                   help=f"floods to run, comma-separated ({', '.join(KINDS)})")
    p.add_argument("--quick", action="store_true", help="a tenth of the counts (a try, not figures)")
    p.add_argument("--write-results", action="store_true",
                   help=f"rewrite this benchmark's section of {RESULTS}")
    a = p.parse_args(argv)
    kinds = [k.strip() for k in a.only.split(",") if k.strip()]
    if any(k not in KINDS for k in kinds):
        p.error(f"--only: choose from {', '.join(KINDS)}")
    kinds = [k for k in KINDS if k in kinds]  # emfile last
    machine = speed_line()
    print(machine, flush=True)
    checkouts = [("this", None)] + ([("other", a.repo.resolve())] if a.repo else [])
    names = {"this": f"this ({_commit(ROOT)})"}
    if a.repo:
        names["other"] = f"{a.repo.resolve().name} ({_commit(a.repo)})"
    flags = ("--num-procs", "2", "--unused-session-lifetime", "3000", "--check-unused-sessions", "1000")
    servers = {key: ServerProcess(*flags, repo=repo, prepared=PREPARED, startup_timeout=240)
               for key, repo in checkouts}
    rows: list[list[str]] = []
    t_start = time.perf_counter()
    try:
        for s in servers.values():
            s.start()
        for i, kind in enumerate(kinds):
            order = list(servers) if i % 2 == 0 else list(reversed(servers))
            for key in order:
                s = servers[key]
                if not s.alive():
                    rows.append([kind, names[key], "-", "-", "-", "-", "-", "no", "server not running"])
                    print(f"{kind} on {names[key]}: the server is not running", flush=True)
                    continue
                F.wait_for_prepared_pages(s, PREPARED, timeout=60)
                wait_quiet(servers.values())
                fig = F.measure(s, make_flood(kind, s, a.quick), settle_s=30)
                rows.append(row(names[key], fig))
                print(f"{names[key]}: {fig.line()}", flush=True)
    finally:
        for s in servers.values():
            s.stop()
    wall = time.perf_counter() - t_start
    text = "\n".join([
        SECTION, "",
        f"{datetime.date.today().isoformat()}; {machine}; {wall:.0f} s in all. "
        f"`python benchmarks/flood.py{' --repo ' + names['other'].split(' ')[0] if a.repo else ''}"
        f"{' --quick' if a.quick else ''}`: each flood against a 2-process server of each checkout "
        "(the order alternating), from 127.0.0.2, while a student on 127.0.0.1 moves a slider and opens "
        "the page every 3 s (the module docstring gives the sizes). Criteria: /liveness <= 1 s, page "
        "open p95 <= 5 s, change p95 <= 500 ms, open files back to their level.", "",
        table(rows)])
    print("\n" + text)
    if a.write_results:
        from results import write_section  # benchmarks/results.py

        write_section(SECTION.removeprefix("## "), text.split("\n", 2)[2].splitlines(), RESULTS)
        print(f"\nwrote {RESULTS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
