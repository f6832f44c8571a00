"""A browser tab without a browser: :class:`BokehClient` speaks the Bokeh websocket protocol.

It does what a browser tab does: it fetches the page (``GET /``), reads the session token out of
it, opens the websocket at ``/ws`` with the ``bokeh`` sub-protocol and that token, pulls the
document (``PULL-DOC-REQ``), and then sends changes as ``PATCH-DOC`` messages and waits for the
server's patches of plot data (``ColumnDataSource.data``). Every wait has a time limit.

The dashboard's sidebar is one component (:class:`app.page.controls.Sidebar`) whose attributes
are the fields of :data:`inscore.fields.FIELDS`: the client addresses a control by its field
name (:meth:`BokehClient.field`, :meth:`BokehClient.set_field`), with the value the field holds
(``h=1e-4``, not a slider's position).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import html
import json
import math
import re
import time
import urllib.parse
import uuid
from dataclasses import dataclass, field
from typing import Any

import websockets

from inscore.fields import FIELDS

from .server import http_get

__all__ = ["ALERT_WORDS", "DATA_KINDS", "BokehClient", "Message", "Model", "ProtocolError", "json_number",
           "page_token", "run"]

TOKEN_RE = re.compile(r'"token"\s*:\s*"([^"]+)"')
DATA_KINDS = {"ColumnDataChanged", "ColumnsStreamed", "ColumnsPatched"}
#: Words of the dashboard's alert sentences (a refused value, a failed run).
ALERT_WORDS = ("is not allowed", "could not be used", "The run failed", "not usable", "needs more memory")


def json_number(x: float):
    """``x`` as BokehJS puts a number on the wire (NaN and infinities are tagged objects)."""
    if math.isnan(x):
        return {"type": "number", "value": "nan"}
    if math.isinf(x):
        return {"type": "number", "value": "+inf" if x > 0 else "-inf"}
    return x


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


def page_token(body: bytes) -> str:
    """The session token a served page carries; :class:`ProtocolError` if it has none."""
    m = TOKEN_RE.search(body.decode("utf-8", "replace"))
    if not m:
        raise ProtocolError("no session token in the page")
    return m.group(1)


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
        return page_token(body)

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

    def sidebar(self) -> Model:
        """The data model of the dashboard's sidebar component: every field is one of its
        attributes (:class:`app.page.controls.Sidebar`)."""
        for m in self.models.values():
            if m.type.startswith("Sidebar") and "spec" in m.attributes:
                return m
        raise LookupError("no sidebar in the pulled document")

    def field(self, name: str) -> Any:
        """The value field ``name`` holds in the page (Bokeh sends only the attributes that differ
        from the default: the field's default until the server sends another)."""
        f = FIELDS[name]
        return self.sidebar().attributes.get(name, list(f.default) if f.kind == "range" else f.default)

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
        """Send ``PATCH-DOC`` setting ``attr = value`` for each of ``changes`` on the model
        ``model_id``, as sent (no check); (msgid, index of the next message)."""
        n = len(self.messages)
        events = [{"kind": "ModelChanged", "model": {"id": model_id}, "attr": k, "new": v}
                  for k, v in changes.items()]
        msgid = await self.send("PATCH-DOC", {"events": events})
        return msgid, n

    async def set_field(self, name: str, value: Any) -> tuple[str, int]:
        """Set field ``name`` of the sidebar to ``value`` as the page does when a control is
        released (one attribute of the sidebar's model); (msgid, index of the next message)."""
        side = self.sidebar()
        out = await self.patch(side.id, {name: value})
        side.attributes[name] = value
        return out

    async def change_and_wait_data(self, name: str, value: Any, timeout: float = 20.0,
                                   quiet: float = 0.15) -> float:
        """Set field ``name`` and wait for the data patches it causes; seconds from send to the
        last data patch of that burst (the burst ends after ``quiet`` s with no data patch)."""
        t0 = time.perf_counter()
        msgid, n = await self.set_field(name, value)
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
