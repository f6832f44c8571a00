"""How many students a core serves: a class opens the link at the same instant, then moves sliders.

    .venv/bin/python benchmarks/class_size.py                   # the default rows (below)
    .venv/bin/python benchmarks/class_size.py --rows 1:30 2:60 2:100:20
    .venv/bin/python benchmarks/class_size.py --write-results   # and rewrite its RESULTS.md section

A row is ``CORES:STUDENTS[:PREPARED]``. For each CORES and PREPARED one server is started with
the serve command's defaults but its CPU affinity (CORES cores, which its children inherit: one
worker per core) and ``--prepared-pages PREPARED`` (default: the server's own, ``auto``: from
the memory budget); for each row of it, once the server is at rest (every prepared page ready,
as for a server started before the class):

1. STUDENTS Bokeh-protocol clients are released at the same instant: each GETs the page, opens
   the websocket, pulls the document and says ``document_ready`` (30 s limit, as a browser tab);
   the time to document is measured from the release;
2. the students then each make ``--changes`` slider releases with a random think time of
   1-4 s, every one waiting for its plot data: change-to-data.

It prints, per row, the open p50/p95/max, the change-to-data p50/p95, the errors, the prepared
pages taken and the pages built in their request, each process's resident memory before the
row (which holds the previous rows' closed sessions until the server discards them; from the
first rows of two servers of one core count with different prepared pages, the memory of one
prepared page), and whether the row meets the class target:
open p95 <= 5 s, change p95 <= 500 ms, 0 errors. The clients run in this process: with one
core for the server, this process runs on another core; with every core for the server it
shares them (the figures are then the pessimistic ones). Every wait is bounded; each server is
stopped by its PID.
"""

from __future__ import annotations

import argparse
import asyncio
import datetime
import json
import os
import random
import re
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # support (tests/support)
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks.load

from machine import speed_line
from support.client import BokehClient, run
from support.server import ServerProcess, http_get, worker_processes

from benchmarks.load import StudentLog, move_sliders, percentile

RESULTS = Path(__file__).resolve().parent / "RESULTS.md"
SECTION = "## Class size per core (benchmarks/class_size.py)"
TARGET_OPEN_S, TARGET_CHANGE_S = 5.0, 0.5
DEFAULT_ROWS = ("1:30", "1:50", "2:30", "2:60", "2:100", "2:100:20")


def _pools(server: ServerProcess) -> list[dict]:
    """Each server process's prepared pages, with its resident memory as ``rss`` (the cheap metrics
    snapshot, which does not stall it)."""
    ports = [port for _, port in worker_processes(server)] or [server.port]
    out = []
    for port in ports:
        try:
            status, body = http_get(f"http://127.0.0.1:{port}/inscore-metrics?documents=0", timeout=30)
        except OSError:  # a worker busy building (a loaded machine): not at rest yet
            return []
        if status == 200:
            m = json.loads(body)
            out.append({**m["prepared"], "rss": m["rss_bytes"]})
    return out


async def _at_rest(server: ServerProcess, limit: float = 300.0) -> None:
    """Wait (bounded) until every process has its prepared pages ready and no session is open."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < limit:
        pools = await asyncio.to_thread(_pools, server)
        if pools and all(p["ready"] >= p["size"] for p in pools):
            return
        await asyncio.sleep(0.5)


async def _class(server: ServerProcess, n: int, changes: int, seed: int, timeout: float = 30.0) -> dict:
    await _at_rest(server)
    pool0 = await asyncio.to_thread(_pools, server)
    gate = asyncio.Event()
    opened: list[float] = []
    errors: list[str] = []
    t_release = 0.0

    async def one(i: int) -> BokehClient | None:
        c = BokehClient(server.url, timeout=timeout)
        await gate.wait()
        try:
            await asyncio.wait_for(c.connect(), timeout)
            await asyncio.wait_for(c.pull(), max(0.1, timeout - (time.perf_counter() - t_release)))
            opened.append(time.perf_counter() - t_release)
            return c
        except Exception as e:  # counted: the class must have none
            errors.append(f"open {i}: {e!r}"[:200])
            await c.close()
            return None

    tasks = [asyncio.create_task(one(i)) for i in range(n)]
    await asyncio.sleep(0.05)  # every client waits at the gate
    t_release = time.perf_counter()
    gate.set()
    clients = [c for c in await asyncio.gather(*tasks) if c is not None]
    pool1 = await asyncio.to_thread(_pools, server)
    log = StudentLog()
    try:
        await asyncio.gather(*(move_sliders(c, random.Random(seed * 1000 + i), changes, (1.0, 4.0), log,
                                            timeout=timeout) for i, c in enumerate(clients)))
    finally:
        await asyncio.gather(*(c.close() for c in clients))
    errors += log.errors

    def total(pools, key):
        return sum(p.get(key, 0) for p in pools)

    return {"opened": opened, "changes": log.latencies, "errors": errors,
            "taken": total(pool1, "taken") - total(pool0, "taken"),
            "missed": total(pool1, "missed") - total(pool0, "missed"),
            "processes": max(1, len(pool0)), "size": max(p["size"] for p in pool0) if pool0 else 0,
            "rss": [p["rss"] for p in pool0]}


def _row(cores: int, n: int, r: dict) -> tuple[list[str], bool]:
    o, ch = r["opened"], r["changes"]
    ok = (not r["errors"] and len(o) == n and percentile(o, 95) <= TARGET_OPEN_S
          and bool(ch) and percentile(ch, 95) <= TARGET_CHANGE_S)

    def s(xs, q):
        return f"{percentile(xs, q):.2f}" if xs else "-"

    def ms(xs, q):
        return f"{1e3 * percentile(xs, q):.0f}" if xs else "-"

    rss = " / ".join(f"{x / 2**20:.0f}" for x in r["rss"]) or "-"
    return [str(cores), str(r["processes"]), str(r["size"]), rss, str(n), f"{r['taken']} / {r['missed']}",
            f"{s(o, 50)} / {s(o, 95)} / {max(o):.2f}" if o else "-",
            f"{ms(ch, 50)} / {ms(ch, 95)} (n={len(ch)})", str(len(r["errors"])), "yes" if ok else "no"], ok


HEADER = ["cores", "processes", "prepared pages per process", "RSS before the row per process (MiB)",
          "students at once", "prepared taken / built in request",
          "open p50 / p95 / max (s)", "change-to-data p50 / p95 (ms)", "errors", "meets target"]


def write_results(text: str) -> None:
    """Replace this benchmark's section of :data:`RESULTS` (from its heading to the next ``## ``
    heading) with ``text``; keep the other sections."""
    old = RESULTS.read_text() if RESULTS.exists() else "# Benchmark results\n\nOne section per benchmark.\n"
    pattern = re.compile(rf"^{re.escape(SECTION)}\n.*?(?=^## |\Z)", re.S | re.M)
    block = text.rstrip() + "\n\n"
    new = pattern.sub(lambda _m: block, old) if pattern.search(old) else old.rstrip() + "\n\n" + block
    RESULTS.write_text(new.rstrip() + "\n")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rows", nargs="+", default=list(DEFAULT_ROWS), metavar="CORES:STUDENTS[:PREPARED]",
                   help=f"the rows (default {' '.join(DEFAULT_ROWS)})")
    p.add_argument("--changes", type=int, default=5, help="slider releases per student (default 5)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--write-results", action="store_true",
                   help=f"rewrite this benchmark's section of {RESULTS}")
    a = p.parse_args(argv)
    servers: dict[tuple[int, int | None], list[int]] = {}  # (cores, prepared) -> class sizes
    all_cores = sorted(os.sched_getaffinity(0))
    for item in a.rows:
        try:
            parts = [int(x) for x in item.split(":")]
            if len(parts) not in (2, 3):
                raise ValueError
        except ValueError:
            p.error(f"--rows: {item!r} is not CORES:STUDENTS[:PREPARED]")
        c, n, prepared = parts[0], parts[1], (parts[2] if len(parts) == 3 else None)
        if not (1 <= c <= len(all_cores) and 1 <= n <= 200 and (prepared is None or 0 <= prepared <= 200)):
            p.error(f"--rows: {item!r}: cores 1..{len(all_cores)}, students 1..200, prepared 0..200")
        servers.setdefault((c, prepared), []).append(n)
    if not 1 <= a.changes <= 50:
        p.error("--changes 1..50")
    machine = speed_line()
    print(machine, flush=True)
    rows, t0 = [], time.perf_counter()
    at_rest: dict[int, dict[int, float]] = {}  # cores -> prepared pages -> mean RSS at rest
    for (cores, prepared), sizes in servers.items():
        server_cpus = set(all_cores[:cores])
        os.sched_setaffinity(0, server_cpus)  # inherited by the server and its workers
        flags = [] if prepared is None else ["--prepared-pages", str(prepared)]
        s = ServerProcess(*flags, startup_timeout=240, prepared=None)  # the serve command's defaults
        try:
            s.start()
            rest = set(all_cores) - server_cpus
            os.sched_setaffinity(0, rest or set(all_cores))  # the clients on the other cores, if any
            for n in sizes:
                r = run(_class(s, n, a.changes, a.seed), timeout=900)
                cells, _ = _row(cores, n, r)
                if r["rss"]:
                    at_rest.setdefault(cores, {}).setdefault(r["size"], sum(r["rss"]) / len(r["rss"]))
                rows.append(cells)
                print(" | ".join(f"{h}: {c}" for h, c in zip(HEADER, cells, strict=True)), flush=True)
                for e in r["errors"][:3]:
                    print("   ", e, flush=True)
        finally:
            s.stop()
            os.sched_setaffinity(0, set(all_cores))
    wall = time.perf_counter() - t0
    table = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    table += ["| " + " | ".join(r) + " |" for r in rows]
    page = []
    for cores, by_size in at_rest.items():
        if len(by_size) >= 2:
            (n0, m0), (n1, m1) = min(by_size.items()), max(by_size.items())
            page.append(f"a prepared page holds {(m1 - m0) / (n1 - n0) / 2**20:.1f} MiB ({cores} cores: "
                        f"RSS at rest {m0 / 2**20:.0f} MiB with {n0}, {m1 / 2**20:.0f} MiB with {n1} "
                        "per process)")
    text = "\n".join([
        SECTION, "",
        f"{datetime.date.today().isoformat()}; {machine}; {wall:.0f} s in all. "
        f"`python benchmarks/class_size.py --rows {' '.join(a.rows)} --changes {a.changes}`: a server "
        "with the serve command's defaults given that many cores (one worker each) and that many prepared "
        "pages per worker (default: auto, from the memory budget), at rest before each row; the students "
        "open the page at the same "
        f"instant (30 s limit), then make {a.changes} slider releases each, 1-4 s apart. Target: open p95 "
        f"<= {TARGET_OPEN_S:g} s, change-to-data p95 <= {1e3 * TARGET_CHANGE_S:.0f} ms, 0 errors. The "
        "clients share the machine: with 1 core for the server they run on the other one, with 2 on the "
        "same ones." + (" Memory: " + "; ".join(page) + "." if page else ""), "",
        *table])
    print("\n" + text)
    if a.write_results:
        write_results(text)
        print(f"\nwrote {RESULTS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
