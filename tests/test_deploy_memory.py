"""A day of sessions leaks nothing: 200 sessions opened and closed (some move a slider, some
only load the page and never connect), then the server's count of sessions and of live Bokeh
documents (``/inscore-metrics``, a ``gc`` count of ``bokeh.document.Document`` objects) and
its resident memory come back to within a small bound of the start. About 4 minutes.

The start is taken after a warm-up that also fills the engine's bounded covariance cache
(inscore/kalman.py keeps the 16 latest models' covariance sequences, ~2 MB each for the lab
scenario): memory that such a cache holds by design is not a leak. A leaked session
document is ~2 MB, so 200 of them would be ~400 MB, far above the bound.
"""

from __future__ import annotations

import asyncio
import time

import pytest
from deploy_helpers import BokehClient, ServerProcess, http_get, run

pytestmark = pytest.mark.slow

SESSIONS = 200
WAVE = 5  # sessions open at once
LIFETIME_MS = 1500  # unused-session lifetime of this server (the default is 60 s)
RSS_BOUND = 64 * 2**20  # bytes of resident memory the 200 sessions may leave behind (start -> end)
RSS_HALF_BOUND = 32 * 2**20  # ... and the second 100 of them (mid -> end): no growth per session
WARMUP = 20  # sessions, each with its own slider value (>= 16 models: the engine cache is full)
DOC_BOUND = 2  # live documents above the start


async def _session(url: str, k: int, change: bool | None = None) -> None:
    if change is None and k % 20 == 19:  # a page load whose websocket never opens (a tab closed at once)
        status, _ = await asyncio.to_thread(http_get, url)
        assert status == 200
        return
    async with BokehClient(url) as c:
        await c.pull()
        if change or (change is None and k % 4 == 0):  # a quarter move a slider and get their data
            await c.change_and_wait_data("r1 (m^2 s)", -4.0 + 0.01 * (k % 100), timeout=30)
        c.check_no_traceback()


async def _sessions(url: str, n: int, start: int = 0, change: bool | None = None) -> None:
    for w in range(start, start + n, WAVE):
        await asyncio.gather(*(_session(url, k, change) for k in range(w, min(w + WAVE, start + n))))


def _settle(server: ServerProcess, timeout: float = 60.0) -> dict:
    """Wait (bounded) until the server has discarded every session; its metrics then."""
    deadline = time.monotonic() + timeout
    m = server.read_metrics()
    while m["sessions"] > 0 and time.monotonic() < deadline:
        time.sleep(0.5)
        m = server.read_metrics()
    time.sleep(1.0)  # one more cleanup pass
    return server.read_metrics()


def test_two_hundred_sessions_leave_nothing_behind():
    with ServerProcess("--unused-session-lifetime", str(LIFETIME_MS), "--check-unused-sessions", "500") as s:
        run(_sessions(s.url, WARMUP, change=True), timeout=180)  # warm up: caches, first allocations
        start = _settle(s)
        t0 = time.perf_counter()
        half = SESSIONS // 2
        run(_sessions(s.url, half, start=WARMUP), timeout=300)
        mid = _settle(s)
        run(_sessions(s.url, SESSIONS - half, start=WARMUP + half), timeout=300)
        wall = time.perf_counter() - t0
        during = s.read_metrics()
        end = _settle(s)
        print(f"\nmemory: {SESSIONS} sessions opened and closed in {wall:.0f} s, {WAVE} at a time")
        for name, m in (("start", start), (f"after {half}", mid), ("right after", during), ("settled", end)):
            print(f"  {name:>11}: sessions={m['sessions']} documents={m['documents']} "
                  f"rss={m['rss_bytes'] / 2**20:.0f} MiB")
        mib = 2**20
        grow, half_grow = end["rss_bytes"] - start["rss_bytes"], end["rss_bytes"] - mid["rss_bytes"]
        print(f"  rss growth {grow / mib:+.1f} MiB (bound {RSS_BOUND / mib:.0f}), second half "
              f"{half_grow / mib:+.1f} MiB (bound {RSS_HALF_BOUND / mib:.0f}), documents "
              f"{end['documents'] - start['documents']:+d} (bound {DOC_BOUND})")
        assert s.alive()
        assert end["sessions"] == 0
        assert end["documents"] <= start["documents"] + DOC_BOUND
        assert mid["documents"] <= start["documents"] + DOC_BOUND
        assert end["rss_bytes"] <= start["rss_bytes"] + RSS_BOUND
        assert end["rss_bytes"] <= mid["rss_bytes"] + RSS_HALF_BOUND
