"""The load harness of the benchmarks and the load tests: simulated students on a real server.

Everything runs against a :class:`support.server.ServerProcess` on 127.0.0.1 with
browser-equivalent :class:`support.client.BokehClient` students; every loop is bounded in
count and time.

- :func:`class_load`: N students connect (a few at a time), then all move controls with random
  think time (:func:`move_sliders`), each change waiting for its data patch: a
  :class:`StudentLog` of change-to-data latencies, connection times and errors;
- :func:`open_burst`: N pages opened at the same instant: a :class:`BurstLog`;
- :class:`LivenessProbe`: ``/liveness`` polled in a thread meanwhile;
- :func:`figures`, :func:`percentile`, :func:`server_cpu_seconds`, :func:`first_visit_bytes`:
  what the runs print.

Imported as ``benchmarks.load`` by the tests, :mod:`support.flood` and the benchmark scripts; it
needs the repository and ``tests/`` (for :mod:`support`) on ``sys.path``: pytest and
``tests/conftest.py`` put them there, the scripts insert them.
"""

from __future__ import annotations

import asyncio
import html
import math
import random
import re
import threading
import time
import urllib.parse
from dataclasses import dataclass, field

from support.client import BokehClient, ProtocolError
from support.server import http_get

__all__ = ["MOVES", "BurstLog", "LivenessProbe", "StudentLog", "class_load", "figures", "first_visit_bytes",
           "move_sliders", "open_burst", "open_student", "percentile", "server_cpu_seconds"]

#: The fields a student moves: name -> (low, high) of log10 of the value (log-scale controls;
#: every combination of these is a valid run).
MOVES = {"r1": (-5.0, -1.0), "q1": (-5.0, -0.5), "T1": (-1.0, 1.0), "r2": (-7.0, -2.0)}


def percentile(xs, q: float) -> float:
    """The ``q``-th percentile (0..100) of ``xs`` (linear interpolation)."""
    s = sorted(xs)
    if not s:
        return float("nan")
    k = (len(s) - 1) * q / 100
    lo, hi = math.floor(k), math.ceil(k)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)


class LivenessProbe:
    """GET ``/liveness`` every ``interval`` s in a thread (bounded: ``max_count``, ``max_s``)."""

    def __init__(self, url: str, interval: float = 0.1, max_count: int = 3000, max_s: float = 300.0):
        self.url, self.interval, self.max_count, self.max_s = url + "liveness", interval, max_count, max_s
        self.latencies: list[float] = []
        self.starts: list[float] = []  # time.perf_counter() of each request
        self.failures: list[str] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        t_end = time.monotonic() + self.max_s
        while not self._stop.is_set() and len(self.latencies) < self.max_count and time.monotonic() < t_end:
            t0 = time.perf_counter()
            self.starts.append(t0)
            try:
                status, _ = http_get(self.url, timeout=10)
                if status != 200:
                    self.failures.append(f"status {status}")
            except OSError as e:
                self.failures.append(repr(e))
            self.latencies.append(time.perf_counter() - t0)
            self._stop.wait(self.interval)

    def between(self, t0: float, t1: float = math.inf) -> list[float]:
        """Latencies of the requests started between ``t0`` and ``t1`` (perf_counter)."""
        return [lat for t, lat in zip(self.starts, self.latencies, strict=False) if t0 <= t < t1]

    def __enter__(self) -> LivenessProbe:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(15)


@dataclass
class StudentLog:
    """What the simulated students measured."""

    latencies: list[float] = field(default_factory=list)
    started: list[float] = field(default_factory=list)  # perf_counter at each change's start (as latencies)
    errors: list[str] = field(default_factory=list)
    connect: list[float] = field(default_factory=list)
    t_sliders: float = 0.0  # perf_counter when every student was connected and began to move


async def open_student(url: str, log: StudentLog) -> BokehClient:
    """A connected client with the document pulled; its connect time is logged."""
    t0 = time.perf_counter()
    c = BokehClient(url)
    await c.connect()
    await c.pull()
    log.connect.append(time.perf_counter() - t0)
    return c


async def move_sliders(c: BokehClient, rng: random.Random, changes: int, think: tuple[float, float],
                       log: StudentLog, moves: dict = MOVES, timeout: float = 20.0) -> None:
    """``changes`` releases of a control (a field of ``moves``, to a new value drawn
    log-uniformly) with random think time; each waits for its data patch."""
    for _ in range(changes):
        await asyncio.sleep(rng.uniform(*think))
        name = rng.choice(sorted(moves))
        lo, hi = moves[name]
        current = c.field(name)
        value = current
        while value == current:
            value = 10.0 ** round(rng.uniform(lo, hi), 2)
        n = len(c.messages)
        t0 = time.perf_counter()
        try:
            log.latencies.append(await c.change_and_wait_data(name, value, timeout=timeout))
            log.started.append(t0)
        except (TimeoutError, ProtocolError) as e:
            log.errors.append(f"{name}={value:g}: {e!r}")
            continue
        alerts = c.alerts_since(n)
        if alerts:
            log.errors.append(f"{name}={value:g}: alert {alerts[0][:200]}")
        errs = [m for m in c.messages[n:] if m.msgtype == "ERROR"]
        if errs:
            log.errors.append(f"{name}={value:g}: ERROR {errs[0].content}")


async def class_load(url: str, sessions: int = 30, changes: int = 10, think=(1.0, 4.0), seed: int = 1,
                     connect_concurrency: int = 6) -> StudentLog:
    """``sessions`` students: all connect (a few at a time), then all move sliders at once."""
    log = StudentLog()
    sem = asyncio.Semaphore(connect_concurrency)

    async def connect_one():
        async with sem:
            try:
                return await open_student(url, log)
            except Exception as e:  # counted as an error of the run
                log.errors.append(f"connect: {e!r}")
                return None

    clients = await asyncio.gather(*(connect_one() for _ in range(sessions)))
    log.t_sliders = time.perf_counter()
    try:
        await asyncio.gather(*(move_sliders(c, random.Random(seed * 1000 + i), changes, think, log)
                               for i, c in enumerate(clients) if c is not None))
        for c in clients:
            if c is not None:
                try:
                    c.check_no_traceback()
                except ProtocolError as e:
                    log.errors.append(str(e))
    finally:
        await asyncio.gather(*(c.close() for c in clients if c is not None))
    return log


def figures(name: str, xs: list[float]) -> str:
    """``name: n, p50, p95, max`` in ms."""
    if not xs:
        return f"{name}: no samples"
    return (f"{name}: n={len(xs)} p50={1e3 * percentile(xs, 50):.0f} ms "
            f"p95={1e3 * percentile(xs, 95):.0f} ms max={1e3 * max(xs):.0f} ms")


# -- a class opening the link at once (tests/test_deploy_load.py, benchmarks/page_cost.py) -----

@dataclass
class BurstLog:
    """What ``pages`` clients opening the page at the same instant measured."""

    times: list[float] = field(default_factory=list)  # s from the start to document_ready sent
    errors: list[str] = field(default_factory=list)  # errors and time-outs, one line each
    t0: float = 0.0  # perf_counter of the start
    t1: float = 0.0  # perf_counter when the last client finished


async def open_burst(url: str, pages: int = 30, timeout: float = 30.0) -> BurstLog:
    """``pages`` Bokeh-protocol clients released at the same instant: each GETs the page, opens
    the websocket, pulls the document and sends ``document_ready``; bounded by ``timeout`` each.
    The clients are closed at the end."""
    log = BurstLog()
    gate = asyncio.Event()
    clients: list[BokehClient] = []

    async def one(i: int) -> None:
        c = BokehClient(url, timeout=timeout)
        clients.append(c)
        await gate.wait()
        try:
            await asyncio.wait_for(c.connect(), timeout)
            await asyncio.wait_for(c.pull(), max(0.1, timeout - (time.perf_counter() - log.t0)))
            log.times.append(time.perf_counter() - log.t0)
            c.check_no_traceback()
        except TimeoutError:
            log.errors.append(f"page {i}: time-out after {time.perf_counter() - log.t0:.1f} s")
        except Exception as e:  # counted: the burst must have none
            log.errors.append(f"page {i}: {e!r}"[:300])

    tasks = [asyncio.create_task(one(i)) for i in range(pages)]
    await asyncio.sleep(0.05)  # every client waits at the gate
    log.t0 = time.perf_counter()
    gate.set()
    try:
        await asyncio.gather(*tasks)
    finally:
        log.t1 = time.perf_counter()
        await asyncio.gather(*(c.close() for c in clients))
    return log


def server_cpu_seconds(pid: int) -> float:
    """CPU seconds (user + system) used so far by process ``pid`` and its children (workers)."""
    import psutil

    try:
        root = psutil.Process(pid)
        procs = [root, *root.children(recursive=True)]
    except psutil.NoSuchProcess:
        return float("nan")
    total = 0.0
    for p in procs:
        try:
            t = p.cpu_times()
            total += t.user + t.system
        except psutil.NoSuchProcess:
            pass
    return total


_ASSET_RE = re.compile(r'''(?:src|href)\s*=\s*["']([^"']+\.(?:js|css)(?:\?[^"']*)?)["']''')
_CSS_RE = re.compile(r'''["']([^"'\s]+\.css(?:\?[^"'\s]*)?)["']''')


def first_visit_bytes(url: str, gzip: bool, doc_json: str = "") -> tuple[int, dict[str, int]]:
    """Bytes on the wire of a first visit: the page and every JS/CSS file it names, plus the CSS
    files the pulled document names (``doc_json``); with ``gzip``, sent ``Accept-Encoding: gzip``.
    Returns (total, {path: bytes})."""
    headers = {"Accept-Encoding": "gzip"} if gzip else {"Accept-Encoding": "identity"}
    status, page = http_get(url, headers=headers, timeout=30)
    assert status == 200, status
    if page[:2] == b"\x1f\x8b":
        import gzip as gz

        text = gz.decompress(page).decode("utf-8", "replace")
    else:
        text = page.decode("utf-8", "replace")
    assets = dict.fromkeys(_ASSET_RE.findall(text))
    assets.update(dict.fromkeys(a for a in _CSS_RE.findall(doc_json) if not a.startswith("data:")))
    sizes = {"(page)": len(page)}
    for a in assets:
        full = urllib.parse.urljoin(url, html.unescape(a))
        if urllib.parse.urlsplit(full).netloc != urllib.parse.urlsplit(url).netloc:
            continue  # the dashboard fetches nothing from outside; ignore such a name if any
        st, body = http_get(full, headers=headers, timeout=30)
        if st == 200:
            sizes[urllib.parse.urlsplit(full).path] = len(body)
    return sum(sizes.values()), sizes
