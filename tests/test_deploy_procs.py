"""Several server processes (``--num-procs 2``) on 127.0.0.1: sessions work on both.

Each session is opened as a browser opens it (page, websocket, pull, ``document_ready``),
then driven (a control's change and its data patch). The test finds, with psutil, which worker
process holds each websocket, and asks each worker (on its private loopback port) how many
sessions it has: sessions land on both workers, every one computes its data, and the
websocket always reaches the process that built the page (one session per page, not two).
Then one worker is killed: the router starts it again (with the shared activity file) and
pages keep working. Last the router itself is killed: it leaves no file behind.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import psutil
import pytest
from support.client import BokehClient, run
from support.server import NO_PAGES_AHEAD, ServerProcess, connection_holder, http_get, worker_processes

pytestmark = pytest.mark.slow

PAGES = 6
SHM = Path("/dev/shm")


def shared_activity_fds(pid: int) -> list[str]:
    """The (unlinked) shared activity files process ``pid`` holds open (psutil's
    ``open_files`` leaves out deleted files, so this reads ``/proc/PID/fd``)."""
    out = []
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if "inscore-activity-" in target:
            out.append(target)
    return out


def leftover_activity_files() -> set[str]:
    """Activity files in /dev/shm (there should be none: the router unlinks its file at once)."""
    return {p.name for p in SHM.glob("inscore-activity-*")} if SHM.is_dir() else set()


def test_sessions_open_and_compute_on_both_processes():
    before = leftover_activity_files()
    with ServerProcess("--num-procs", "2", "--unused-session-lifetime", "600000", *NO_PAGES_AHEAD) as s:
        workers = worker_processes(s)
        assert len(workers) == 2, workers
        assert s.proc.pid not in [pid for pid, _ in workers]
        # The workers share one activity file (the inherited descriptor, and mmap's own copy
        # of it), which has no name left to leak.
        held_files = [set(shared_activity_fds(pid)) for pid, _ in workers]
        assert len(held_files[0]) == 1 and held_files[0] == held_files[1], held_files
        assert next(iter(held_files[0])).endswith("(deleted)")
        assert leftover_activity_files() == before

        async def drive():
            held, times = [], []
            clients = []
            try:
                for i in range(PAGES):
                    c = BokehClient(s.url)
                    clients.append(c)
                    await c.connect()
                    await c.pull()
                    held.append(connection_holder(s, c))
                    times.append(await c.change_and_wait_data("r1", 10 ** (-2.0 - 0.3 * i), timeout=30))
                    c.check_no_traceback()
                counts = {}
                for pid, port in workers:
                    status, body = http_get(f"http://127.0.0.1:{port}/inscore-metrics?documents=0")
                    assert status == 200
                    m = json.loads(body)
                    assert m["pid"] == pid
                    counts[pid] = m["sessions"]
                return held, times, counts
            finally:
                for c in clients:
                    await c.close()

        held, times, counts = run(drive(), timeout=240)
        print(f"\nprocesses: websockets held by {held}; sessions per worker {counts}; "
              f"change-to-data {[round(1e3 * t) for t in times]} ms")
        pids = {pid for pid, _ in workers}
        assert set(held) == pids  # both processes serve sessions ...
        assert len(times) == PAGES  # ... and every session computed its data
        # Every page's websocket reached the process that built it: one session per page (a
        # websocket on the other process would have made a second session there).
        assert sum(counts.values()) == PAGES
        for pid in pids:
            assert counts[pid] == held.count(pid)
        assert s.alive()

        # A worker that dies is started again, and pages keep working whichever they land on.
        victim, survivor = sorted(pids)
        psutil.Process(victim).kill()
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline:
            now = {pid for pid, _ in worker_processes(s)}
            if len(now) == 2 and victim not in now:
                break
            time.sleep(0.5)
        assert len(now) == 2 and survivor in now and victim not in now, now
        assert "starting it again" in s.log()

        async def pages():
            for i in range(4):
                async with BokehClient(s.url, timeout=90) as c:
                    await c.pull()
                    await c.change_and_wait_data("r1", 10 ** (-1.5 - 0.1 * i), timeout=60)

        run(pages(), timeout=300)
        assert s.alive()
        successor = (now - {survivor}).pop()  # the restarted worker maps the same file
        assert set(shared_activity_fds(successor)) == held_files[0], successor

        # A router killed outright leaves nothing in /dev/shm.
        s.proc.kill()
        s.proc.wait(10)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and any(psutil.pid_exists(p) for p in now):
            time.sleep(0.2)  # the workers notice the closed socket pair and exit
        assert leftover_activity_files() == before
        assert not any(psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE
                       for p in now), now
