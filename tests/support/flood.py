"""Floods of a class server, and what a real student sees meanwhile (tests/test_deploy_floods.py,
benchmarks/flood.py).

Every flood is loopback only and bounded in count and time. It runs in a thread of its own and
comes from :data:`FLOOD_ADDRESS`, another loopback address than the student's 127.0.0.1 (Linux
routes all of 127.0.0.0/8 to the loopback device): the router admits pages per client address,
as it would tell a disruptive machine from a classroom. The floods:

- :class:`IdleConnections`: connections that never send a byte, kept open (one the server
  closes is opened again);
- :class:`SlowHeaders`: connections that send a request's headers a byte a second;
- :class:`UnfinishedWebsockets`: websocket upgrades cut before the end of their headers, and
  complete ones naming a session no page created, never read;
- :class:`UnopenedPages`: page GETs at a fixed rate whose websocket never opens;
- :class:`StaticQueries`: a static file requested with a new query string each time;
- :class:`AcceptErrors`: the router's open-files limit lowered to just above what it holds, and
  idle connections past it, so that its ``accept`` fails with EMFILE;
- :class:`NoFlood`: nothing (the student's figures at rest, to compare with).

:func:`measure` runs one flood against a :class:`support.server.ServerProcess` while a
:class:`benchmarks.load.LivenessProbe` polls ``/liveness`` and a student opens pages in one tab
and moves a slider in another (:func:`student`), and returns a :class:`FloodFigures`:
``/liveness`` at its worst, the page-open and change times, and each server process's open files
and resident memory before and after (the memory read from the workers' ``/inscore-metrics``,
after a garbage collection).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import resource
import selectors
import socket
import threading
import time
from dataclasses import dataclass, field

from benchmarks.load import LivenessProbe, percentile

from .client import BokehClient, run
from .server import ServerProcess, http_get, worker_processes

__all__ = ["FLOOD_ADDRESS", "AcceptErrors", "Flood", "FloodFigures", "IdleConnections", "NoFlood",
           "SlowHeaders", "StaticQueries", "UnfinishedWebsockets", "UnopenedPages", "measure", "open_files",
           "process_levels", "server_pids", "student", "wait_for_prepared_pages"]

#: The source address of every flood (a loopback address; the student uses 127.0.0.1).
FLOOD_ADDRESS = "127.0.0.2"
MIB = 2**20


def _raise_own_limit() -> None:
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft < hard:
        resource.setrlimit(resource.RLIMIT_NOFILE, (hard, hard))


def open_files(pid: int) -> int:
    """File descriptors process ``pid`` has open (``/proc/PID/fd``)."""
    try:
        return len(os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return -1


def _vm_rss(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return -1


def server_pids(server: ServerProcess) -> list[int]:
    """The server's processes: the router (or the only process), then its workers."""
    import psutil

    root = psutil.Process(server.proc.pid)
    return [root.pid, *sorted(p.pid for p in root.children())]


def _worker_ports(server: ServerProcess) -> dict[int, int]:
    return dict(worker_processes(server))


def wait_for_prepared_pages(server: ServerProcess, ready: int, timeout: float = 60.0) -> bool:
    """Wait (bounded) until each worker has ``ready`` pages prepared ahead; whether they did."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        counts = []
        for port in _worker_ports(server).values():
            status, body = http_get(f"http://127.0.0.1:{port}/inscore-metrics?documents=0", timeout=10)
            counts.append(json.loads(body)["prepared"]["ready"] if status == 200 else 0)
        if counts and min(counts) >= ready:
            return True
        time.sleep(0.5)
    return False


def process_levels(server: ServerProcess, memory: bool = True) -> dict[int, dict]:
    """``{pid: {"fds", "rss", "documents", "sessions"}}`` of each server process. With ``memory``
    each worker's resident memory and documents come from its own ``/inscore-metrics`` (a
    garbage collection and the allocator's trim first); else, and for the router, ``/proc``."""
    ports = _worker_ports(server) if memory else {}
    out = {}
    for pid in server_pids(server):
        level = {"fds": open_files(pid), "rss": _vm_rss(pid), "documents": None, "sessions": None}
        if pid in ports:
            status, body = http_get(f"http://127.0.0.1:{ports[pid]}/inscore-metrics", timeout=30)
            if status == 200:
                m = json.loads(body)
                level.update(rss=m["rss_bytes"], documents=m["documents"], sessions=m["sessions"])
        out[pid] = level
    return out


class Flood(threading.Thread):
    """A flood against ``host:port`` from :data:`FLOOD_ADDRESS`, for at most ``duration`` s (or
    until :meth:`stop`). ``stats`` counts what happened."""

    kind = "flood"

    def __init__(self, host: str, port: int, duration: float = 10.0, source: str = FLOOD_ADDRESS):
        super().__init__(daemon=True, name=f"flood-{self.kind}")
        self.host, self.port, self.duration, self.source = host, port, duration, source
        self.stats: dict[str, float] = {}
        self._stop_event = threading.Event()
        self.error: BaseException | None = None
        self.t_end = 0.0

    def count(self, key: str, n: float = 1) -> None:
        self.stats[key] = self.stats.get(key, 0) + n

    @property
    def stopping(self) -> bool:
        return self._stop_event.is_set() or time.monotonic() >= self.t_end

    def connect(self, timeout: float = 5.0) -> socket.socket | None:
        """A new connection from the flood's address, non-blocking once connected; None if refused."""
        s = socket.socket()
        try:
            s.bind((self.source, 0))
            s.settimeout(timeout)
            s.connect((self.host, self.port))
            s.setblocking(False)
            return s
        except OSError:
            s.close()
            self.count("connect failed")
            return None

    def run(self) -> None:
        _raise_own_limit()
        self.t_end = time.monotonic() + self.duration
        try:
            self.flood()
        except BaseException as exc:  # recorded: measure() reports it
            self.error = exc

    def flood(self) -> None:  # pragma: no cover (each flood's own)
        raise NotImplementedError

    def stop(self, timeout: float = 30.0) -> None:
        self._stop_event.set()
        self.join(timeout)

    def wait(self, seconds: float) -> None:
        self._stop_event.wait(seconds)


class NoFlood(Flood):
    """Nothing: the student's figures on the server at rest, to compare with."""

    kind = "no flood"

    def flood(self) -> None:
        while not self.stopping:
            self.wait(0.1)


def _closed(s: socket.socket) -> bool:
    """Whether the server has closed ``s`` (EOF or reset; data it sent is read and dropped)."""
    try:
        while True:
            data = s.recv(65536)
            if not data:
                return True
    except (BlockingIOError, InterruptedError):
        return False
    except OSError:
        return True


class _HeldConnections(Flood):
    """Keeps ``count`` connections open, each sending :meth:`first` bytes once and then
    :meth:`more` every ``interval`` s; one the server closes is recorded (after how long) and
    opened again while the flood lasts (``reopen``, at most ``reopen_rate`` a second)."""

    interval = 1.0
    reopen = True
    reopen_rate = 200.0

    def __init__(self, host: str, port: int, count: int = 100, duration: float = 12.0, **kw):
        super().__init__(host, port, duration, **kw)
        self.n = count
        self.lifetimes: list[float] = []  # s from opening to the server closing it

    def first(self, i: int) -> bytes:
        return b""

    def more(self, i: int, k: int) -> bytes:
        return b""

    def flood(self) -> None:
        sel = selectors.DefaultSelector()
        conns: dict[socket.socket, list] = {}  # socket -> [index, opened at, bytes sent]

        def open_one(i: int) -> None:
            s = self.connect()
            if s is None:
                return
            try:
                if self.first(i):
                    s.send(self.first(i))
            except OSError:
                pass
            conns[s] = [i, time.monotonic(), 0]
            sel.register(s, selectors.EVENT_READ)
            self.count("opened")

        closed: list[int] = []  # indexes to open again
        try:
            for i in range(self.n):  # as fast as the server accepts them
                if self.stopping:
                    break
                open_one(i)
            next_tick = time.monotonic() + self.interval
            reopened_at = time.monotonic()
            while not self.stopping:
                for key, _ in sel.select(max(0.0, min(0.05, next_tick - time.monotonic()))):
                    s = key.fileobj
                    if _closed(s):
                        i, t0, _ = conns.pop(s)
                        sel.unregister(s)
                        s.close()
                        self.lifetimes.append(time.monotonic() - t0)
                        self.count("closed by server")
                        if self.reopen:
                            closed.append(i)
                budget = int((time.monotonic() - reopened_at) * self.reopen_rate)
                if closed and budget > 0:
                    reopened_at = time.monotonic()
                    for i in closed[:budget]:
                        open_one(i)
                    del closed[:budget]
                if time.monotonic() >= next_tick:
                    next_tick += self.interval
                    for s, st in list(conns.items()):
                        data = self.more(st[0], st[2])
                        if data:
                            try:
                                s.send(data)
                                st[2] += 1
                            except OSError:
                                pass
        finally:
            self.stats["open at the end"] = len(conns)
            for s in conns:
                s.close()
            sel.close()


class IdleConnections(_HeldConnections):
    """``count`` connections that send nothing (the server's header deadline closes them)."""

    kind = "idle connections"


class SlowHeaders(_HeldConnections):
    """``count`` connections sending a page request's headers a byte a second, never ending them."""

    kind = "slow headers"
    HEAD = b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUser-Agent: slow\r\nX-Slow: " + b"a" * 4000

    def first(self, i: int) -> bytes:
        return self.HEAD[:1]

    def more(self, i: int, k: int) -> bytes:
        return self.HEAD[k + 1:k + 2]


class UnfinishedWebsockets(_HeldConnections):
    """``count`` websocket upgrades: half cut before the end of their headers, half complete but
    naming a session that no page created (a token made here); none read the answer, and none
    is opened again once closed."""

    kind = "unfinished websockets"
    reopen = False

    def first(self, i: int) -> bytes:
        from bokeh.util.token import generate_jwt_token, generate_session_id

        token = generate_jwt_token(generate_session_id(signed=False), signed=False)
        req = (f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{self.port}\r\nUpgrade: websocket\r\n"
               f"Connection: Upgrade\r\nOrigin: http://127.0.0.1:{self.port}\r\n"
               f"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
               f"Sec-WebSocket-Protocol: bokeh, {token}\r\n").encode()
        return req if i % 2 else req + b"\r\n"


class UnopenedPages(Flood):
    """``rate`` page GETs a second (each on a new connection, its answer read), none of which
    opens its websocket. ``stats`` counts the answers by status."""

    kind = "unopened pages"

    def __init__(self, host: str, port: int, rate: float = 50.0, duration: float = 10.0, **kw):
        super().__init__(host, port, duration, **kw)
        self.rate = rate

    def flood(self) -> None:
        sel = selectors.DefaultSelector()
        live: dict[socket.socket, list] = {}  # socket -> [started, bytes]
        req = f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{self.port}\r\nConnection: close\r\n\r\n".encode()
        t0 = time.monotonic()
        sent = 0
        try:
            drain_until = float("inf")  # after the flood: 3 s more to read the answers under way
            while True:
                now = time.monotonic()
                if self.stopping:
                    drain_until = min(drain_until, now + 3.0)
                    if not live or now >= drain_until:
                        break
                while not self.stopping and sent < (now - t0) * self.rate:
                    sent += 1
                    s = self.connect()
                    if s is None:
                        continue
                    try:
                        s.send(req)
                    except OSError:
                        s.close()
                        continue
                    live[s] = [now, b""]
                    sel.register(s, selectors.EVENT_READ)
                    self.count("sent")
                for key, _ in sel.select(0.01):
                    s = key.fileobj
                    st = live[s]
                    done = False
                    try:
                        data = s.recv(65536)
                        st[1] = (st[1] + data)[:64]
                        done = not data
                    except (BlockingIOError, InterruptedError):
                        pass
                    except OSError:
                        done = True
                    if done or len(st[1]) >= 12:
                        head = st[1]
                        status = head[9:12].decode("ascii", "replace") if head[:5] == b"HTTP/" else "none"
                        self.count(f"status {status}")
                        sel.unregister(s)
                        s.close()
                        del live[s]
                for s, st in list(live.items()):
                    if time.monotonic() - st[0] > 10:
                        self.count("no answer in 10 s")
                        sel.unregister(s)
                        s.close()
                        del live[s]
        finally:
            for s in live:
                s.close()
            sel.close()


class StaticQueries(Flood):
    """``count`` GETs of the static file ``path`` (gzip accepted), each with a new query string,
    ``concurrency`` at a time. ``stats``: requests done and the slowest answer (s)."""

    kind = "static queries"

    def __init__(self, host: str, port: int, path: str = "/static/js/bokeh.min.js", count: int = 1000,
                 concurrency: int = 4, duration: float = 120.0, **kw):
        super().__init__(host, port, duration, **kw)
        self.path, self.n, self.concurrency = path, count, concurrency
        self.times: list[float] = []

    def flood(self) -> None:
        import http.client

        counter = iter(range(self.n))
        lock = threading.Lock()

        def worker() -> None:
            while not self.stopping:
                with lock:
                    i = next(counter, None)
                if i is None:
                    return
                t0 = time.perf_counter()
                try:
                    c = http.client.HTTPConnection(self.host, self.port, timeout=30,
                                                   source_address=(self.source, 0))
                    c.request("GET", f"{self.path}?flood={i}", headers={"Accept-Encoding": "gzip"})
                    r = c.getresponse()
                    r.read()
                    c.close()
                    with lock:
                        self.count(f"status {r.status}")
                        self.times.append(time.perf_counter() - t0)
                except OSError:
                    with lock:
                        self.count("failed")

        threads = [threading.Thread(target=worker, daemon=True) for _ in range(self.concurrency)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        if self.times:
            self.stats["slowest s"] = round(max(self.times), 3)
            self.stats["median s"] = round(percentile(self.times, 50), 4)


class AcceptErrors(_HeldConnections):
    """The router's (``pid``) soft open-files limit lowered to ``spare`` above what it has open,
    then ``count`` idle connections kept open past it: its ``accept`` fails (EMFILE) until it
    frees descriptors. The limit is put back at the end."""

    kind = "accept errors (EMFILE)"

    def __init__(self, host: str, port: int, pid: int, count: int = 150, spare: int = 40,
                 duration: float = 8.0, **kw):
        super().__init__(host, port, count=count, duration=duration, **kw)
        self.pid, self.spare = pid, spare
        self.interval = 0.5

    def flood(self) -> None:
        old = resource.prlimit(self.pid, resource.RLIMIT_NOFILE)
        limit = open_files(self.pid) + self.spare
        resource.prlimit(self.pid, resource.RLIMIT_NOFILE, (limit, old[1]))
        self.stats["router's limit"] = limit
        try:
            super().flood()
        finally:
            with contextlib.suppress(OSError):  # the router may have exited (the bug this provokes)
                resource.prlimit(self.pid, resource.RLIMIT_NOFILE, old)


@dataclass
class StudentLog:
    """What the real student measured during a flood."""

    page_open: list[float] = field(default_factory=list)  # s from the GET to the document pulled
    changes: list[float] = field(default_factory=list)  # s from a slider release to its data
    errors: list[str] = field(default_factory=list)


#: The r1 values the student cycles through (each differs from the one before and from the
#: page's own value, 1e-3).
_VALUES = tuple(10.0 ** e for e in (-2.2, -2.6, -1.8, -3.4, -2.4, -1.6))


async def _open_page(url: str, timeout: float) -> tuple[BokehClient, float]:
    t0 = time.perf_counter()
    c = BokehClient(url, timeout=timeout)
    try:
        await asyncio.wait_for(c.connect(), timeout)
        await asyncio.wait_for(c.pull(), timeout)
    except BaseException:
        await c.close()
        raise
    return c, time.perf_counter() - t0


async def student(url: str, seconds: float, page_every: float = 3.0, think: float = 0.3,
                  timeout: float = 20.0, done=None) -> StudentLog:
    """A student during ``seconds``, in two tabs: the first opens the page (GET, websocket, pull,
    ``document_ready``) and moves a slider every ``think`` s, each time waiting for its data;
    once it is open, the other opens the page every ``page_every`` s and closes it. Ends early
    (after 3 s at least) once ``done()`` is true."""
    log = StudentLog()
    t0 = time.monotonic()

    def going() -> bool:
        now = time.monotonic()
        return now < t0 + seconds and not (done is not None and now > t0 + 3 and done())

    opened = asyncio.Event()  # the slider's tab first, then the other: one page built at a time

    async def pages() -> None:
        await opened.wait()
        while going():
            t1 = time.monotonic()
            await asyncio.sleep(page_every / 2)
            try:
                c, dt = await _open_page(url, timeout)
                log.page_open.append(dt)
                await c.close()
            except Exception as exc:  # counted: the criteria fail on it
                log.errors.append(f"page: {type(exc).__name__}: {exc}"[:300])
            await asyncio.sleep(max(0.0, page_every - (time.monotonic() - t1)))

    async def slider() -> None:
        try:
            c, dt = await _open_page(url, timeout)
        except Exception as exc:
            log.errors.append(f"slider's page: {type(exc).__name__}: {exc}"[:300])
            return
        finally:
            opened.set()
        log.page_open.append(dt)
        try:
            k = 0
            while going():
                await asyncio.sleep(think)
                k += 1
                try:
                    log.changes.append(await c.change_and_wait_data("r1", _VALUES[k % len(_VALUES)],
                                                                    timeout=timeout))
                except Exception as exc:
                    log.errors.append(f"change: {type(exc).__name__}: {exc}"[:300])
                    return
        finally:
            await c.close()

    await asyncio.gather(slider(), pages())
    return log


@dataclass
class FloodFigures:
    """One flood's figures (see :func:`measure`)."""

    kind: str
    liveness_max: float
    liveness_failures: list[str]
    page_open: list[float]
    changes: list[float]
    errors: list[str]
    before: dict[int, dict]
    after: dict[int, dict]
    stats: dict
    seconds: float
    alive: bool

    @property
    def page_p95(self) -> float:
        return percentile(self.page_open, 95)

    @property
    def change_p95(self) -> float:
        return percentile(self.changes, 95)

    def fds(self, when: str) -> int:
        return sum(v["fds"] for v in getattr(self, when).values())

    def rss(self, when: str) -> int:
        return sum(v["rss"] for v in getattr(self, when).values())

    def line(self) -> str:
        return (f"{self.kind}: /liveness max {1e3 * self.liveness_max:.0f} ms, page open p95 "
                f"{self.page_p95:.2f} s (n={len(self.page_open)}), change p95 {1e3 * self.change_p95:.0f} ms "
                f"(n={len(self.changes)}), fds {self.fds('before')} -> {self.fds('after')}, RSS "
                f"{self.rss('before') / MIB:.0f} -> {self.rss('after') / MIB:.0f} MiB, "
                f"errors {len(self.errors)}; flood {self.stats}")


def _settle(server: ServerProcess, before: dict[int, dict], timeout: float, slack: int) -> dict[int, dict]:
    """Wait (bounded) until the server has closed what the flood opened and discarded the
    sessions it made; the levels then."""
    deadline = time.monotonic() + timeout
    base_fds = sum(v["fds"] for v in before.values())
    sessions = sum(v["sessions"] or 0 for v in before.values())
    while time.monotonic() < deadline and server.alive():
        now = process_levels(server, memory=False)
        if sum(v["fds"] for v in now.values()) <= base_fds + slack:
            ports = _worker_ports(server)
            open_sessions = 0
            for port in ports.values():
                status, body = http_get(f"http://127.0.0.1:{port}/inscore-metrics?documents=0", timeout=10)
                open_sessions += json.loads(body)["sessions"] if status == 200 else 0
            if open_sessions <= sessions:
                break
        time.sleep(0.5)
    return process_levels(server) if server.alive() else {}


def measure(server: ServerProcess, flood: Flood, seconds: float | None = None, settle_s: float = 40.0,
            fd_slack: int = 4) -> FloodFigures:
    """Run ``flood`` against ``server`` while ``/liveness`` is polled every 0.2 s and a student
    opens pages and moves a slider for ``seconds`` (default: the flood's duration) or until the
    flood is over; then wait (bounded by ``settle_s``) for the server's open files and sessions
    to come back."""
    seconds = flood.duration if seconds is None else seconds
    before = process_levels(server)
    t0 = time.perf_counter()
    with LivenessProbe(server.url, interval=0.2, max_s=seconds + 60) as probe:
        flood.start()
        time.sleep(min(1.0, seconds / 4))  # the flood under way before the student comes
        log = run(student(server.url, seconds - min(1.0, seconds / 4), done=lambda: not flood.is_alive()),
                  timeout=seconds + 120)
        flood.stop()
    elapsed = time.perf_counter() - t0
    if flood.error is not None:
        log.errors.append(f"the flood failed: {flood.error!r}")
    alive = server.alive()
    after = _settle(server, before, settle_s, fd_slack) if alive else {}
    lat = probe.between(t0 - 1.0)
    return FloodFigures(flood.kind, max(lat) if lat else float("inf"), probe.failures, log.page_open,
                        log.changes, log.errors, before, after, dict(flood.stats), elapsed, alive)
