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
- Each worker (:mod:`app.server.worker`) reports every session it creates as ``s <session id>``
  (``pn.state.on_session_created``, which runs before the page is written), and ``r`` once
  it serves.
- The router accepts a connection, peeks (``MSG_PEEK``) at its first request's headers and
  hands the socket itself to a worker (``socket.send_fds``), which serves it with Tornado's
  ``HTTPServer.handle_stream``. A websocket upgrade goes to the worker that created the
  session named in its Bokeh token (``bokeh.util.token.get_session_id``), and so does a
  recording's upload (its ``session`` query, :mod:`app.server.upload`); anything else
  (pages, static files, ``/liveness``) to the next worker in turn. TCP_NODELAY is set on
  every connection. The origin checks, size limits and signed sessions are the workers'
  own, unchanged: they see the client's own socket and headers.
- Pages are admitted a few at a time per worker (:data:`PAGES_PER_WORKER`): a worker's event
  loop builds a page's document in the GET and serializes it in the websocket's pull, and
  Tornado serves ready requests in turn, so 30 GETs taken at once make every one of the 30
  pulls wait for all 30 builds (everyone waits the whole burst, and the last ones time out).
  The router holds further page requests (oldest first) until one of the worker's pages is
  shown (``d``: its document was pulled and the page said ``document_ready``; not when the
  websocket opens, which would let the next build run ahead of that page's pull), or was
  answered with something else than the page (``p``: a redirect to the login, an error), or
  was sent (``g``) :data:`ANSWERED_GRACE` s ago without being shown (a tab closed at once),
  or :data:`PAGE_SLOT_TIMEOUT` passed: the first
  students get their page in a second or two, and no one waits longer than before.
- The workers share their last activity (a student's run or a new page) through a file the
  router makes (:mod:`app.server.activity`): a worker builds its prepared pages only when the
  whole server is quiet, not while another worker serves a student on the same cores.
- SIGTERM/SIGINT stop the workers and the router (exit 0). A worker that dies is started
  again (its open sessions are lost: their pages show the connection-lost banner); a
  worker notices the router's death (its socket pair closes) and exits.
"""

from __future__ import annotations

import collections
import json
import os
import selectors
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence

from .activity import ACTIVITY_FILE_ENV, create_shared_file
from .upload import session_of_upload

__all__ = ["DEFAULT_PEEK_TIMEOUT", "Router", "run"]

#: s a new connection may take to send its first request's headers before it is closed.
DEFAULT_PEEK_TIMEOUT = 10.0
MAX_HEADER_BYTES = 65536
#: Sessions remembered (a websocket follows its page within seconds; this is days of a class).
SESSION_MEMORY = 100_000
MAX_RESTARTS_PER_MINUTE = 5
#: Pages a worker builds at once (the next waits in the router): 2 keeps the worker busy while a
#: finished page's websocket is on its way.
PAGES_PER_WORKER = 2
#: s after its page was sent within which a page's websocket is expected; then its place is free.
ANSWERED_GRACE = 10.0
#: s after which a page that was never answered frees its place.
PAGE_SLOT_TIMEOUT = 60.0
#: Page requests the router holds at most; beyond that they go straight to a worker.
MAX_HELD = 2000


def _pop_oldest(building: list[list], answered: bool) -> None:
    """Free the place of a worker's oldest page that was (``answered``) or was not yet sent."""
    for i, slot in enumerate(building):
        if (slot[1] is not None) == answered:
            del building[i]
            return
    if building:
        del building[0]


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


class _Worker:
    def __init__(self, index: int, command: Sequence[str]):
        self.index = index
        parent, child = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self.chan = parent
        cmd = [*command, "--worker-fd", str(child.fileno())]
        fds = [child.fileno()]
        if (shared := os.environ.get(ACTIVITY_FILE_ENV, "")).startswith("/dev/fd/"):
            fds.append(int(shared.removeprefix("/dev/fd/")))  # the activity file (see :func:`run`)
        self.proc = subprocess.Popen(cmd, pass_fds=fds)
        child.close()
        self.chan.setblocking(False)
        self.ready = False
        self.building: list[list] = []  # [handed at, answered at or None] of its pages, oldest first


class Router:
    """The parent process of ``--num-procs N`` (see the module docstring); ``worker_command``
    is a worker's whole command line but its ``--worker-fd``."""

    def __init__(self, address: str, port: int, n: int, worker_command: Sequence[str],
                 peek_timeout: float = DEFAULT_PEEK_TIMEOUT, prefix: str = ""):
        self.n, self.worker_command, self.peek_timeout = n, list(worker_command), peek_timeout
        self.page_paths = {prefix.encode() + b"/"}
        self.held: collections.deque[tuple[socket.socket, bytes]] = collections.deque()
        family = socket.AF_INET6 if ":" in (address or "") else socket.AF_INET
        self.listener = socket.create_server((address or "0.0.0.0", port), family=family, backlog=1024)
        self.listener.setblocking(False)
        self.port = self.listener.getsockname()[1]
        self.sel = selectors.DefaultSelector()
        self.workers: list[_Worker] = []
        self.sessions: collections.OrderedDict[str, int] = collections.OrderedDict()
        self.pending: dict[socket.socket, float] = {}  # connection -> deadline of its headers
        self.later: dict[socket.socket, float] = {}  # connection -> when to peek again
        self.next = 0
        self.restarts: collections.deque[float] = collections.deque()
        self.stopping = False
        # A signal wakes the select at once (``run`` makes this the signal wakeup fd): the
        # handler only sets ``stopping``, and an interrupted select is retried (PEP 475), so
        # without it the router would notice a SIGTERM only at the select's next time-out.
        self.wake, self._wake_w = socket.socketpair()
        for end in (self.wake, self._wake_w):
            end.setblocking(False)
        self.sel.register(self.wake, selectors.EVENT_READ, ("wake", None))

    # -- workers ----------------------------------------------------------------------------
    def _spawn(self, index: int) -> _Worker:
        w = _Worker(index, self.worker_command)
        self.sel.register(w.chan, selectors.EVENT_READ, ("worker", w))
        return w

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
            if msg == b"r":
                w.ready = True
            elif msg == b"d":  # a page's document was pulled and shown (document_ready)
                _pop_oldest(w.building, answered=True)
            elif msg == b"p":  # a page request answered without a page
                _pop_oldest(w.building, answered=False)
            elif msg == b"g":  # a page sent: its websocket comes next
                for slot in w.building:
                    if slot[1] is None:
                        slot[1] = time.monotonic()
                        break
            elif msg.startswith(b"s "):
                self.sessions[msg[2:].decode("ascii", "replace")] = w.index
                while len(self.sessions) > SESSION_MEMORY:
                    self.sessions.popitem(last=False)

    def _lost(self, w: _Worker) -> None:
        self.sel.unregister(w.chan)
        w.chan.close()
        code = w.proc.wait()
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
        self.workers[w.index] = self._spawn(w.index)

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

    # -- connections ------------------------------------------------------------------------
    def _choose(self, head: bytes) -> list[_Worker]:
        """Workers to try, best first, for a connection whose first request is ``head``."""
        live = [w for w in self.workers if w.ready and w.proc.poll() is None]
        first = None
        upgrade = b"\r\nupgrade: websocket" in head.lower()
        sid = _session_of_upgrade(head) if upgrade else session_of_upload(head)
        if sid is not None:  # a websocket, or an upload (app.server.upload): its session's worker
            for w in self.workers:  # its report was written before the page it came with
                self._drain(w)
            idx = self.sessions.get(sid)
            first = next((w for w in live if w.index == idx), None)
        elif self._is_page(head) and live:  # the least busy worker, in turn among equals
            self.next = (self.next + 1) % len(live)
            turn = live[self.next:] + live[:self.next]
            first = min(turn, key=lambda w: len(w.building))
            first.building.append([time.monotonic(), None])
        if first is None and live:
            self.next = (self.next + 1) % len(live)
            first = live[self.next]
        return ([first] if first else []) + [w for w in live if w is not first]

    def _is_page(self, head: bytes) -> bool:
        method, _, rest = head.partition(b" ")
        path = rest.split(b" ", 1)[0].split(b"?", 1)[0]
        return method == b"GET" and path in self.page_paths

    def _admit(self, conn: socket.socket, head: bytes) -> None:
        """Hand a connection over now, or hold a page request until a worker has room."""
        if self._is_page(head) and len(self.held) < MAX_HELD:
            self._expire()
            live = [w for w in self.workers if w.ready and w.proc.poll() is None]
            if self.held or not any(len(w.building) < PAGES_PER_WORKER for w in live):
                self.held.append((conn, head))
                return
        self._hand_over(conn, head)

    def _expire(self) -> None:
        now = time.monotonic()
        for w in self.workers:
            w.building = [b for b in w.building if now - b[0] < PAGE_SLOT_TIMEOUT
                          and (b[1] is None or now - b[1] < ANSWERED_GRACE)]

    def _release_held(self) -> None:
        self._expire()
        live = [w for w in self.workers if w.ready and w.proc.poll() is None]
        while self.held and any(len(w.building) < PAGES_PER_WORKER for w in live):
            self._hand_over(*self.held.popleft())

    def _hand_over(self, conn: socket.socket, head: bytes) -> None:
        try:
            address = json.dumps(list(conn.getpeername()[:2])).encode()
        except OSError:
            address = b'["", 0]'
        for w in self._choose(head):
            try:
                socket.send_fds(w.chan, [address], [conn.fileno()])
                break
            except OSError:
                continue
        conn.close()

    def _peek(self, conn: socket.socket) -> None:
        try:
            head = conn.recv(MAX_HEADER_BYTES, socket.MSG_PEEK)
        except BlockingIOError:
            return
        except OSError:
            head = b""
        if not head:
            self._forget(conn)
            conn.close()
            return
        if b"\r\n\r\n" in head or len(head) >= MAX_HEADER_BYTES:
            self._forget(conn)
            self._admit(conn, head)
        elif time.monotonic() > self.pending[conn]:
            self._forget(conn)
            conn.close()
        else:  # headers not complete: look again shortly (the data stays readable meanwhile)
            self.sel.unregister(conn)
            self.later[conn] = time.monotonic() + 0.01

    def _forget(self, conn: socket.socket) -> None:
        self.pending.pop(conn, None)
        self.later.pop(conn, None)
        try:
            self.sel.unregister(conn)
        except KeyError:
            pass

    def _accept(self) -> None:
        for _ in range(64):
            try:
                conn, _addr = self.listener.accept()
            except BlockingIOError:
                return
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.pending[conn] = time.monotonic() + self.peek_timeout
            self.sel.register(conn, selectors.EVENT_READ, ("peek", None))

    def _drain_wake(self) -> None:
        """Read the signal wakeup bytes (the handler has set whatever it sets)."""
        try:
            while self.wake.recv(4096):
                pass
        except (BlockingIOError, InterruptedError):
            pass

    def serve_forever(self) -> None:
        """Route connections until SIGTERM/SIGINT (which set :attr:`stopping`)."""
        while not self.stopping:
            now = time.monotonic()
            for conn, t in list(self.later.items()):
                if now >= t:
                    del self.later[conn]
                    self.sel.register(conn, selectors.EVENT_READ, ("peek", None))
            for key, _ in self.sel.select(0.01 if self.later or self.held else 1.0):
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
            if self.held:
                self._release_held()
        self.listener.close()


def run(address: str, port: int, n: int, worker_command: Sequence[str], announce, prefix: str = "") -> int:
    """Serve with ``n`` worker processes, each started as ``worker_command`` (a whole
    ``inscore dashboard`` command line, e.g. ``python -m app --num-procs 1 ...``), until
    SIGTERM/SIGINT; ``announce(port)`` prints the URL."""
    router = Router(address, port, n, worker_command, prefix=prefix)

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
