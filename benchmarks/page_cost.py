"""What a new page costs the server, and a class opening the link at the same instant.

    .venv/bin/python benchmarks/page_cost.py                       # this checkout
    .venv/bin/python benchmarks/page_cost.py --both                # pages built in the request, then prepared
    git worktree add --detach /tmp/before REV                      # an older commit
    .venv/bin/python benchmarks/page_cost.py --repo /tmp/before --repo .   # before and after

For each checkout (``--repo DIR``, served as ``python -m app`` with DIR first on
``PYTHONPATH``; default: this one) it starts the serve command on a free loopback port with
its default settings plus ``ARGS`` (``--args``), then:

1. opens a few warm-up pages (imports, caches), waits until every process has its prepared
   pages ready (:mod:`app.server.pool`; a server started before the class), then opens ``--open``
   sessions that keep moving a slider (random think time 0.3-0.8 s) for the whole burst, and
   waits for the prepared pages again;
2. releases ``--pages`` Bokeh-protocol clients at the same instant (GET the page, websocket,
   pull the document, ``document_ready``; 30 s time-out each, as a browser tab);
3. prints the server's CPU per new page (psutil: the server process and its workers), the
   burst's time-to-document p50/p95/max, errors and time-outs, ``/liveness`` latency during
   the burst and the open sessions' change-to-data of the changes under way during it;
4. prints the bytes of a first visit (the page and every JS/CSS file it and its document
   name) with and without ``Accept-Encoding: gzip``.

The target (a 2-core server): p95 <= 5 s with 0 errors, ``/liveness`` <= 1 s,
open sessions' change-to-data p95 <= 500 ms. ``--check`` makes the exit code 1 when the last
checkout misses it. Every wait is bounded; each server is stopped by PID.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import random
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # support (tests/support)
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks.load

from machine import speed_line
from support.client import BokehClient, run
from support.server import ServerProcess, http_get, worker_processes

from benchmarks.load import (
    LivenessProbe,
    StudentLog,
    figures,
    first_visit_bytes,
    move_sliders,
    open_burst,
    open_student,
    percentile,
    server_cpu_seconds,
)

TARGET_P95_S, TARGET_LIVENESS_S, TARGET_CHANGE_S = 5.0, 1.0, 0.5


def _prepared(server: ServerProcess) -> list[dict]:
    """Each server process's prepared pages (``app.server.pool.stats``; none for an older checkout).
    The cheap snapshot: the full one's garbage collection would stall the server's event loop,
    which the open sessions' changes would measure as theirs (an older checkout ignores the
    query and answers the full one)."""
    ports = [port for _, port in worker_processes(server)] or [server.port]
    out = []
    for port in ports:
        status, body = http_get(f"http://127.0.0.1:{port}/inscore-metrics?documents=0")
        if status == 200 and "prepared" in (m := json.loads(body)):
            out.append(m["prepared"])
    return out


async def _at_rest(server: ServerProcess, limit: float = 300.0) -> float:
    """Wait (bounded) until every process has its prepared pages ready, as a server started
    before the class has; returns the seconds waited."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < limit:
        stats = await asyncio.to_thread(_prepared, server)
        if all(p["ready"] >= p["size"] for p in stats):
            break
        await asyncio.sleep(0.5)
    return time.perf_counter() - t0


async def _measure(server: ServerProcess, pages: int, n_open: int, timeout: float) -> dict:
    url, pid = server.url, server.proc.pid
    for _ in range(2):  # warm-up: the first pages pay for imports and caches
        async with BokehClient(url, timeout=60) as c:
            await c.pull()
    await _at_rest(server)
    cpu0 = server_cpu_seconds(pid)
    for _ in range(3):  # one page at a time: what a page costs the server when alone
        async with BokehClient(url, timeout=60) as c:
            await c.pull()
    cpu_alone = (server_cpu_seconds(pid) - cpu0) / 3
    open_log = StudentLog()
    opened = [await open_student(url, open_log) for _ in range(n_open)]
    stop = asyncio.Event()

    async def keep_moving(c: BokehClient, rng: random.Random) -> None:
        while not stop.is_set():
            await move_sliders(c, rng, 1, (0.3, 0.8), open_log, timeout=timeout)

    await _at_rest(server)  # the teacher started the server before the class came in
    movers = [asyncio.create_task(keep_moving(c, random.Random(7 + i))) for i, c in enumerate(opened)]
    await asyncio.sleep(1.0)
    pool0 = await asyncio.to_thread(_prepared, server)
    cpu0 = server_cpu_seconds(pid)
    with LivenessProbe(url, interval=0.1, max_s=120) as probe:
        burst = await open_burst(url, pages, timeout)
    cpu1 = server_cpu_seconds(pid)
    pool1 = await asyncio.to_thread(_prepared, server)
    stop.set()
    await asyncio.gather(*movers)
    async with BokehClient(url, timeout=60) as c:
        doc = json.dumps(await c.pull())
    await asyncio.gather(*(c.close() for c in opened))
    plain, _ = await asyncio.to_thread(first_visit_bytes, url, False, doc)
    gz, sizes = await asyncio.to_thread(first_visit_bytes, url, True, doc)
    return {"cpu_per_page": (cpu1 - cpu0) / pages, "cpu_alone": cpu_alone, "burst": burst,
            "liveness": probe.between(burst.t0, burst.t1), "liveness_failures": probe.failures,
            "change": [lat for t, lat in zip(open_log.started, open_log.latencies, strict=True)
                       if t < burst.t1 and t + lat > burst.t0],  # the changes under way during it
            "open_errors": open_log.errors,
            "bytes_plain": plain, "bytes_gzip": gz, "files": len(sizes), "doc_bytes": len(doc),
            "prepared": {k: sum(p.get(k, 0) for p in pool1) - sum(p.get(k, 0) for p in pool0)
                         for k in ("taken", "missed", "json_reused")}
            if pool0 and pool1 and sum(p["size"] for p in pool1) else None}


def _report(name: str, r: dict, pages: int) -> list[str]:
    b = r["burst"]
    return [
        f"== {name}",
        f"server CPU per new page: {1e3 * r['cpu_alone']:.0f} ms opened alone; "
        f"{1e3 * r['cpu_per_page']:.0f} ms in the burst (its total / {pages}, until the last page "
        f"is in or has timed out)",
        figures(f"burst of {pages}: time-to-document", b.times)
        + (f" ({r['prepared']['taken']} prepared pages taken, {r['prepared']['json_reused']} of them "
           f"with their JSON taken ahead; {r['prepared']['missed']} built in the request)"
           if r.get("prepared") else ""),
        f"errors / time-outs: {len(b.errors)}" + "".join(f"\n    {e}" for e in b.errors[:5]),
        figures("/liveness during the burst", r["liveness"])
        + (f" ({len(r['liveness_failures'])} failed)" if r["liveness_failures"] else ""),
        figures("open sessions' change-to-data during the burst", r["change"])
        + (f" ({len(r['open_errors'])} errors)" if r["open_errors"] else ""),
        f"first visit ({r['files']} files): {r['bytes_plain'] / 1e6:.2f} MB plain, "
        f"{r['bytes_gzip'] / 1e6:.2f} MB with gzip; document JSON {r['doc_bytes'] / 1e3:.0f} kB",
    ]


def meets_target(r: dict, pages: int) -> bool:
    """Issue 8's target for a burst result ``r`` (see the module docstring)."""
    b = r["burst"]
    return (not b.errors and len(b.times) == pages and percentile(b.times, 95) <= TARGET_P95_S
            and bool(r["liveness"]) and max(r["liveness"]) <= TARGET_LIVENESS_S
            and (not r["change"] or percentile(r["change"], 95) <= TARGET_CHANGE_S))


def main(argv: list[str] | None = None) -> int:
    """Measure each checkout and print its figures (before/after side by side)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repo", action="append", default=None, metavar="DIR",
                   help="a checkout to serve (repeat for before/after; default: this one)")
    p.add_argument("--pages", type=int, default=30, help="pages opened at the same instant (default 30)")
    p.add_argument("--open", type=int, default=3, help="sessions already open, moving sliders (default 3)")
    p.add_argument("--timeout", type=float, default=30.0, help="a page's time limit, s (default 30)")
    p.add_argument("--args", default="", help="extra flags for the serve command of every checkout")
    p.add_argument("--both", action="store_true",
                   help="serve each checkout twice: pages built in their request (--prepared-pages 0), "
                        "then with its default prepared pages (before/after of app.server.pool)")
    p.add_argument("--check", action="store_true", help="exit 1 if the last checkout misses the target")
    a = p.parse_args(argv)
    if not (1 <= a.pages <= 200 and 0 <= a.open <= 20 and 1 <= a.timeout <= 300):
        p.error("pages 1..200, open 0..20, timeout 1..300")
    runs = [(repo, extra) for repo in (a.repo or [None])
            for extra in ((["--prepared-pages", "0"], []) if a.both else ([],))]
    print(speed_line(), flush=True)  # (machine.py: compare figures of the same hour)
    lines: list[str] = []
    last = None
    for repo, extra in runs:
        name = (str(Path(repo).resolve()) if repo else "this checkout") + "".join(f" {x}" for x in extra)
        with ServerProcess(*a.args.split(), *extra, repo=repo, startup_timeout=240, prepared=None) as s:
            t0 = time.perf_counter()
            last = run(_measure(s, a.pages, a.open, a.timeout), timeout=1200)
            log = s.log()
        workers = log.count("inscore dashboard: worker")
        block = _report(f"{name} ({workers or 1} server process{'es' if workers > 1 else ''}; "
                        f"{time.perf_counter() - t0:.0f} s)", last, a.pages)
        print("\n".join(block), flush=True)
        lines += block
    if len(runs) > 1:
        print("\n" + "\n".join(lines))
    if a.check and last is not None and not meets_target(last, a.pages):
        print("target missed: p95 <= 5 s, 0 errors, /liveness <= 1 s, change-to-data p95 <= 500 ms")
        return 1
    return 0


if __name__ == "__main__":
    from results import main_writing_results  # benchmarks/results.py: --write-results

    sys.exit(main_writing_results(main, 'Page cost under a burst of students (benchmarks/page_cost.py)'))
