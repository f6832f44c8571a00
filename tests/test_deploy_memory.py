"""A day of sessions leaks nothing: 40 sessions opened and closed on a 2-process server
(some change a value, some only load the page and never connect); then each worker's count of
sessions and of live Bokeh documents (``/inscore-metrics`` on the worker's private port, a
``gc`` count of ``bokeh.document.Document`` objects) and its resident memory come back to
within a bound *per session* of the start; at the end a ``docker stop`` (SIGTERM) ends the
router and both workers with exit code 0 within its grace period. Its time limits allow for a
loaded machine.

The bound is per session (see ``RSS_*``), so the test stays sharp however many sessions it
runs, while the two processes build the pages in parallel: a leaked session document (a few
MB) is many times the bound per session, and a leaked document is counted exactly (at most
``DOC_BOUND`` above the start, however many sessions).

Each worker keeps ``PREPARED`` pages built ahead (:mod:`app.server.pool`); every snapshot waits until
they are ready again, so the pool's documents are counted neither as leaks nor as savings, and
the sessions that took one must free it like any other.

The start is taken after a warm-up that also fills each worker's bounded covariance cache
(inscore keeps the 16 latest models' covariance sequences, a few MB each for the lab scenario):
memory that such a cache holds by design is not a leak.
"""

from __future__ import annotations

import asyncio
import json
import time

import pytest
from support.client import BokehClient, run
from support.server import ServerProcess, connection_holder, http_get, stop_as_docker_does, worker_processes

pytestmark = pytest.mark.slow

SESSIONS = 40
WAVE = 6  # sessions open at once (3 per worker)
LIFETIME_MS = 1500  # unused-session lifetime of this server (the default is 60 s)
MIB = 2**20
# Per worker (20 sessions each), start -> end: a one-off growth (allocator arenas, first-use
# caches, mostly over the first sessions) plus a bound per session served: 48 + 0.32 x 20 =
# 54 MiB. The second half (mid -> end, after the one-off growth) is the sharp check:
# 12 + 0.16 x 10 = 14 MiB, where a leaked document per session (a few MB) would add several
# times that; the fixed part allows for one more step of the allocator's arenas.
RSS_FIXED = 48 * MIB
RSS_PER_SESSION = 0.32 * MIB
RSS_FIXED_HALF = 12 * MIB
RSS_PER_SESSION_HALF = 0.16 * MIB
CACHE_MODELS = 20  # distinct r1 values per worker in the warm-up (the cache keeps 16)
DOC_BOUND = 2  # live documents above the start, per worker
PREPARED = 2  # pages built ahead per worker (app.server.pool): taken by the sessions, built again
QUIET_S = 1.0  # --prepare-after: the pages are built again after 1 s of quiet (the default is 5 s)


async def _session(url: str, k: int) -> None:
    if k % 20 == 19:  # a page load whose websocket never opens (a tab closed at once)
        status, _ = await asyncio.to_thread(http_get, url, None, 60)
        assert status == 200
        return
    async with BokehClient(url, timeout=60) as c:
        await c.pull()
        if k % 4 == 0:  # a quarter change a value and get their data
            await c.change_and_wait_data("r1", 10 ** (-4.0 + 0.01 * (k % 100)), timeout=30)
        c.check_no_traceback()


async def _sessions(url: str, n: int, start: int) -> None:
    for w in range(start, start + n, WAVE):
        await asyncio.gather(*(_session(url, k) for k in range(w, min(w + WAVE, start + n))))


async def _warm_up(server: ServerProcess, pids: set[int]) -> None:
    """A session on each worker moves r1 through ``CACHE_MODELS`` values (the workers'
    sessions at the same time)."""
    warmed: set[int] = set()

    async def one() -> None:
        async with BokehClient(server.url, timeout=60) as c:
            await c.pull()
            pid = connection_holder(server, c)
            if pid in warmed:
                return
            warmed.add(pid)
            for i in range(CACHE_MODELS):
                await c.change_and_wait_data("r1", 10 ** (-1.5 - 0.05 * i), timeout=30)

    for _ in range(4):  # pages are dealt to the workers in turn: one round is enough
        if warmed == pids:
            return
        await asyncio.gather(*(one() for _ in range(len(pids) - len(warmed))))
    assert warmed == pids, (warmed, pids)


def _metrics(workers, documents: bool = True) -> dict[int, dict]:
    """Each worker's ``/inscore-metrics``; ``documents=False``: the cheap snapshot, to poll (the
    full one's garbage collection holds the worker's loop and its page builder)."""
    out = {}
    for pid, port in workers:
        query = "" if documents else "?documents=0"
        status, body = http_get(f"http://127.0.0.1:{port}/inscore-metrics{query}")
        assert status == 200, status
        out[pid] = json.loads(body)
    return out


def _settle(workers, timeout: float = 300.0) -> dict[int, dict]:
    """Wait (bounded) until every worker has discarded every session and has its prepared
    pages ready again (so every snapshot holds the same number); their metrics then."""
    deadline = time.monotonic() + timeout
    m = _metrics(workers, documents=False)
    while any(x["sessions"] > 0 or x["prepared"]["ready"] < PREPARED for x in m.values()) \
            and time.monotonic() < deadline:
        time.sleep(0.5)
        m = _metrics(workers, documents=False)
    assert all(x["prepared"]["ready"] == PREPARED for x in m.values()), m
    time.sleep(1.0)  # one more cleanup pass
    return _metrics(workers)


def test_forty_sessions_leave_nothing_behind():
    with ServerProcess("--num-procs", "2", "--unused-session-lifetime", str(LIFETIME_MS),
                       "--check-unused-sessions", "500", "--prepared-pages", str(PREPARED),
                       "--prepare-after", str(QUIET_S)) as s:
        workers = worker_processes(s)
        pids = {pid for pid, _ in workers}
        assert len(pids) == 2
        assert all(m["prepared"]["quiet_s"] == QUIET_S for m in _metrics(workers, documents=False).values())
        run(_warm_up(s, pids), timeout=600)
        start = _settle(workers)
        t0 = time.perf_counter()
        half = SESSIONS // 2
        run(_sessions(s.url, half, start=0), timeout=900)
        mid = _settle(workers)
        run(_sessions(s.url, SESSIONS - half, start=half), timeout=900)
        wall = time.perf_counter() - t0
        end = _settle(workers)
        print(f"\nmemory: {SESSIONS} sessions opened and closed in {wall:.0f} s, {WAVE} at a time, "
              f"on {len(pids)} processes")
        per = SESSIONS / len(pids)  # pages are dealt out in turn
        for pid in sorted(pids):
            a, b, c = start[pid], mid[pid], end[pid]
            grow, half_grow = c["rss_bytes"] - a["rss_bytes"], c["rss_bytes"] - b["rss_bytes"]
            bound = RSS_FIXED + RSS_PER_SESSION * per
            half_bound = RSS_FIXED_HALF + RSS_PER_SESSION_HALF * per / 2
            print(f"  worker {pid}: documents {a['documents']} -> {b['documents']} -> {c['documents']}; "
                  f"rss {a['rss_bytes'] / MIB:.0f} -> {b['rss_bytes'] / MIB:.0f} -> "
                  f"{c['rss_bytes'] / MIB:.0f} MiB: {grow / MIB:+.1f} (bound {bound / MIB:.0f}), "
                  f"second half {half_grow / MIB:+.1f} (bound {half_bound / MIB:.0f})")
            assert c["sessions"] == 0
            assert b["documents"] <= a["documents"] + DOC_BOUND
            assert c["documents"] <= a["documents"] + DOC_BOUND
            assert grow <= bound
            assert half_grow <= half_bound
        taken = sum(end[pid]["prepared"]["taken"] - start[pid]["prepared"]["taken"] for pid in pids)
        print(f"  prepared pages taken by the {SESSIONS} sessions: {taken}")
        assert taken > 0  # the pool's documents were served and freed like the others
        assert s.alive()
        # The end of the day: docker stop. The router and both workers (each with its page
        # builder) exit 0 within the grace period, and what they printed is kept.
        assert stop_as_docker_does(s) == 0, s.log()[-2000:]
        assert "inscore dashboard: open http://" in s.log()
