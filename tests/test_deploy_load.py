"""A class on one server: 30 pages opened at the same instant, 30 students at once, and one
slow student among five.

Each student is a browser-equivalent Bokeh websocket client (:class:`support.client.BokehClient`,
driven by the load harness :mod:`benchmarks.load`): it fetches the page and its token, opens
the websocket, pulls the document, announces ``document_ready``, then changes a field of the
sidebar and waits for the server's patch of the plot data. Everything runs on 127.0.0.1; every
loop is bounded in count and time; the figures are printed (``-s``). The server runs its
default settings (one process per core) but 20 prepared pages per process.
"""

from __future__ import annotations

import asyncio
import random
import time

import pytest
from support.client import BokehClient, run
from support.server import ServerProcess

from benchmarks.load import (
    LivenessProbe,
    StudentLog,
    class_load,
    figures,
    move_sliders,
    open_burst,
    open_student,
    percentile,
)

pytestmark = pytest.mark.slow

SESSIONS, CHANGES = 30, 10
THINK = (0.5, 2.0)  # s between two slider releases of one student (brisker than a class: more load)
BURST = 30  # pages opened at the same instant
PAGE_LIMIT = 60.0  # s a page of the burst may take (a browser tab waits; the 5 s p95 target is
# benchmarks/page_cost.py's to assert, on a quiet machine, not this test's)


@pytest.fixture(scope="module")
def server():
    # The serve command's defaults but its prepared pages: 20 a worker cover the 30-page burst
    # (auto would keep up to 64, ~40 s more of the suite's CPU building pages nobody opens).
    with ServerProcess(prepared=20) as s:
        yield s


async def _students(url: str, n: int, changes: int, seed: int, log: StudentLog) -> None:
    # Brisk think time: the slow-student test has the machine to itself (the other test worker
    # waits), so its length is the test suite's, and more changes a second sharpen its p95 ratio.
    clients = [await open_student(url, log) for _ in range(n)]
    try:
        await asyncio.gather(*(move_sliders(c, random.Random(seed + i), changes, (0.15, 0.45), log)
                               for i, c in enumerate(clients)))
    finally:
        await asyncio.gather(*(c.close() for c in clients))


async def _slow_student(url: str, stop: asyncio.Event, log: StudentLog, runs: list[float]) -> None:
    """One session on a 1e6-step scenario (h = 1e-4 s, 100 s), re-run with a new seed over and over."""
    c = await open_student(url, log)
    try:
        await c.change_and_wait_data("h", 1e-4, timeout=60)  # 1,000,001 steps
        seed = 0
        while not stop.is_set() and len(runs) < 200:
            seed += 1
            runs.append(await c.change_and_wait_data("seed", seed, timeout=60))
        status = [t for t in c.texts_since(0) if "1,000,001 steps" in t]
        assert status, "the slow student's run is not the 1e6-step scenario"
    finally:
        await c.close()


# First in the module, on the server at rest: after the thirty-page and thirty-student tests the
# server still discards their closed sessions and builds pages again, which the loaded p95 would
# count as the slow student's.
@pytest.mark.alone  # a p95 ratio: the other test worker's load would be counted as the slow student's
def test_a_slow_student_does_not_slow_the_others(server):
    async def loaded():
        log, slow_log, runs = StudentLog(), StudentLog(), []
        stop = asyncio.Event()
        slow = asyncio.create_task(_slow_student(server.url, stop, slow_log, runs))
        while not runs and not slow.done():  # the big runs are going
            await asyncio.sleep(0.2)
        try:
            await _students(server.url, 5, 12, seed=200, log=log)
        finally:
            stop.set()
            await slow
        return log, slow_log, runs

    base = StudentLog()
    run(_students(server.url, 5, 12, seed=100, log=base), timeout=120)
    log, slow_log, runs = run(loaded(), timeout=240)
    p_base, p_load = percentile(base.latencies, 95), percentile(log.latencies, 95)
    print("\nslow student: one session re-running a 1,000,001-step scenario while 5 others change values")
    print(figures("  unloaded change-to-data (5 students)", base.latencies))
    print(figures("  loaded change-to-data (5 students)", log.latencies))
    print(figures("  the slow student's runs (1e6 steps)", runs))
    print(f"  p95 loaded / unloaded = {p_load / p_base:.2f} (limit 2)")
    errors = base.errors + log.errors + slow_log.errors
    assert not errors, errors
    assert len(runs) >= 3  # the slow student really kept the server busy
    assert p_load <= 2 * p_base
    assert server.alive()


def test_thirty_pages_at_the_same_instant(server):
    with LivenessProbe(server.url, interval=0.2) as probe:
        burst = run(open_burst(server.url, BURST, timeout=PAGE_LIMIT), timeout=PAGE_LIMIT + 60)
    live = probe.between(burst.t0, burst.t1)
    print(f"\nburst: {BURST} pages opened at the same instant, {burst.t1 - burst.t0:.1f} s wall")
    print(figures("  time-to-document (page, websocket, pull, document_ready)", burst.times))
    print(figures("  /liveness during the burst", live))
    print(f"  errors and time-outs: {len(burst.errors)}", *burst.errors[:5], sep="\n    ")
    assert not burst.errors
    assert len(burst.times) == BURST
    assert live, "/liveness was not asked during the burst"
    assert not probe.failures, probe.failures[:3]  # ... and it answered every time
    assert server.alive()


def test_a_change_before_document_ready_is_processed_gets_its_data(server):
    """A page's change gets its data as soon as the page has pulled the document.

    Panel processes a page's ``document_ready`` in its thread pool; until then it takes the
    session for unconnected and drops the patches of a run drawn meanwhile (a first change in a
    busy pool). A client that never says ``document_ready`` makes that window permanent, so
    without ``app.server.internals.connected_from_the_pull`` every one of these times out. Four
    pages: both workers of the default server.
    """
    async def one(k: int) -> float:
        async with BokehClient(server.url, timeout=60) as c:
            await c.pull(ready=False)
            return await c.change_and_wait_data("r1", 10 ** (-3.5 - 0.1 * k), timeout=20)

    async def pages():
        return await asyncio.gather(*(one(k) for k in range(4)))

    times = run(pages(), timeout=180)
    assert len(times) == 4 and all(t < 20 for t in times), times


def test_thirty_students_at_once(server):
    with LivenessProbe(server.url, interval=0.1) as probe:
        t0 = time.perf_counter()
        log = run(class_load(server.url, SESSIONS, CHANGES, THINK, seed=1), timeout=240)
        wall = time.perf_counter() - t0
    print(f"\nload: {SESSIONS} sessions x {CHANGES} changes, think {THINK[0]:g}-{THINK[1]:g} s, "
          f"{wall:.1f} s wall")
    live_load = probe.between(log.t_sliders)
    print(figures("  connect (page + websocket + pull)", log.connect))
    print(figures("  change-to-data", log.latencies))
    print(figures("  /liveness while the 30 move sliders", live_load))
    print(figures("  /liveness while the pages open", probe.between(0, log.t_sliders)))
    print(f"  errors: {len(log.errors)}", *log.errors[:5], sep="\n    ")
    assert not log.errors
    assert not probe.failures, probe.failures[:3]
    assert len(log.latencies) == SESSIONS * CHANGES  # every change was answered with data
    assert live_load, "/liveness was not answered while the 30 moved sliders"
    # The latency targets (change-to-data p95 <= 500 ms, /liveness p95 <= 200 ms) are the
    # benchmark's to judge (python benchmarks/deploy_load.py --check), not a timed unit test's.
    assert server.alive()
