"""The router's page admission per client address and its accept errors, without a server: a
:class:`app.server.router.Router` with stand-in workers (a socket pair each) and connections
(socket pairs whose other end plays the client)."""

from __future__ import annotations

import collections
import errno
import socket
import time

import pytest
from support.workers import FakeWorker

from app.server import router as R

PAGE = b"GET / HTTP/1.1\r\nHost: x\r\n\r\n"


@pytest.fixture
def router():
    r = R.Router("127.0.0.1", 0, 2, ["true"])
    r.workers = [FakeWorker(0), FakeWorker(1)]
    yield r
    r.listener.close()


def _request(r: R.Router, addr: str, head: bytes = PAGE) -> socket.socket:
    """A client at ``addr`` sends ``head``; its end of the connection."""
    client, conn = socket.socketpair()
    client.send(head)
    conn.setblocking(False)
    r._admit(conn, head, addr)
    return client


def _answer(client: socket.socket) -> bytes:
    """What the router answered the client itself (b"": nothing, or handed over and closed)."""
    client.settimeout(0.01)
    try:
        return client.recv(4096)
    except (TimeoutError, BlockingIOError, ConnectionResetError):
        return b""


def _handed(r) -> int:
    return sum(w.handed() for w in r.workers)


def _sent_and_expired(r: R.Router, addr: str) -> None:
    """The pages of ``addr`` being built are sent, and their places' grace is over."""
    for w in r.workers:
        for _ in list(w.building):
            r._page_report(w, b"g", addr)
    for w in r.workers:
        for slot in w.building:
            slot.answered -= R.ANSWERED_GRACE + 1
    r._release_held()


def test_a_new_address_has_one_workers_places_then_all(router):
    clients = [_request(router, "10.0.0.1") for _ in range(6)]
    assert _handed(router) == R.PAGES_PER_WORKER and router.n_held == 4  # a new address: one worker's
    _sent_and_expired(router, "10.0.0.1")
    assert _handed(router) == 0  # still in flight (sent, not shown): no more for it
    router._page_report(router.workers[0], b"d", "10.0.0.1", "s1")  # one shown: a browser
    router._release_held()
    assert _handed(router) == 3  # now all 4 places, 1 still in flight
    assert not any(_answer(c).startswith(b"HTTP/") for c in clients)  # none refused


def test_a_worker_with_prepared_pages_ready_takes_more_pages_at_once(router):
    addr = "10.0.0.7"
    router.shown[addr] = collections.deque([time.monotonic()])  # a browser's address
    busy, plain = router.workers
    busy.peer.send(b"k 20")  # worker 0: 20 prepared pages ready (its report, app.server.worker)
    assert router._drain(busy) and busy.prepared == 20
    for _ in range(30):
        _request(router, addr)
    assert busy.handed() == R.PREPARED_PLACES and plain.handed() == R.PAGES_PER_WORKER
    assert router._places(busy) == R.PREPARED_PLACES
    busy.peer.send(b"k 3")  # fewer ready than the pages it is answering: two places again
    router._drain(busy)
    assert router._places(busy) == R.PAGES_PER_WORKER and router._places(plain) == R.PAGES_PER_WORKER
    router._release_held()
    assert _handed(router) == 0


def test_another_address_is_not_kept_waiting(router):
    for _ in range(2):
        _request(router, "10.0.0.1")
    for _ in range(5):
        _request(router, "10.0.0.1")
    assert _handed(router) == 2
    _request(router, "10.0.0.9")  # a student at another address: the next free place is hers
    assert _handed(router) == 1 and len(router.held["10.0.0.1"]) == 5
    assert "10.0.0.9" not in router.held


def test_pages_never_shown_throttle_then_refuse_their_address(router):
    addr = "10.0.0.2"
    clients = [_request(router, addr) for _ in range(30)]
    for _ in range(20):
        _sent_and_expired(router, addr)
        for q in router.sent.values():  # nobody opens them: in flight until UNSHOWN_AFTER
            for i in range(len(q)):
                q[i] -= R.UNSHOWN_AFTER + 1
        router._release_held()
        if not router.held:
            break
    answers = [_answer(c) for c in clients]
    refused = sum(a.startswith(b"HTTP/1.1 429") for a in answers)
    assert router._bad(addr, time.monotonic(), R.UNSHOWN_LIMIT)
    assert refused >= 30 - R.UNSHOWN_LIMIT - 2, answers[:3]
    assert b"Retry-After" in next(a for a in answers if a)
    late = _request(router, addr)
    assert _answer(late).startswith(b"HTTP/1.1 429")
    assert not router._bad("10.0.0.3", time.monotonic(), 1)  # others are not concerned


def test_a_classroom_that_closes_a_tab_now_and_then_keeps_its_pace(router):
    addr = "10.0.0.4"
    now = time.monotonic()
    router.shown[addr] = collections.deque([now] * 20)
    router.unshown[addr] = collections.deque([now] * 3)  # 3 closed tabs, 20 shown
    assert not router._bad(addr, now, R.BAD_STANDING)
    for _ in range(6):
        _request(router, addr)
    assert _handed(router) == 2 * R.PAGES_PER_WORKER  # every place


def test_a_page_whose_websocket_came_is_not_in_flight(router):
    addr = "10.0.0.5"
    router.shown[addr] = collections.deque([time.monotonic()])
    for _ in range(6):
        _request(router, addr)
    assert _handed(router) == 4
    for i, w in enumerate(router.workers):
        router._drain(w)
        for k, _ in enumerate(list(w.building)):
            sid = f"sid-{i}-{k}"
            router.sessions[sid] = (w.index, addr)
            router._page_report(w, b"g", addr)
    _sent_and_expired(router, addr)
    assert _handed(router) == 0 and router.n_held == 2
    from bokeh.util.token import generate_jwt_token

    for sid in list(router.sessions)[:2]:  # two websockets come (the client never says document_ready)
        token = generate_jwt_token(sid, signed=False)
        _request(router, addr, b"GET /ws HTTP/1.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                 b"Sec-WebSocket-Protocol: bokeh, " + token.encode() + b"\r\n\r\n")
    router._release_held()
    assert _handed(router) == 2 + 2  # the two upgrades, and the two held pages


def test_an_upgrade_for_a_session_no_page_made_is_refused(router):
    from bokeh.util.token import generate_jwt_token, generate_session_id

    token = generate_jwt_token(generate_session_id(signed=False), signed=False)
    client = _request(router, "10.0.0.6", b"GET /ws HTTP/1.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                      b"Sec-WebSocket-Protocol: bokeh, " + token.encode() + b"\r\n\r\n")
    assert _answer(client).startswith(b"HTTP/1.1 403") and _handed(router) == 0


def test_out_of_descriptors_the_router_closes_idle_connections_and_keeps_fewer(router):
    pairs = []
    for i in range(40):
        a, b = socket.socketpair()
        b.setblocking(False)
        router._track(b, "10.0.0.7" if i % 4 else "10.0.0.8")
        pairs.append(a)
    router.sel.register(router.listener, R.selectors.EVENT_READ, ("listen", None))
    router._accept_failed(OSError(errno.EMFILE, "Too many open files"))
    assert router.max_pending == 30 and len(router.pending) == 30
    assert len(router.by_addr["10.0.0.7"]) == 20 and len(router.by_addr["10.0.0.8"]) == 10  # the most lost
    assert [a.recv(1) for a in pairs[1:14] if pairs.index(a) % 4] == [b""] * 10  # its oldest, closed
    a, b = socket.socketpair()
    b.setblocking(False)
    router._track(b, "10.0.0.7")  # a new one closes an old one instead of failing
    assert len(router.pending) == 30
    router._accept_failed(OSError(errno.EINVAL, "invalid"))  # not out of a resource: nothing closed
    assert len(router.pending) == 30 and router.accept_at is not None
