"""Several server processes behind one port: ``inscore dashboard --num-procs N``.

Why not Bokeh's ``num_procs``: it forks Tornado processes that share the listening socket,
so the page's GET (which builds the session's document) and the websocket that follows land
on different processes about half the time. The second process then builds a new document
for the same session id, with other model ids than the page it serves (Bokeh issue #5582):
the page cost doubles and a templated page can render out of place. Sessions must stay on
the process that built them.

How this works instead (Linux, no bytes are copied):

- The router (this module, the parent process) listens on the public port and starts
  ``N`` worker processes, each a complete ``inscore dashboard`` server (``--worker-fd``:
  one ``AF_UNIX``/``SOCK_SEQPACKET`` socket pair to the router). Workers are new
  interpreters started after nothing else ran (no fork after threads or numba warm-up).
- Each worker (:mod:`app.server.worker`) reports every session it creates as ``s <session id>
  <client address>`` (``pn.state.on_session_created``, which runs before the page is written),
  and ``r`` once it serves.
- The router accepts a connection, peeks (``MSG_PEEK``) at its first request's headers and
  hands the socket itself to a worker (``socket.send_fds``), which serves it with Tornado's
  ``HTTPServer.handle_stream``. A websocket upgrade goes to the worker that created the
  session named in its Bokeh token (``bokeh.util.token.get_session_id``), and so does a
  recording's upload (its ``session`` query, :mod:`app.server.upload`); a page goes to the
  least busy worker; anything else (static files, ``/liveness``) to the next worker in turn
  that is not building a page (a build holds its event loop for about a second). TCP_NODELAY
  is set on every connection. The origin checks, size limits and signed sessions are the
  workers' own, unchanged: they see the client's own socket and headers.
- Pages are admitted a few at a time per worker (:data:`PAGES_PER_WORKER`): a worker's event
  loop builds a page's document in the GET and serializes it in the websocket's pull, and
  Tornado serves ready requests in turn, so 30 GETs taken at once make every one of the 30
  pulls wait for all 30 builds (everyone waits the whole burst, and the last ones time out).
  The router holds further page requests until one of the worker's pages is shown (``d``: its
  document was pulled and the page said ``document_ready``; not when the websocket opens,
  which would let the next build run ahead of that page's pull), or was answered with
  something else than the page (``p``: a redirect to the login, an error), or was sent (``g``)
  :data:`ANSWERED_GRACE` s ago without being shown, or :data:`PAGE_SLOT_TIMEOUT` passed: the
  first students get their page in a second or two, and no one waits longer than before. A
  worker that has a prepared page (:mod:`app.server.pool`) ready for each page it is answering
  (it reports ``k <count>`` as its count changes) has :data:`PREPARED_PLACES` places instead: such
  a page costs its event loop a few tens of ms, so with two places the worker would wait idle
  for most of each page's round trip through the browser.
- Pages are admitted per client address (the workers' reports name it): of the held requests,
  the address with the fewest pages being built goes first (oldest first among equals), so
  one address cannot keep the others waiting. A page sent and not shown yet is in flight for
  its address until its websocket comes, or it is shown, or :data:`UNSHOWN_AFTER` s pass (then
  it counts as never shown): an address has at most as
  many pages in flight as the workers have places (a new address, one worker's places), and
  only one once more of its pages were never shown than shown lately (:data:`BAD_STANDING`);
  after :data:`UNSHOWN_LIMIT` such pages within :data:`UNSHOWN_WINDOW` s its page requests are
  answered ``429``. A classroom behind
  one address (a NAT) opens its pages as before; a script that fetches pages and never opens
  them gets a few. Behind a reverse proxy every connection comes from the proxy: with the proxy
  named by ``--trusted-proxy``, the client address is the one it forwards (``X-Forwarded-For``,
  ``X-Real-IP``: :func:`app.server.proxy.client_address`, the same that the workers report), and
  a header from any other peer is ignored; the limits on connections (below) stay per peer.
- Limits, so that a flood does not stop the class (``tests/test_deploy_floods.py``,
  ``benchmarks/flood.py``): the serve command raises ``RLIMIT_NOFILE`` to its hard limit; an
  accept error (EMFILE, ENFILE, ENOBUFS, ...) never ends the router: out of descriptors it
  closes the oldest pending connections of the addresses with the most and keeps fewer
  pending from then on. A new connection must send its first request's headers within
  ``--header-timeout`` s (:data:`DEFAULT_PEEK_TIMEOUT`, checked on a timer, so a connection
  that sends nothing is closed too); a slow one is looked at less and less often
  (:data:`REPEEK_MAX`); at most :data:`MAX_PENDING` (half the open-files limit) wait, and
  :data:`MAX_PENDING_PER_ADDRESS` per address. Held page requests are bounded
  (:data:`MAX_HELD`, :data:`MAX_HELD_PER_ADDRESS`: then ``503``) and wait at most
  :data:`HELD_TIMEOUT` s; one whose client hangs up is closed at once. A websocket upgrade that
  names a session no page created is answered ``403`` here (Bokeh would build a document for
  it, outside the page admission). Every connection but a websocket's serves one request
  (:mod:`app.server.worker`), so a kept-alive connection cannot bring pages past the router.
- The workers share their last activity (a student's run or a new page) through a file the
  router makes (:mod:`app.server.activity`): a worker builds its prepared pages only when the
  whole server is quiet, not while another worker serves a student on the same cores.
- SIGTERM/SIGINT stop the workers and the router (exit 0). A worker that dies is started
  again (its open sessions are lost: their pages show the connection-lost banner); a
  worker notices the router's death (its socket pair closes) and exits.
"""

from __future__ import annotations

import collections
import errno
import fcntl
import heapq
import itertools
import json
import os
import resource
import select
import selectors
import signal
import socket
import struct
import subprocess
import sys
import termios
import time
from collections.abc import Sequence

from .activity import ACTIVITY_FILE_ENV, create_shared_file
from .proxy import TrustedProxies, client_address, head_headers
from .upload import session_of_upload

__all__ = ["DEFAULT_PEEK_TIMEOUT", "PAGES_PER_WORKER", "PREPARED_PLACES", "Router", "run"]

#: s a new connection may take to send its first request's headers before it is closed.
DEFAULT_PEEK_TIMEOUT = 10.0
MAX_HEADER_BYTES = 65536
#: Sessions remembered (a websocket follows its page within seconds; this is days of a class).
SESSION_MEMORY = 100_000
MAX_RESTARTS_PER_MINUTE = 5
#: Pages a worker builds at once (the next waits in the router): 2 keeps the worker busy while a
#: finished page's websocket is on its way.
PAGES_PER_WORKER = 2
#: Pages a worker may have in flight while it has a prepared page ready for each one it has not
#: answered yet: a prepared page's GET and pull take a few tens of ms of its loop.
PREPARED_PLACES = 8
#: s after its page was sent within which a page is expected to be shown; then its place is free
#: (a browser that is slower only has its pull overlap the next page's build).
ANSWERED_GRACE = 2.0
#: s after which a page that was never answered frees its place.
PAGE_SLOT_TIMEOUT = 60.0
#: s after it was sent by which a page must be shown, else it counts as never shown. Until
#: then it is in flight: an address may have as many pages in flight (being built, or sent and
#: not shown yet) as all the workers have places once a page of it was shown, one worker's
#: places before (a new address), and only one while it is in bad standing: at least
#: :data:`BAD_STANDING` of its pages never shown within :data:`UNSHOWN_WINDOW` s, and more than
#: it had shown meanwhile (a classroom behind one address, whose students close a tab now and
#: then, stays in good standing).
UNSHOWN_AFTER = 20.0
BAD_STANDING = 2
#: Addresses remembered as having had a page shown (the oldest are forgotten first).
SHOWN_MEMORY = 10_000
#: Pages of one address never shown within :data:`UNSHOWN_WINDOW` s (and more than it had shown)
#: after which that address's page requests are refused (429) until they age out (a late one
#: shown is not counted).
UNSHOWN_LIMIT = 8
UNSHOWN_WINDOW = 60.0
#: Page requests the router holds at most, in all and per address, and for how long (then 503).
MAX_HELD = 2000
MAX_HELD_PER_ADDRESS = 200
HELD_TIMEOUT = 60.0
#: Connections whose first request's headers are not complete yet, in all (at most half the
#: open-files limit) and per address; past either, the address with the most loses its oldest.
MAX_PENDING = 8192
MAX_PENDING_PER_ADDRESS = 1024
#: s the router stops accepting after an accept error such as EMFILE (the kernel keeps the new
#: connections in the listen backlog meanwhile).
ACCEPT_BACKOFF = 0.05
#: s without an accept error after which a pending cap that one lowered is doubled again.
CAP_RECOVERY = 30.0
#: s to the first and the longest wait before a connection whose headers are incomplete is
#: looked at again (the wait doubles each time: a client sending a byte a second costs little).
REPEEK_FIRST = 0.01
REPEEK_MAX = 0.25
#: Accept errors of a connection that failed before it was accepted: skip it, accept the next.
_GONE = {errno.ECONNABORTED, errno.EPROTO, errno.EPERM, errno.ENETDOWN, errno.ENOPROTOOPT,
         errno.EHOSTDOWN, errno.ENONET, errno.EHOSTUNREACH, errno.EOPNOTSUPP, errno.ENETUNREACH,
         errno.ETIMEDOUT, errno.ECONNRESET}


def _session_of_upgrade(head: bytes) -> str | None:
    """The Bokeh session id in a websocket upgrade's ``Sec-WebSocket-Protocol: bokeh, TOKEN``."""
    from bokeh.util.token import get_session_id

    for line in head.split(b"\r\n")[1:]:
        name, _, value = line.partition(b":")
        if name.strip().lower() == b"sec-websocket-protocol":
            parts = [p.strip() for p in value.decode("latin-1").split(",")]
            if len(parts) >= 2 and parts[0] == "bokeh":
                try:
                    return get_session_id(parts[1])
                except Exception:  # a malformed token: the worker refuses it itself
                    return None
    return None


def _unread(conn: socket.socket) -> int:
    """Bytes waiting in ``conn``'s receive queue (``FIONREAD``), without reading them."""
    return struct.unpack("i", fcntl.ioctl(conn.fileno(), termios.FIONREAD, b"\0\0\0\0"))[0]


class _Pending:
    """A connection whose first request's headers are not complete yet."""

    __slots__ = ("addr", "deadline", "seen", "wait", "watched")

    def __init__(self, addr: str, deadline: float) -> None:
        self.addr, self.deadline = addr, deadline
        self.seen = 0  # bytes of it peeked so far
        self.wait = 0.0  # s until it is looked at again (doubles)
        self.watched = True  # registered with the selector (else on the timer heap)


class _Slot:
    """A page a worker builds or has sent: for whom, when handed over, when answered."""

    __slots__ = ("addr", "handed", "answered")

    def __init__(self, addr: str, handed: float) -> None:
        self.addr, self.handed = addr, handed
        self.answered: float | None = None


class _Worker:
    def __init__(self, index: int, command: Sequence[str]):
        self.index = index
        parent, child = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self.chan = parent
        cmd = [*command, "--worker-fd", str(child.fileno())]
        fds = [child.fileno()]
        if (shared := os.environ.get(ACTIVITY_FILE_ENV, "")).startswith("/dev/fd/"):
            fds.append(int(shared.removeprefix("/dev/fd/")))  # the activity file (see :func:`run`)
        try:
            self.proc = subprocess.Popen(cmd, pass_fds=fds)
        except BaseException:
            parent.close()
            raise
        finally:
            child.close()
        self.chan.setblocking(False)
        self.ready = False
        self.building: list[_Slot] = []  # its pages, oldest first
        self.prepared = 0  # its prepared pages ready, as it last reported ("k")


class Router:
    """The parent process of ``--num-procs N`` (see the module docstring); ``worker_command``
    is a worker's whole command line but its ``--worker-fd``; ``trusted``: the proxies whose
    forwarded client address is believed (``--trusted-proxy``)."""

    def __init__(self, address: str, port: int, n: int, worker_command: Sequence[str],
                 peek_timeout: float = DEFAULT_PEEK_TIMEOUT, prefix: str = "",
                 trusted: TrustedProxies | None = None):
        self.n, self.worker_command, self.peek_timeout = n, list(worker_command), peek_timeout
        self.trusted = trusted if trusted is not None else TrustedProxies()
        self.page_paths = {prefix.encode() + b"/"}
        family = socket.AF_INET6 if ":" in (address or "") else socket.AF_INET
        self.listener = socket.create_server((address or "0.0.0.0", port), family=family, backlog=1024)
        self.listener.setblocking(False)
        self.port = self.listener.getsockname()[1]
        self.sel = selectors.DefaultSelector()
        self.workers: list[_Worker] = []
        # session -> (its worker, its client's address); the sessions whose websocket came; and
        # per address, websockets that came before their page's "g"
        self.sessions: collections.OrderedDict[str, tuple[int, str]] = collections.OrderedDict()
        self.opened: collections.OrderedDict[str, None] = collections.OrderedDict()
        self.credit: collections.Counter = collections.Counter()
        soft = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
        self.max_pending = self.pending_cap = (MAX_PENDING if soft == resource.RLIM_INFINITY
                                               else max(16, min(MAX_PENDING, soft // 2)))
        self.capped_at: float | None = None  # when an accept error last lowered max_pending
        self.pending: dict[socket.socket, _Pending] = {}  # oldest first (so: earliest deadline first)
        self.by_addr: dict[str, dict[socket.socket, None]] = {}  # the same, per client address
        self.repeek: list[tuple[float, int, socket.socket]] = []  # (when, seq, connection) heap
        self._seq = itertools.count()
        self.held: dict[str, collections.deque] = {}  # address -> [(connection, head, since)], oldest first
        self.n_held = 0
        # The held connections' hang-ups (EPOLLRDHUP: their request's bytes are still unread, so
        # they stay readable): a client that gives up waiting frees its descriptor at once.
        self.hangups = select.epoll()
        self.held_fds: dict[int, tuple[str, socket.socket]] = {}
        self.sent: dict[str, collections.deque] = {}  # address -> when its pages not shown yet were sent
        self.unshown: dict[str, collections.deque] = {}  # address -> when its pages counted as never shown
        self.shown: collections.OrderedDict[str, collections.deque] = collections.OrderedDict()  # -> when
        self.next = 0
        self.restarts: collections.deque[float] = collections.deque()
        self.respawn: dict[int, float] = {}  # worker index -> when to try starting it again
        self.accept_at: float | None = None  # accepting paused until then (after an accept error)
        self.counts: collections.Counter = collections.Counter()  # what the router refused or closed
        self._logged: dict[str, float] = {}
        self.stopping = False
        # A signal wakes the select at once (``run`` makes this the signal wakeup fd): the
        # handler only sets ``stopping``, and an interrupted select is retried (PEP 475), so
        # without it the router would notice a SIGTERM only at the select's next time-out.
        self.wake, self._wake_w = socket.socketpair()
        for end in (self.wake, self._wake_w):
            end.setblocking(False)
        self.sel.register(self.wake, selectors.EVENT_READ, ("wake", None))
        self.sel.register(self.hangups.fileno(), selectors.EVENT_READ, ("hangups", None))

    def _log(self, key: str, message: str, every: float = 10.0) -> None:
        """One line on stderr, at most every ``every`` s per ``key``."""
        now = time.monotonic()
        if now - self._logged.get(key, -every) >= every:
            self._logged[key] = now
            print(f"inscore dashboard: {message}", file=sys.stderr, flush=True)

    # -- workers ----------------------------------------------------------------------------
    def _spawn(self, index: int) -> _Worker:
        w = _Worker(index, self.worker_command)
        self.sel.register(w.chan, selectors.EVENT_READ, ("worker", w))
        return w

    def _live(self) -> list[_Worker]:
        return [w for w in self.workers if w.ready and w.proc.poll() is None]

    def _drain(self, w: _Worker) -> bool:
        """Read a worker's reports; False if it has gone."""
        while True:
            try:
                msg = w.chan.recv(4096)
            except BlockingIOError:
                return True
            except OSError:
                return False
            if not msg:
                return False
            kind, _, rest = msg.partition(b" ")
            if kind == b"r":
                w.ready = True
            elif kind == b"s":
                sid, _, addr = rest.decode("ascii", "replace").partition(" ")
                self.sessions[sid] = (w.index, addr)
                while len(self.sessions) > SESSION_MEMORY:
                    self.sessions.popitem(last=False)
            elif kind in (b"g", b"p", b"d"):
                addr, _, sid = rest.decode("ascii", "replace").partition(" ")
                self._page_report(w, kind, addr, sid)
            elif kind == b"k":
                try:
                    w.prepared = max(0, int(rest))
                except ValueError:
                    w.prepared = 0

    def _not_in_flight(self, addr: str) -> None:
        """One of ``addr``'s pages is no longer in flight (its websocket came, or it was shown)."""
        q = self.sent.get(addr)
        if q:
            q.popleft()
            if not q:
                del self.sent[addr]
        else:  # its "g" is still to come
            self.credit[addr] += 1

    def _opened(self, sid: str) -> None:
        """The websocket of session ``sid`` came: its page is a browser's, not in flight any more."""
        if sid in self.opened or sid not in self.sessions:
            return
        self.opened[sid] = None
        while len(self.opened) > SESSION_MEMORY:
            self.opened.popitem(last=False)
        self._not_in_flight(self.sessions[sid][1])

    def _page_report(self, w: _Worker, kind: bytes, addr: str, sid: str = "") -> None:
        """A worker's report on one of its pages for ``addr``: ``g`` sent (its websocket comes
        next), ``p`` answered without the page (a redirect, an error), ``d`` shown (session
        ``sid``)."""
        def first(pred):
            return next((i for i, s in enumerate(w.building) if pred(s)), None)

        if kind == b"g":
            i = first(lambda s: s.answered is None and s.addr == addr)
            i = first(lambda s: s.answered is None) if i is None else i
            if i is not None:
                w.building[i].answered = time.monotonic()
                who = w.building[i].addr
                if self.credit.get(who):
                    self.credit[who] -= 1
                    if not self.credit[who]:
                        del self.credit[who]
                else:
                    self.sent.setdefault(who, collections.deque()).append(time.monotonic())
        elif kind == b"p":
            i = first(lambda s: s.answered is None and s.addr == addr)
            i = first(lambda s: s.answered is None) if i is None else i
            if i is not None:
                del w.building[i]
        else:  # shown: that page's place is free, and it is no longer in flight (or never shown)
            now = time.monotonic()
            times = self.shown.setdefault(addr, collections.deque(maxlen=1000))
            times.append(now)
            self.shown.move_to_end(addr)
            while len(self.shown) > SHOWN_MEMORY:
                self.shown.popitem(last=False)
            i = first(lambda s: s.answered is not None and s.addr == addr)
            i = first(lambda s: s.addr == addr) if i is None else i
            if i is not None:
                del w.building[i]
            if sid in self.opened:  # no longer in flight since its websocket came
                return
            if self.sent.get(addr):
                self._not_in_flight(addr)
            elif self.unshown.get(addr):  # shown after it counted as never shown: it was
                self.unshown[addr].pop()

    def _lost(self, w: _Worker) -> None:
        self.sel.unregister(w.chan)
        w.chan.close()
        code = w.proc.wait()
        w.building = []  # its pages are gone with it: not held against their addresses
        if self.stopping:
            return
        now = time.monotonic()
        self.restarts.append(now)
        while self.restarts and now - self.restarts[0] > 60:
            self.restarts.popleft()
        if len(self.restarts) > MAX_RESTARTS_PER_MINUTE:
            raise SystemExit(f"inscore dashboard: worker {w.index} keeps exiting (last code {code})")
        print(f"inscore dashboard: worker {w.index} (pid {w.proc.pid}) exited with {code}; starting it again",
              file=sys.stderr, flush=True)
        self._restart(w.index)

    def _restart(self, index: int) -> None:
        try:
            self.workers[index] = self._spawn(index)
            self.respawn.pop(index, None)
        except OSError as exc:  # e.g. out of file descriptors: try again shortly
            self._log(f"spawn {index}", f"worker {index} could not be started ({exc}); trying again")
            self.respawn[index] = time.monotonic() + 1.0

    def start_workers(self, timeout: float = 600.0) -> None:
        """Start the workers and wait (bounded) until each one serves."""
        self.workers = [self._spawn(i) for i in range(self.n)]
        deadline = time.monotonic() + timeout
        while not all(w.ready for w in self.workers):
            if time.monotonic() > deadline:
                raise SystemExit(f"inscore dashboard: the workers did not start in {timeout:.0f} s")
            for key, _ in self.sel.select(0.5):
                if key.data[0] == "wake":
                    self._drain_wake()
                    continue
                w = key.data[1]
                if not self._drain(w):
                    code = w.proc.wait()
                    raise SystemExit(f"inscore dashboard: worker {w.index} exited with {code} while starting")
        self.listener.listen(1024)
        self.sel.register(self.listener, selectors.EVENT_READ, ("listen", None))

    def stop_workers(self) -> None:
        """SIGTERM every worker, SIGKILL after 10 s."""
        self.stopping = True
        for w in self.workers:
            if w.proc.poll() is None:
                w.proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + 10
        for w in self.workers:
            try:
                w.proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                w.proc.kill()
                w.proc.wait(5)

    # -- connections: accepted, headers peeked ----------------------------------------------
    def _accept(self) -> None:
        for _ in range(64):
            try:
                conn, addr = self.listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                if exc.errno in _GONE:
                    continue
                self._accept_failed(exc)
                return
            try:
                conn.setblocking(False)
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            except OSError:  # reset meanwhile
                conn.close()
                continue
            self._track(conn, str(addr[0]))

    def _accept_failed(self, exc: OSError) -> None:
        """EMFILE, ENFILE, ENOBUFS, ENOMEM or another accept error: go on serving. Out of
        descriptors (or buffers), the pending connections are capped at three quarters of
        those open now and the oldest of the addresses with the most are closed down to it
        (from then on a new connection closes one instead of failing); when none could be
        closed, accepting stops for :data:`ACCEPT_BACKOFF` s (the kernel keeps the new
        connections in its backlog)."""
        shed = 0
        if exc.errno in (errno.EMFILE, errno.ENFILE, errno.ENOBUFS, errno.ENOMEM):
            self.max_pending = max(16, len(self.pending) * 3 // 4)
            self.capped_at = time.monotonic()
            shed = self._evict_pending(len(self.pending) - self.max_pending)
        self.counts["accept errors"] += 1
        self._log("accept", f"accepting a connection failed ({errno.errorcode.get(exc.errno, exc.errno)}: "
                            f"{exc.strerror}); closed {shed} idle connections, at most {self.max_pending} "
                            "are kept waiting for their headers now")
        if not shed:
            self.sel.unregister(self.listener)
            self.accept_at = time.monotonic() + ACCEPT_BACKOFF

    def _track(self, conn: socket.socket, addr: str) -> None:
        """Watch a new connection until its first request's headers are complete."""
        mine = self.by_addr.setdefault(addr, {})
        if len(mine) >= MAX_PENDING_PER_ADDRESS:
            self._close_pending(next(iter(mine)), "pending over an address's share")
        elif len(self.pending) >= self.max_pending:
            self._evict_pending(1)
        self.pending[conn] = _Pending(addr, time.monotonic() + self.peek_timeout)
        self.by_addr.setdefault(addr, {})[conn] = None
        self.sel.register(conn, selectors.EVENT_READ, ("peek", None))

    def _evict_pending(self, n: int) -> int:
        """Close the ``n`` oldest pending connections of the addresses with the most; how many."""
        done = 0
        while done < n and self.pending:
            addr = max(self.by_addr, key=lambda a: len(self.by_addr[a]))
            self._close_pending(next(iter(self.by_addr[addr])), "pending evicted")
            done += 1
        return done

    def _forget(self, conn: socket.socket) -> _Pending | None:
        p = self.pending.pop(conn, None)
        if p is None:
            return None
        mine = self.by_addr.get(p.addr)
        if mine is not None:
            mine.pop(conn, None)
            if not mine:
                del self.by_addr[p.addr]
        if p.watched:
            try:
                self.sel.unregister(conn)
            except (KeyError, ValueError):
                pass
        return p

    def _close_pending(self, conn: socket.socket, why: str) -> None:
        self._forget(conn)
        self.counts[why] += 1
        conn.close()

    def _expire_pending(self, now: float) -> None:
        """Close the connections past their header deadline (the oldest come first)."""
        while self.pending:
            conn, p = next(iter(self.pending.items()))
            if p.deadline > now:
                return
            self._close_pending(conn, "header deadline")

    def _peek(self, conn: socket.socket) -> None:
        p = self.pending.get(conn)
        if p is None:
            return
        try:
            avail = _unread(conn)
        except OSError:
            avail = 0
        if avail and avail == p.seen and avail < MAX_HEADER_BYTES:  # nothing new since the last look
            self._look_later(conn, p)
            return
        try:
            head = conn.recv(MAX_HEADER_BYTES, socket.MSG_PEEK)
        except (BlockingIOError, InterruptedError):
            if not p.watched:
                self._look_later(conn, p)
            return
        except OSError:
            head = b""
        if not head:  # closed by the client (or reset)
            self._close_pending(conn, "closed by client")
            return
        if b"\r\n\r\n" in head or len(head) >= MAX_HEADER_BYTES:
            self._forget(conn)
            self._admit(conn, head, self._client(p.addr, head))
        elif time.monotonic() > p.deadline:
            self._close_pending(conn, "header deadline")
        else:  # headers not complete: look again later (the data stays readable meanwhile)
            p.seen = len(head)
            self._look_later(conn, p)

    def _look_later(self, conn: socket.socket, p: _Pending) -> None:
        if p.watched:
            self.sel.unregister(conn)
            p.watched = False
        p.wait = min(REPEEK_MAX, max(REPEEK_FIRST, 2 * p.wait))
        heapq.heappush(self.repeek, (time.monotonic() + p.wait, next(self._seq), conn))

    def _repeek_due(self, now: float) -> None:
        while self.repeek and self.repeek[0][0] <= now:
            _, _, conn = heapq.heappop(self.repeek)
            p = self.pending.get(conn)
            if p is not None and not p.watched:
                self._peek(conn)

    # -- admission ----------------------------------------------------------------------------
    def _client(self, peer: str, head: bytes) -> str:
        """The client address of a request from ``peer`` with ``head``: ``peer``, or the client a
        trusted proxy forwards (:func:`app.server.proxy.client_address`, as the workers report)."""
        if not self.trusted:
            return peer
        return client_address(peer, head_headers(head), self.trusted)

    def _is_page(self, head: bytes) -> bool:
        method, _, rest = head.partition(b" ")
        path = rest.split(b" ", 1)[0].split(b"?", 1)[0]
        return method == b"GET" and path in self.page_paths

    def _admit(self, conn: socket.socket, head: bytes, addr: str) -> None:
        """Hand a connection over now, hold a page request until a worker has room, or refuse it."""
        if b"\r\nupgrade: websocket" in head.lower():
            sid = _session_of_upgrade(head)
            if sid is not None:
                for w in self.workers:  # its report was written before the page it came with
                    self._drain(w)
                idx = self.sessions.get(sid, (None, ""))[0]
                live = self._live()
                first = next((w for w in live if w.index == idx), None)
                if first is None:  # no page made this session: building it would bypass the page slots
                    self._refuse(conn, 403, "Forbidden", "This session is not known to the server: "
                                 "open the page again.", why="unknown session")
                    return
                self._opened(sid)
                self._hand_over(conn, head, [first] + [w for w in live if w is not first])
                return
        elif self._is_page(head):
            self._hold(conn, head, addr)
            return
        elif (sid := session_of_upload(head)) is not None:  # its session's worker (app.server.upload)
            for w in self.workers:
                self._drain(w)
            idx = self.sessions.get(sid, (None, ""))[0]
            turn = self._in_turn()
            first = next((w for w in turn if w.index == idx), None)
            if first is not None:  # (else a worker answers it: the upload handler's own refusal)
                turn = [first] + [w for w in turn if w is not first]
            self._hand_over(conn, head, turn)
            return
        self._hand_over(conn, head, self._in_turn())

    @staticmethod
    def _places(w: _Worker) -> int:
        """Pages worker ``w`` may have in flight now: :data:`PREPARED_PLACES` while it has a
        prepared page ready for each page it has not answered yet, else :data:`PAGES_PER_WORKER`."""
        unanswered = sum(1 for slot in w.building if slot.answered is None)
        return PREPARED_PLACES if w.prepared > unanswered else PAGES_PER_WORKER

    def _in_turn(self) -> list[_Worker]:
        """Live workers in turn, those not building a page first (a build holds a worker's event
        loop for about a second: ``/liveness`` and static files go to another meanwhile)."""
        live = self._live()
        if not live:
            return []
        self.next = (self.next + 1) % len(live)
        turn = live[self.next:] + live[:self.next]
        return sorted(turn, key=lambda w: any(slot.answered is None for slot in w.building))

    def _age_sent(self, now: float) -> None:
        """Pages sent :data:`UNSHOWN_AFTER` s ago and not shown count as never shown."""
        for addr in [a for a, q in self.sent.items() if now - q[0] > UNSHOWN_AFTER]:
            q = self.sent[addr]
            while q and now - q[0] > UNSHOWN_AFTER:
                q.popleft()
                self.unshown.setdefault(addr, collections.deque()).append(now)
            if not q:
                del self.sent[addr]

    def _bad(self, addr: str, now: float, at_least: int) -> bool:
        """Whether ``addr`` had at least ``at_least`` pages never shown in the last
        :data:`UNSHOWN_WINDOW` s, and more than it had shown meanwhile."""
        unshown = self._unshown_count(addr, now)
        if unshown < at_least:
            return False
        times = self.shown.get(addr, ())
        return unshown > sum(1 for t in times if now - t <= UNSHOWN_WINDOW)

    def _unshown_count(self, addr: str, now: float) -> int:
        q = self.unshown.get(addr)
        if not q:
            return 0
        while q and now - q[0] > UNSHOWN_WINDOW:
            q.popleft()
        if not q:
            del self.unshown[addr]
            return 0
        return len(q)

    def _push_held(self, addr: str, conn: socket.socket, head: bytes, now: float) -> None:
        self.held.setdefault(addr, collections.deque()).append((conn, head, now))
        self.n_held += 1
        self.held_fds[conn.fileno()] = (addr, conn)
        self.hangups.register(conn.fileno(), select.EPOLLRDHUP)

    def _unhold(self, conn: socket.socket) -> None:
        self.held_fds.pop(conn.fileno(), None)
        self.n_held -= 1
        try:
            self.hangups.unregister(conn.fileno())
        except OSError:
            pass

    def _pop_held(self, addr: str) -> tuple[socket.socket, bytes, float]:
        q = self.held[addr]
        item = q.popleft()
        if not q:
            del self.held[addr]
        self._unhold(item[0])
        return item

    def _hung_up(self) -> None:
        """Close the held connections whose clients have gone."""
        for fd, _ in self.hangups.poll(0):
            addr, conn = self.held_fds.get(fd, (None, None))
            if conn is None:
                continue
            q = self.held.get(addr, ())
            for i, item in enumerate(q):
                if item[0] is conn:
                    del q[i]
                    break
            if addr in self.held and not self.held[addr]:
                del self.held[addr]
            self._unhold(conn)
            self.counts["held, closed by client"] += 1
            conn.close()

    def _hold(self, conn: socket.socket, head: bytes, addr: str) -> None:
        now = time.monotonic()
        if self._bad(addr, now, UNSHOWN_LIMIT):
            self._refuse_unshown(conn, addr)
            return
        if self.n_held >= MAX_HELD or len(self.held.get(addr, ())) >= MAX_HELD_PER_ADDRESS:
            self._refuse(conn, 503, "Service Unavailable", "The server is busy opening other pages: "
                         "try again in a minute.", retry_after=60, why="held over the limit")
            return
        self._push_held(addr, conn, head, now)
        self._release_held()

    def _refuse_unshown(self, conn: socket.socket, addr: str) -> None:
        self._log(f"unshown {addr}", f"refusing page requests from {addr}: {UNSHOWN_LIMIT} of its pages "
                                     f"were sent and never shown within {UNSHOWN_WINDOW:.0f} s")
        self._refuse(conn, 429, "Too Many Requests", "Too many pages were opened from this address and "
                     "never shown: try again in a minute.", retry_after=int(UNSHOWN_WINDOW), why="unshown")

    def _expire_slots(self, now: float) -> None:
        """Free the places of pages sent :data:`ANSWERED_GRACE` s ago and not shown (still in
        flight for their address) or handed over :data:`PAGE_SLOT_TIMEOUT` s ago and never
        answered (counted as never shown)."""
        self._age_sent(now)
        for w in self.workers:
            if not w.building:
                continue
            keep = []
            for slot in w.building:
                if slot.answered is None and now - slot.handed >= PAGE_SLOT_TIMEOUT:
                    self.unshown.setdefault(slot.addr, collections.deque()).append(now)
                elif slot.answered is None or now - slot.answered < ANSWERED_GRACE:
                    keep.append(slot)
            w.building = keep

    def _expire_held(self, now: float) -> None:
        for addr in [a for a, q in self.held.items() if now - q[0][2] > HELD_TIMEOUT]:
            while addr in self.held and now - self.held[addr][0][2] > HELD_TIMEOUT:
                conn, _, _ = self._pop_held(addr)
                self._refuse(conn, 503, "Service Unavailable", "The server is busy opening other pages: "
                             "try again in a minute.", retry_after=60, why="held too long")

    def _next_address(self, now: float, places: int) -> str | None:
        """The address whose oldest held page goes next: the one with the fewest places in use
        (oldest first among equals), among those with fewer pages in flight (being built, or
        sent and not shown yet) than ``places`` (:data:`PAGES_PER_WORKER` until a page of it was
        shown), or than one in bad standing (:data:`BAD_STANDING`)."""
        in_use: collections.Counter = collections.Counter()
        building: collections.Counter = collections.Counter()
        for w in self.workers:
            for slot in w.building:
                in_use[slot.addr] += 1
                building[slot.addr] += slot.answered is None
        best, best_key = None, None
        for addr, q in self.held.items():
            if self._bad(addr, now, BAD_STANDING):
                limit = 1
            else:
                limit = places if addr in self.shown else PAGES_PER_WORKER
            if building[addr] + len(self.sent.get(addr, ())) >= limit:
                continue
            key = (in_use[addr], q[0][2])
            if best_key is None or key < best_key:
                best, best_key = addr, key
        return best

    def _release_held(self) -> None:
        """Hand over held page requests while a worker has room (see :meth:`_next_address`);
        those of an address past :data:`UNSHOWN_LIMIT` are refused at once."""
        now = time.monotonic()
        self._expire_slots(now)
        self._expire_held(now)
        for addr in [a for a in self.held if self._bad(a, now, UNSHOWN_LIMIT)]:
            while addr in self.held:
                self._refuse_unshown(self._pop_held(addr)[0], addr)
        while self.n_held:
            live = self._live()
            room = [w for w in live if len(w.building) < self._places(w)]
            if not room:
                return
            addr = self._next_address(now, sum(self._places(w) for w in live))
            if addr is None:
                return
            conn, head, _ = self._pop_held(addr)
            if self._bad(addr, now, UNSHOWN_LIMIT):
                self._refuse_unshown(conn, addr)
                continue
            self.next = (self.next + 1) % len(live)
            turn = [w for w in live[self.next:] + live[:self.next] if w in room]
            first = min(turn, key=lambda w: len(w.building))  # the least busy, in turn among equals
            first.building.append(_Slot(addr, now))
            self._hand_over(conn, head, [first] + [w for w in live if w is not first])

    def _hand_over(self, conn: socket.socket, head: bytes, workers: list[_Worker]) -> None:
        """Send the connection to the first of ``workers`` that takes it (with its peer's address;
        but a websocket's, marked to serve one request: :mod:`app.server.worker`)."""
        once = int(b"\r\nupgrade: websocket" not in head.lower())
        try:
            address = json.dumps([*conn.getpeername()[:2], once]).encode()
        except OSError:
            address = json.dumps(["", 0, once]).encode()
        for w in workers:
            try:
                socket.send_fds(w.chan, [address], [conn.fileno()])
                break
            except OSError:
                continue
        conn.close()

    def _refuse(self, conn: socket.socket, status: int, reason: str, text: str,
                retry_after: int | None = None, why: str = "refused") -> None:
        """Answer a request here (its headers read, so closing sends no reset) and close it."""
        self.counts[why] += 1
        body = text.encode()
        head = [f"HTTP/1.1 {status} {reason}", "Content-Type: text/plain; charset=utf-8",
                f"Content-Length: {len(body)}", "Cache-Control: no-store", "Connection: close"]
        if retry_after is not None:
            head.append(f"Retry-After: {retry_after}")
        try:
            conn.recv(MAX_HEADER_BYTES)
            conn.send(("\r\n".join(head) + "\r\n\r\n").encode() + body)
            conn.shutdown(socket.SHUT_WR)
        except OSError:
            pass
        conn.close()

    # -- the loop -----------------------------------------------------------------------------
    def _drain_wake(self) -> None:
        """Read the signal wakeup bytes (the handler has set whatever it sets)."""
        try:
            while self.wake.recv(4096):
                pass
        except (BlockingIOError, InterruptedError):
            pass

    def _timers(self, now: float) -> None:
        if self.capped_at is not None and now - self.capped_at > CAP_RECOVERY:  # no accept error lately
            self.max_pending = min(self.pending_cap, 2 * self.max_pending)
            self.capped_at = None if self.max_pending == self.pending_cap else now
        if self.accept_at is not None and now >= self.accept_at:
            self.accept_at = None
            self.sel.register(self.listener, selectors.EVENT_READ, ("listen", None))
        for index, t in list(self.respawn.items()):
            if now >= t:
                self._restart(index)
        self._repeek_due(now)
        self._expire_pending(now)

    def _select_timeout(self, now: float) -> float:
        t = 1.0
        if self.repeek:
            t = min(t, self.repeek[0][0] - now)
        if self.pending:
            t = min(t, next(iter(self.pending.values())).deadline - now)
        if self.n_held or any(w.building for w in self.workers):
            t = min(t, 0.05)
        if self.accept_at is not None:
            t = min(t, self.accept_at - now)
        return max(0.0, t)

    def serve_forever(self) -> None:
        """Route connections until SIGTERM/SIGINT (which set :attr:`stopping`)."""
        while not self.stopping:
            self._timers(time.monotonic())
            for key, _ in self.sel.select(self._select_timeout(time.monotonic())):
                kind, data = key.data
                if kind == "listen":
                    self._accept()
                elif kind == "worker":
                    if not self._drain(data):
                        self._lost(data)
                elif kind == "peek":
                    self._peek(key.fileobj)
                elif kind == "wake":
                    self._drain_wake()
                elif kind == "hangups":
                    self._hung_up()
            if self.n_held:
                self._release_held()
            else:
                self._expire_slots(time.monotonic())
        self.listener.close()


def run(address: str, port: int, n: int, worker_command: Sequence[str], announce, prefix: str = "",
        header_timeout: float = DEFAULT_PEEK_TIMEOUT, trusted: TrustedProxies | None = None) -> int:
    """Serve with ``n`` worker processes, each started as ``worker_command`` (a whole
    ``inscore dashboard`` command line, e.g. ``python -m app --num-procs 1 ...``), until
    SIGTERM/SIGINT; ``announce(port)`` prints the URL. ``header_timeout``: s a new connection
    may take to send its first request's headers; ``trusted``: ``--trusted-proxy``."""
    router = Router(address, port, n, worker_command, peek_timeout=header_timeout, prefix=prefix,
                    trusted=trusted)

    def stop(*_):
        router.stopping = True

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    signal.set_wakeup_fd(router._wake_w.fileno(), warn_on_full_buffer=False)
    fd = create_shared_file()  # inherited by the workers, with its name in the environment
    try:
        router.start_workers()
        announce(router.port)
        router.serve_forever()
    finally:
        router.stop_workers()
        os.close(fd)
    return 0


if os.name != "posix":  # pragma: no cover
    raise ImportError("app.server.router needs a POSIX system (socket.send_fds)")
