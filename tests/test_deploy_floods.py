"""Floods do not stop the class: each kind of flood (tests/support/flood.py, from another loopback
address than the student's) against one 2-process server, with smaller counts than
``benchmarks/flood.py``'s. During each, ``/liveness`` answers within 1 s, a real student's page
opens within 5 s and a slider change reaches it within 500 ms (p95); afterwards the server's
processes have the open files they had before, their live documents and resident memory are
back near their level (the floods' pages are discarded with their sessions), and the router
closed what it had to close: idle and slow connections at its header deadline, upgrades for a
session no page made at once.

The three timings are judged against the same student on the same server with no flood,
measured first: a flood may not make them worse than the criterion or twice that baseline,
whichever is larger (a loaded machine's own delays are not the flood's). About 90 s on a quiet
2-core machine.

Before the router's limits, the EMFILE flood ended the server, the static flood (a new query
string each time) kept both workers gzipping bokeh.min.js at level 9 (the student's page took
8 s), the unopened pages held every page slot (no student's page opened, /liveness took 6 s, the
held connections were never released), and the server never closed a connection that sent
nothing. ``INSCORE_TEST_REPO=PATH`` runs this module against another checkout's server (e.g. a
worktree of an older commit, with its own header deadline of 10 s) to see that.
"""

from __future__ import annotations

import os

import pytest
from support import flood as F
from support.server import ServerProcess, worker_processes

pytestmark = pytest.mark.slow

LIVENESS_S = 1.0
PAGE_P95_S = 5.0
CHANGE_P95_S = 0.5
REPO = os.environ.get("INSCORE_TEST_REPO") or None
HEADER_DEADLINE_S = 3.0 if REPO is None else 10.0  # --header-timeout of this server (another's default)
FD_SLACK = 4  # open files above the start, in all processes (a connection closing meanwhile)
RSS_SLACK = 64 * F.MIB  # resident memory above the start, in all processes (allocator arenas)
DOC_SLACK = 2  # live documents above the start, per worker
PREPARED = 4  # pages prepared ahead per worker: most of the student's pages are taken from them


@pytest.fixture(scope="module")
def server():
    deadline = () if REPO else ("--header-timeout", str(int(HEADER_DEADLINE_S)))
    with ServerProcess("--num-procs", "2", "--unused-session-lifetime", "1500", "--check-unused-sessions",
                       "500", *deadline, repo=REPO, prepared=PREPARED) as s:
        assert len(worker_processes(s)) == 2
        F.wait_for_prepared_pages(s, PREPARED)  # (the floods' pages and the student's take them)
        yield s


@pytest.fixture(scope="module")
def baseline(server) -> F.FloodFigures:
    """The student on this server with no flood (the floods' timings are judged against it)."""
    fig = F.measure(server, F.NoFlood("127.0.0.1", server.port, duration=6))
    print("\n" + fig.line())
    assert fig.alive and not fig.errors, fig.errors[:3]
    return fig


def _check(fig: F.FloodFigures, base: F.FloodFigures) -> None:
    print("\n" + fig.line())
    assert fig.alive, "the server exited during the flood"
    assert not fig.errors, fig.errors[:3]
    assert not fig.liveness_failures, fig.liveness_failures[:3]
    assert fig.liveness_max <= max(LIVENESS_S, 2 * base.liveness_max)
    assert fig.page_open and fig.page_p95 <= max(PAGE_P95_S, 2 * base.page_p95)
    assert len(fig.changes) >= 2 and fig.change_p95 <= max(CHANGE_P95_S, 2 * base.change_p95)
    assert fig.fds("after") <= fig.fds("before") + FD_SLACK, (fig.before, fig.after)
    assert fig.rss("after") <= fig.rss("before") + RSS_SLACK, (fig.before, fig.after)
    for pid, level in fig.after.items():
        if level["documents"] is not None:
            assert level["documents"] <= fig.before[pid]["documents"] + DOC_SLACK, (fig.before, fig.after)


def test_static_files_with_new_query_strings(server, baseline):
    flood = F.StaticQueries("127.0.0.1", server.port, count=300, concurrency=4, duration=6)
    _check(F.measure(server, flood, seconds=6), baseline)
    assert flood.stats.get("status 200", 0) >= 100  # not slowed to a crawl by gzipping each


def test_idle_connections_are_closed_at_the_header_deadline(server, baseline):
    flood = F.IdleConnections("127.0.0.1", server.port, count=300, duration=HEADER_DEADLINE_S + 2)
    _check(F.measure(server, flood), baseline)
    assert flood.stats["opened"] >= 300
    assert len(flood.lifetimes) >= 300 and all(
        HEADER_DEADLINE_S - 0.5 <= t <= HEADER_DEADLINE_S + 1.5 for t in flood.lifetimes), flood.lifetimes[:5]


def test_slow_headers_are_closed_at_the_header_deadline(server, baseline):
    flood = F.SlowHeaders("127.0.0.1", server.port, count=20, duration=HEADER_DEADLINE_S + 2)
    _check(F.measure(server, flood), baseline)
    assert len(flood.lifetimes) >= 20 and all(
        HEADER_DEADLINE_S - 0.5 <= t <= HEADER_DEADLINE_S + 1.5 for t in flood.lifetimes), flood.lifetimes[:5]


def test_unfinished_websocket_handshakes(server, baseline):
    flood = F.UnfinishedWebsockets("127.0.0.1", server.port, count=40, duration=HEADER_DEADLINE_S + 2)
    _check(F.measure(server, flood), baseline)
    # the complete upgrades name no page's session: refused at once; the cut ones at the deadline
    quick = [t for t in flood.lifetimes if t < 2]
    late = [t for t in flood.lifetimes if HEADER_DEADLINE_S - 0.5 <= t <= HEADER_DEADLINE_S + 1.5]
    assert len(quick) == 20 and len(late) == 20, flood.lifetimes


def test_pages_that_never_open_their_websocket(server, baseline):
    flood = F.UnopenedPages("127.0.0.1", server.port, rate=15, duration=5)
    _check(F.measure(server, flood), baseline)
    assert flood.stats["sent"] >= 50
    assert flood.stats.get("status 200", 0) <= 8  # the address gets a few pages, not a page slot each


def test_accept_errors_out_of_file_descriptors(server, baseline):
    flood = F.AcceptErrors("127.0.0.1", server.port, pid=server.proc.pid, count=150, spare=40, duration=6)
    _check(F.measure(server, flood), baseline)
    assert flood.stats["closed by server"] > 0  # the router closed idle connections to go on
    assert "EMFILE" in server.log()
