"""Helpers of the deployment tests: start the real serve command, and a browser-equivalent
client that speaks the Bokeh websocket protocol.

:class:`ServerProcess` starts ``.venv/bin/inscore dashboard`` (the command the Docker image's
CMD runs) on a free loopback port, waits for ``/liveness`` and stops it by its PID.

:class:`BokehClient` does what a browser tab does, without a browser: it fetches the page
(``GET /``), reads the session token out of it, opens the websocket at ``/ws`` with the
``bokeh`` sub-protocol and that token, pulls the document (``PULL-DOC-REQ``), and then
sends widget changes as ``PATCH-DOC`` messages and waits for the server's patches of plot
data (``ColumnDataSource.data``). Every wait has a time limit.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import html
import http.cookiejar
import json
import math
import os
import random
import re
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import websockets

from inscore.fields import FIELDS

ROOT = Path(__file__).resolve().parents[1]
INSCORE = Path(sys.executable).with_name("inscore")
TOKEN_RE = re.compile(r'"token"\s*:\s*"([^"]+)"')
DATA_KINDS = {"ColumnDataChanged", "ColumnsStreamed", "ColumnsPatched"}
#: Bokeh widgets whose release sets ``value_throttled`` too (a browser sends both).
THROTTLED_TYPES = {"Slider", "RangeSlider", "DateSlider", "DateRangeSlider", "Spinner"}
#: The dashboard's sidebar is one component (app.page.controls.Sidebar): its controls are attributes
#: of one data model, named by field. The client shows each as a widget model of its own, id
#: ``ctl:<field>``, titled with the field's label, whose ``value`` is what the old slider held
#: (log10 of the value on a log scale): the tests drive it as before.
CONTROL_PREFIX = "ctl:"
#: Words of the dashboard's alert sentences (a refused value, a failed run).
ALERT_WORDS = ("is not allowed", "could not be used", "The run failed", "not usable", "needs more memory")


#: Flags of a test server for a test of one worker's behaviour (origin checks, compression,
#: bad input, the engine fault, the healthcheck): one process, so no router, and no pages
#: built ahead. A default server (one worker per core behind the router, 2 pages built ahead
#: each) costs ~9.5 core-s to start and sit 8 s idle on a 2-core machine, this one ~4 (2026-12-17).
#: The router's own paths (websocket routing by the token, page slots, a worker's exit when the
#: router dies) are tested on servers of the default processes: test_deploy_procs, test_deploy_load,
#: test_deploy_memory, the signed and password servers of test_deploy_security, the restart test
#: of test_deploy_faults and the browser tests' server; those that do not test the pool either
#: pass :data:`NO_PAGES_AHEAD` (a page built ahead costs ~1 core-s whether or not a session
#: takes it). The pool is tested by test_pool, test_deploy_load, test_deploy_memory and the
#: browser tests.
NO_PAGES_AHEAD = ("--prepared-pages", "0")
ONE_PROCESS = ("--num-procs", "1", *NO_PAGES_AHEAD)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def http_get(url: str, headers: dict | None = None, timeout: float = 10.0,
             opener: urllib.request.OpenerDirector | None = None) -> tuple[int, bytes]:
    """``GET url``: (status, body), also for error statuses; bounded by ``timeout``."""
    req = urllib.request.Request(url, headers=headers or {})
    try:
        with (opener.open if opener else urllib.request.urlopen)(req, timeout=timeout) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()


def json_number(x: float):
    """``x`` as BokehJS puts a number on the wire (NaN and infinities are tagged objects)."""
    if math.isnan(x):
        return {"type": "number", "value": "nan"}
    if math.isinf(x):
        return {"type": "number", "value": "+inf" if x > 0 else "-inf"}
    return x


def serve_module(repo: Path) -> str:
    """The module that runs checkout ``repo``'s dashboard server: ``app`` (``python -m app``),
    or ``app.server.serve`` in a checkout from before app's packages."""
    return "app" if (Path(repo) / "app" / "__main__.py").exists() else "app.server.serve"


class ServerProcess:
    """``inscore dashboard`` in a child process on 127.0.0.1; a context manager.

    ``env`` adds to (or, with value ``None``, removes from) the environment; ``args`` are
    extra flags. The server is started with ``--metrics`` so tests can read
    ``/inscore-metrics``. It is stopped by PID (SIGTERM, then SIGKILL after 10 s).
    ``repo`` serves another checkout's ``app`` and ``inscore`` (``python -m app``, or
    ``python -m app.server.serve`` in a checkout from before app's packages, with that directory first
    on ``PYTHONPATH``), e.g. a ``git worktree`` of an older commit for before/after figures.

    ``prepared`` is the pages each worker keeps built ahead (``INSCORE_PREPARED_PAGES``, unless
    ``env`` or ``--prepared-pages`` says otherwise); ``None``: the server's default (20). A test
    server keeps 2 by default: a prepared page costs a page's CPU (~1 s) whether or not a
    session takes it, and a server that sits idle between a test's steps would otherwise build
    40 pages nobody opens, taking the cores from the test's own browser and clients.
    """

    def __init__(self, *args: str, env: dict | None = None, port: int | None = None,
                 metrics: bool = True, startup_timeout: float = 240.0, repo: Path | str | None = None,
                 prepared: int | None = 2):
        self.port = port or free_port()
        self.args = list(args)
        self.repo = Path(repo).resolve() if repo is not None else None
        self.metrics = metrics
        self.env = dict(os.environ)
        for k in ("BOKEH_SECRET_KEY", "INSCORE_PASSWORD", "INSCORE_COOKIE_SECRET",
                  "INSCORE_ALLOW_WEBSOCKET_ORIGIN", "BOKEH_SIGN_SESSIONS"):
            self.env.pop(k, None)
        for k, v in (env or {}).items():
            if v is None:
                self.env.pop(k, None)
            else:
                self.env[k] = str(v)
        self.env["PYTHONUNBUFFERED"] = "1"
        if prepared is not None and "--prepared-pages" not in self.args:
            self.env.setdefault("INSCORE_PREPARED_PAGES", str(prepared))
        if self.repo is not None:
            self.env["PYTHONPATH"] = os.pathsep.join([str(self.repo), self.env.get("PYTHONPATH", "")]).rstrip(
                os.pathsep)
        self.startup_timeout = startup_timeout
        self.proc: subprocess.Popen | None = None
        self.log_path = Path(os.environ.get("TMPDIR", "/tmp")) / f"inscore-serve-{uuid.uuid4().hex[:8]}.log"

    @property
    def url(self) -> str:
        """The page's URL."""
        return f"http://127.0.0.1:{self.port}/"

    def start(self) -> ServerProcess:
        """Start the server and wait (bounded) until ``/liveness`` answers."""
        serve = [str(INSCORE), "dashboard"] if self.repo is None else [sys.executable, "-m",
                                                                     serve_module(self.repo)]
        cmd = [*serve, "--port", str(self.port), "--address", "127.0.0.1", *self.args]
        if self.metrics:
            cmd.append("--metrics")
        self._log = open(self.log_path, "wb")  # closed in stop()
        self.proc = subprocess.Popen(cmd, cwd=self.repo or ROOT, env=self.env, stdout=self._log,
                                     stderr=subprocess.STDOUT)
        deadline = time.monotonic() + self.startup_timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}:\n{self.log()}")
            try:
                if http_get(self.url + "liveness", timeout=2)[0] == 200:
                    return self
            except OSError:
                pass
            time.sleep(0.2)
        self.stop()
        raise RuntimeError(f"server did not answer /liveness in {self.startup_timeout} s:\n{self.log()}")

    def stop(self) -> None:
        """Stop the server by its PID (SIGTERM, then SIGKILL after 10 s)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        if getattr(self, "_log", None) is not None:
            self._log.close()
            self._log = None
            self._kept_log = self.log()  # kept for the test's messages; the file goes
            if not os.environ.get("INSCORE_KEEP_TEST_LOGS"):  # set it to keep the files (debugging)
                self.log_path.unlink(missing_ok=True)

    def log(self) -> str:
        """What the server printed so far (after :meth:`stop`: all it printed)."""
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return getattr(self, "_kept_log", "")

    def alive(self) -> bool:
        """Whether the process still runs."""
        return self.proc is not None and self.proc.poll() is None

    def read_metrics(self, documents: bool = True) -> dict:
        """``/inscore-metrics``: sessions, documents (unless not ``documents``: the cheap
        snapshot, to poll), rss_bytes, prepared pages."""
        status, body = http_get(self.url + "inscore-metrics" + ("" if documents else "?documents=0"))
        assert status == 200, (status, body[:200])
        return json.loads(body)

    def __enter__(self) -> ServerProcess:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


@dataclass
class Model:
    """One Bokeh model of the pulled document."""

    id: str
    type: str
    attributes: dict = field(default_factory=dict)


@dataclass
class Message:
    """A received Bokeh protocol message and when it arrived (``time.perf_counter``)."""

    header: dict
    metadata: dict
    content: dict
    t: float

    @property
    def msgtype(self) -> str:
        """ACK, OK, ERROR, PATCH-DOC, PULL-DOC-REPLY, ..."""
        return self.header["msgtype"]


def _walk_models(obj, out: dict[str, Model]) -> None:
    """Every model definition (``{"type": "object", "name", "id", "attributes"}``) in ``obj``."""
    if isinstance(obj, dict):
        if obj.get("type") == "object" and "id" in obj and "name" in obj:
            m = out.setdefault(obj["id"], Model(obj["id"], obj["name"]))
            m.attributes.update(obj.get("attributes", {}))
        for v in obj.values():
            _walk_models(v, out)
    elif isinstance(obj, list):
        for v in obj:
            _walk_models(v, out)


class ProtocolError(AssertionError):
    """The server broke the protocol, refused the connection or sent a traceback."""


class BokehClient:
    """A browser tab without a browser (see the module docstring); use ``async with``."""

    def __init__(self, base_url: str, origin: str | None = None, cookies: dict | None = None,
                 token: str | None = None, timeout: float = 30.0, query: str = ""):
        self.base_url = base_url.rstrip("/") + "/"
        self.query = query.lstrip("?")  # the page's URL query (the link's parameters)
        u = urllib.parse.urlsplit(self.base_url)
        self.origin = origin if origin is not None else f"{u.scheme}://{u.netloc}"
        self.cookies = cookies or {}
        self.token = token
        self.timeout = timeout
        self.ws = None
        self.models: dict[str, Model] = {}
        self.messages: list[Message] = []
        self.errors: list[Message] = []
        self._new = asyncio.Event()
        self._reader: asyncio.Task | None = None
        self.closed_reason: str | None = None

    # -- connection ---------------------------------------------------------------------
    async def fetch_token(self) -> str:
        """GET the page (as the browser does: it creates the session) and read its token."""
        headers = {"Cookie": "; ".join(f"{k}={v}" for k, v in self.cookies.items())} if self.cookies else {}
        page = self.base_url + (f"?{self.query}" if self.query else "")
        status, body = await asyncio.to_thread(http_get, page, headers, self.timeout)
        if status != 200:
            raise ProtocolError(f"GET {page} -> {status}")
        m = TOKEN_RE.search(body.decode("utf-8", "replace"))
        if not m:
            raise ProtocolError("no session token in the page")
        return m.group(1)

    async def connect(self) -> BokehClient:
        """Fetch the token (unless given), open the websocket and wait for the ACK."""
        if self.token is None:
            self.token = await self.fetch_token()
        ws_url = self.base_url.replace("http", "ws", 1) + "ws"
        headers = {"Cookie": "; ".join(f"{k}={v}" for k, v in self.cookies.items())} if self.cookies else None
        self.ws = await asyncio.wait_for(websockets.connect(
            ws_url, subprotocols=["bokeh", self.token], origin=self.origin, additional_headers=headers,
            max_size=64 * 2**20, open_timeout=self.timeout, ping_interval=None), self.timeout)
        self._reader = asyncio.create_task(self._read_loop())
        await self.wait_for(lambda m: m.msgtype == "ACK", since=0)
        return self

    async def close(self) -> None:
        """Close the websocket (the server then ends the session after its lifetime)."""
        if self.ws is not None:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self.ws.close(), 5)
        if self._reader is not None:
            self._reader.cancel()
            with contextlib.suppress(BaseException):
                await self._reader

    async def __aenter__(self) -> BokehClient:
        await self.connect()
        return self

    async def __aexit__(self, *exc) -> None:
        await self.close()

    async def _recv_text(self) -> str:
        frame = await self.ws.recv()
        if not isinstance(frame, str):
            raise ProtocolError("expected a text frame")
        return frame

    async def _read_loop(self) -> None:
        try:
            while True:
                header = json.loads(await self._recv_text())
                metadata = json.loads(await self._recv_text())
                content = json.loads(await self._recv_text())
                for _ in range(header.get("num_buffers", 0)):
                    await self.ws.recv()  # buffer header (text)
                    await self.ws.recv()  # buffer payload (binary)
                msg = Message(header, metadata, content, time.perf_counter())
                if msg.msgtype == "ERROR":
                    self.errors.append(msg)
                if msg.msgtype in ("PULL-DOC-REPLY", "PATCH-DOC"):
                    _walk_models(content, self.models)
                if msg.msgtype == "PATCH-DOC":
                    for ev in content.get("events", []):
                        ref = ev.get("model")
                        known = isinstance(ref, dict) and ref.get("id") in self.models
                        if ev.get("kind") == "ModelChanged" and known:
                            self.models[ref["id"]].attributes[ev["attr"]] = ev.get("new")
                if msg.msgtype in ("PULL-DOC-REPLY", "PATCH-DOC"):
                    self._sync_controls()
                self.messages.append(msg)
                self._new.set()
        except websockets.ConnectionClosed as e:
            self.closed_reason = f"closed: {e}"
        except Exception as e:  # recorded: the waiters fail on it
            self.closed_reason = f"reader failed: {e!r}"
        finally:
            self._new.set()

    async def wait_for(self, pred, since: int, timeout: float | None = None) -> Message:
        """The first message from index ``since`` on for which ``pred(msg)``; bounded wait."""
        deadline = time.monotonic() + (timeout or self.timeout)
        i = since
        while True:
            while i < len(self.messages):
                if pred(self.messages[i]):
                    return self.messages[i]
                i += 1
            if self.closed_reason is not None:
                raise ProtocolError(f"connection {self.closed_reason} while waiting")
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("no matching message in time")
            self._new.clear()
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self._new.wait(), left)

    async def send(self, msgtype: str, content: dict, metadata: dict | None = None) -> str:
        """Send one protocol message; returns its msgid."""
        msgid = uuid.uuid4().hex
        await self.ws.send(json.dumps({"msgid": msgid, "msgtype": msgtype}))
        await self.ws.send(json.dumps(metadata or {}))
        await self.ws.send(json.dumps(content, allow_nan=False))
        return msgid

    async def pull(self, ready: bool = True) -> dict:
        """Pull the document (``PULL-DOC-REQ``); fills :attr:`models`; returns the doc JSON.

        With ``ready``, then announce ``document_ready`` as BokehJS does once it has rendered
        the page: Panel holds its in-place updates until a session's page says so.
        """
        n = len(self.messages)
        msgid = await self.send("PULL-DOC-REQ", {})
        reply = await self.wait_for(lambda m: m.header.get("reqid") == msgid, since=n)
        if reply.msgtype != "PULL-DOC-REPLY":
            raise ProtocolError(f"pull answered {reply.msgtype}: {reply.content}")
        if ready:
            await self.send_event("document_ready")
        return reply.content["doc"]

    async def send_event(self, name: str, model_id: str | None = None) -> str:
        """Send a Bokeh UI event (``MessageSent`` / ``bokeh_event``), e.g. ``document_ready``."""
        entries = [["model", {"id": model_id}]] if model_id else []
        event = {"type": "event", "name": name, "values": {"type": "map", "entries": entries}}
        return await self.send("PATCH-DOC", {"events": [
            {"kind": "MessageSent", "msg_type": "bokeh_event", "msg_data": event}]})

    # -- the document -------------------------------------------------------------------
    def find(self, type_: str | None = None, **attrs) -> list[Model]:
        """Models of the pulled document of type ``type_`` whose attributes equal ``attrs``."""
        return [m for m in self.models.values()
                if (type_ is None or m.type == type_)
                and all(m.attributes.get(k) == v for k, v in attrs.items())]

    def _sidebar(self) -> Model | None:
        """The data model of the dashboard's sidebar component (it holds every field)."""
        for m in self.models.values():
            if m.type.startswith("Sidebar") and "spec" in m.attributes:
                return m
        return None

    def _sync_controls(self) -> None:
        """Mirror the sidebar's field attributes into the ``ctl:<field>`` widget models."""
        side = self._sidebar()
        if side is None:
            return
        for name, f in FIELDS.items():  # Bokeh sends only the attributes that differ from the default
            v = side.attributes.get(name, list(f.default) if f.kind == "range" else f.default)
            if f.scale == "log" and f.kind == "float" and isinstance(v, (int, float)) and v > 0:
                v = round(math.log10(v), 4)
            m = self.models.setdefault(CONTROL_PREFIX + name, Model(
                CONTROL_PREFIX + name, "Slider" if f.kind in ("float", "range") else "Control",
                {"title": f.label, "_field": name, "_sidebar": side.id}))
            m.attributes["value"] = v

    def widget(self, title: str) -> Model:
        """The one widget model whose ``title`` (Panel's widget name) is ``title``."""
        found = [m for m in self.models.values() if m.attributes.get("title") == title]
        if len(found) != 1:
            titles = sorted({str(m.attributes["title"]) for m in self.models.values()
                             if isinstance(m.attributes.get("title"), str)})
            raise LookupError(f"{len(found)} widgets titled {title!r}; titles: {titles}")
        return found[0]

    @property
    def data_source_ids(self) -> set[str]:
        """Ids of the ColumnDataSources of the document."""
        return {m.id for m in self.models.values() if m.type == "ColumnDataSource"}

    def is_data_patch(self, msg: Message) -> bool:
        """Whether ``msg`` is a server patch of plot data."""
        if msg.msgtype != "PATCH-DOC":
            return False
        ids = self.data_source_ids
        for ev in msg.content.get("events", []):
            model = (ev.get("model") or {}).get("id") if isinstance(ev.get("model"), dict) else None
            if ev.get("kind") in DATA_KINDS or (ev.get("kind") == "ModelChanged" and ev.get("attr") == "data"
                                                 and model in ids):
                return True
        return False

    def texts_since(self, since: int) -> list[str]:
        """Every string the server patched into the page from message ``since`` on."""
        out: list[str] = []

        def strings(o):
            if isinstance(o, str):
                out.append(o)
            elif isinstance(o, dict):
                for v in o.values():
                    strings(v)
            elif isinstance(o, list):
                for v in o:
                    strings(v)

        for m in self.messages[since:]:
            if m.msgtype == "PATCH-DOC":
                for ev in m.content.get("events", []):
                    strings(ev.get("new"))
                    strings(ev.get("msg_data"))
        return [html.unescape(x) for x in out]

    def alerts_since(self, since: int) -> list[str]:
        """The page's error messages (the dashboard's alert) the server sent from ``since`` on."""
        return [t for t in self.texts_since(since) if any(w in t for w in ALERT_WORDS)]

    async def patch(self, model_id: str, changes: dict) -> tuple[str, int]:
        """Send ``PATCH-DOC`` setting ``attr = value`` on the model; (msgid, message index).
        A ``ctl:<field>`` control's ``value`` goes to the sidebar's attribute ``<field>`` (10^value
        on a log scale; anything not a number as sent); ``value_throttled`` is not sent."""
        ctl = self.models.get(model_id)
        if model_id.startswith(CONTROL_PREFIX) and ctl is not None:
            f = FIELDS[ctl.attributes["_field"]]
            v = changes.get("value")
            number = isinstance(v, (int, float)) and not isinstance(v, bool)
            if f.scale == "log" and f.kind == "float" and number:
                v = 10.0 ** v if v < 300 else float("inf")
                v = json_number(v) if not math.isfinite(v) else v
            model_id, changes = ctl.attributes["_sidebar"], {f.name: v}
        n = len(self.messages)
        events = [{"kind": "ModelChanged", "model": {"id": model_id}, "attr": k, "new": v}
                  for k, v in changes.items()]
        msgid = await self.send("PATCH-DOC", {"events": events})
        return msgid, n

    async def set_widget(self, title: str, value, throttled: bool = True) -> tuple[str, int]:
        """Set a widget's value as a slider release does (``value`` and ``value_throttled``)."""
        w = self.widget(title)
        changes = {"value": value}
        if throttled and (w.type in THROTTLED_TYPES or "value_throttled" in w.attributes):
            changes["value_throttled"] = value
        out = await self.patch(w.id, changes)
        w.attributes.update(changes)
        return out

    async def change_and_wait_data(self, title: str, value, timeout: float = 20.0,
                                   quiet: float = 0.15) -> float:
        """Set a widget and wait for the data patches it causes; seconds from send to the last
        data patch of that burst (the burst ends after ``quiet`` s with no data patch)."""
        t0 = time.perf_counter()
        msgid, n = await self.set_widget(title, value)
        first = await self.wait_for(self.is_data_patch, since=n, timeout=timeout)
        last = first
        idx = self.messages.index(first) + 1
        while True:
            try:
                nxt = await self.wait_for(self.is_data_patch, since=idx, timeout=quiet)
            except TimeoutError:
                break
            last = nxt
            idx = self.messages.index(nxt) + 1
            if last.t - t0 > timeout:
                break
        self.check_no_traceback()
        return last.t - t0

    async def reply_to(self, msgid: str, since: int, timeout: float = 10.0) -> Message:
        """The server's OK or ERROR for the message ``msgid``."""
        return await self.wait_for(lambda m: m.header.get("reqid") == msgid, since=since, timeout=timeout)

    def check_no_traceback(self) -> None:
        """Fail if any message the server sent carries a Python traceback."""
        for m in self.messages:
            blob = json.dumps(m.content)
            tb = m.msgtype == "ERROR" and m.content.get("traceback")
            if tb or "Traceback (most recent call last)" in blob:
                raise ProtocolError(f"a traceback reached the client: {blob[:500]}")


def percentile(xs, q: float) -> float:
    """The ``q``-th percentile (0..100) of ``xs`` (linear interpolation)."""
    s = sorted(xs)
    if not s:
        return float("nan")
    k = (len(s) - 1) * q / 100
    lo, hi = math.floor(k), math.ceil(k)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)


def login_cookies(base_url: str, password: str, user: str = "student") -> dict:
    """Log in on Panel's basic-auth page; the cookies a browser would then send."""
    jar = http.cookiejar.CookieJar()
    opener = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(jar))
    data = urllib.parse.urlencode({"username": user, "password": password}).encode()
    with opener.open(urllib.request.Request(base_url.rstrip("/") + "/login", data=data), timeout=10):
        pass
    return {c.name: c.value for c in jar}


def run(coro, timeout: float = 300.0):
    """Run ``coro`` on a new event loop with an overall time limit (on a thread of its own if
    this thread already runs a loop, e.g. while a sync Playwright is alive)."""
    async def bounded():
        return await asyncio.wait_for(coro, timeout)
    try:
        asyncio.get_running_loop()
    except RuntimeError:
        return asyncio.run(bounded())
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        return ex.submit(asyncio.run, bounded()).result()


# -- class scenarios (used by the tests and by benchmarks/deploy_load.py) -----------------------

#: Sliders a student moves in the load tests: widget title -> (low, high) of the widget's value
#: (these are log10 sliders; values kept where every combination is valid).
SLIDERS = {"r1 (m^2 s)": (-5.0, -1.0), "q1 (m^2/s^3)": (-5.0, -0.5), "T1 (s)": (-1.0, 1.0),
           "r2 (rad^2 s)": (-7.0, -2.0)}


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
                       log: StudentLog, sliders: dict = SLIDERS, timeout: float = 20.0) -> None:
    """``changes`` slider releases with random think time; each waits for its data patch."""
    for _ in range(changes):
        await asyncio.sleep(rng.uniform(*think))
        title = rng.choice(sorted(sliders))
        lo, hi = sliders[title]
        current = c.widget(title).attributes.get("value")
        value = current
        while value == current:
            value = round(rng.uniform(lo, hi), 2)
        n = len(c.messages)
        t0 = time.perf_counter()
        try:
            log.latencies.append(await c.change_and_wait_data(title, value, timeout=timeout))
            log.started.append(t0)
        except (TimeoutError, ProtocolError) as e:
            log.errors.append(f"{title}={value}: {e!r}")
            continue
        alerts = c.alerts_since(n)
        if alerts:
            log.errors.append(f"{title}={value}: alert {alerts[0][:200]}")
        errs = [m for m in c.messages[n:] if m.msgtype == "ERROR"]
        if errs:
            log.errors.append(f"{title}={value}: ERROR {errs[0].content}")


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


def stop_as_docker_does(server: ServerProcess) -> int:
    """``docker stop``: SIGTERM, then (not sent here) SIGKILL after its 10 s grace period. Returns
    the exit code, and asserts that the server exited within the grace period and that none of
    its workers (``app.server.router``) is left."""
    import psutil

    workers = [pid for pid, _ in worker_processes(server)]
    server.proc.send_signal(signal.SIGTERM)
    try:
        code = server.proc.wait(10)
    except subprocess.TimeoutExpired:
        raise AssertionError("the server did not exit within docker stop's 10 s after SIGTERM") from None
    assert [pid for pid in workers if psutil.pid_exists(pid)] == [], "workers left after SIGTERM"
    return code


def worker_processes(server: ServerProcess) -> list[tuple[int, int]]:
    """(pid, private loopback port) of each worker of a ``--num-procs N`` server (``app.server.router``)."""
    import psutil

    out = []
    for p in psutil.Process(server.proc.pid).children():
        ports = [c.laddr.port for c in p.net_connections("tcp") if c.status == psutil.CONN_LISTEN]
        if ports:
            out.append((p.pid, ports[0]))
    return sorted(out)


def connection_holder(server: ServerProcess, client: BokehClient) -> int | None:
    """The pid of the server process that holds ``client``'s websocket connection."""
    import psutil

    port = client.ws.local_address[1]
    root = psutil.Process(server.proc.pid)
    for p in [root, *root.children()]:
        if any(c.raddr and c.raddr.port == port for c in p.net_connections("tcp")):
            return p.pid
    return None
