"""A class asking for the largest run at once does not bring the server down: 30 sessions on a
2-process server with ``--memory-budget 1.5G`` each ask for the dashboard's largest run (2e6
steps, ~1.3 GB of budget) at the same moment. What fits is run; every other session is refused
before its run starts, with one sentence naming the steps, the memory needed and what is free,
read from the page's alert through the protocol client. No worker dies (the pids do not change),
each worker's peak resident memory stays under its budget plus :data:`ALLOWANCE` for the
interpreter, Panel and the sessions' pages, and every session then goes on: a small change draws.
About a minute on a quiet 2-core machine.
"""

from __future__ import annotations

import asyncio
import math
import re
import time

import pytest
from support.client import BokehClient, run
from support.flood import wait_for_prepared_pages
from support.server import ServerProcess, worker_processes

from app.page.results import DASHBOARD_MAX_STEPS

pytestmark = pytest.mark.slow

SESSIONS = 30
BUDGET = "1.5G"
BUDGET_BYTES = 3 * 2**29
#: Resident memory a worker may have beyond its budget: the interpreter, numpy/numba, Panel and
#: Bokeh, the prepared pages' and the sessions' documents (the headroom the default budget
#: leaves, app.server.serve.MEMORY_HEADROOM).
ALLOWANCE = 512 * 2**20
PREPARED = 8  # pages prepared ahead per worker: the class's pages open from them
#: The largest run: duration / h + 1 = DASHBOARD_MAX_STEPS steps (h = 0.0005 s).
BIG = {"h": 0.0005, "duration": (DASHBOARD_MAX_STEPS - 1) * 0.0005}
SMALL = {"h": 0.01, "duration": 90.0}  # (not the lab's 100 s: the page shows that run already)
REFUSAL = re.compile(r"= ([\d,]+) steps needs ~[\d.,]+ [MG]B; this server has ~[\d.,]+ [MG]B free for runs "
                     r"now: shorten duration or raise h\.")


def _peak_rss(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    raise AssertionError(f"no VmHWM for {pid}")


async def _ask(c: BokehClient, values: dict, timeout: float) -> tuple[str, str]:
    """Send ``values`` as one change of the sidebar; ``("drawn", "")`` once data of it arrive,
    ``("refused", sentence)`` once an alert names the run's memory."""
    n = len(c.messages)
    await c.patch(c.sidebar().id, values)

    def outcome(msg):
        return c.is_data_patch(msg) or any(REFUSAL.search(t) for t in c.texts_since(c.messages.index(msg)))

    msg = await c.wait_for(outcome, since=n, timeout=timeout)
    for t in c.texts_since(c.messages.index(msg)):
        m = REFUSAL.search(t)
        if m:
            return "refused", t
    return "drawn", ""


async def _class(url: str) -> tuple[list[str], list[str], list[str]]:
    sem = asyncio.Semaphore(6)

    async def connect() -> BokehClient:
        async with sem:
            c = BokehClient(url, timeout=60)
            await c.connect()
            await c.pull()
            return c

    t0 = time.perf_counter()
    clients = await asyncio.gather(*(connect() for _ in range(SESSIONS)))
    print(f"\n  {SESSIONS} pages open in {time.perf_counter() - t0:.1f} s")
    try:
        t0 = time.perf_counter()
        big = await asyncio.gather(*(_ask(c, BIG, 90) for c in clients))  # all at once
        print(f"  the largest runs answered in {time.perf_counter() - t0:.1f} s")
        kinds = [k for k, _ in big]
        sentences = [s for k, s in big if k == "refused"]
        # then each goes on with a small run: those holding a big one first (it frees theirs)
        order = [c for c, (k, _) in zip(clients, big, strict=True) if k == "drawn"]
        small = [k for k, _ in await asyncio.gather(*(_ask(c, SMALL, 60) for c in order))]
        rest = [c for c in clients if c not in order]
        small += [k for k, _ in await asyncio.gather(*(_ask(c, SMALL, 60) for c in rest))]
        for c in clients:
            c.check_no_traceback()
        return kinds, sentences, small
    finally:
        await asyncio.gather(*(c.close() for c in clients))


def test_thirty_largest_runs_at_once_stay_in_the_budget():
    with ServerProcess("--num-procs", "2", "--memory-budget", BUDGET, "--prepare-after", "1",
                       prepared=PREPARED) as s:
        workers = [pid for pid, _ in worker_processes(s)]
        assert len(workers) == 2
        wait_for_prepared_pages(s, PREPARED, timeout=120)
        kinds, sentences, small = run(_class(s.url), timeout=300)
        peaks = {pid: _peak_rss(pid) for pid in workers}
        print(f"\nbudget: {SESSIONS} sessions asked for {DASHBOARD_MAX_STEPS:,} steps at once: "
              f"{kinds.count('drawn')} run, {kinds.count('refused')} refused; then small runs: {small}")
        print("  e.g.:", sentences[0] if sentences else "(none refused)")
        for pid, peak in peaks.items():
            print(f"  worker {pid}: peak RSS {peak / 2**30:.2f} GiB (budget {BUDGET_BYTES / 2**30:.2f} GiB "
                  f"+ allowance {ALLOWANCE / 2**30:.2f} GiB)")
        assert [pid for pid, _ in worker_processes(s)] == workers, "a worker was started again"
        assert s.alive()
        assert "exited with" not in s.log()
        assert kinds.count("refused") >= SESSIONS - 2 * math.floor(BUDGET_BYTES / 1.28e9)
        assert len(sentences) == kinds.count("refused") and all(
            f"{DASHBOARD_MAX_STEPS:,} steps needs" in t for t in sentences), sentences[:2]
        assert small == ["drawn"] * SESSIONS, small
        for pid, peak in peaks.items():
            assert peak <= BUDGET_BYTES + ALLOWANCE, (pid, peak)
