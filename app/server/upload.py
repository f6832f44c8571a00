"""Uploads of recordings over HTTP: ``POST <prefix>/inscore-upload?session=ID&name=FILE``.

A page's websocket carries small messages only (``--websocket-max-message-size``), so a
recording of up to :data:`MAX_UPLOAD_BYTES` comes as the body of one streamed HTTP request
instead (Tornado's ``stream_request_body``: read chunk by chunk, never as one message):

- It is authorised by the page's own Bokeh session: ``session`` must be the id of a session
  this server process serves (``BokehTornado.get_session``), as the page's websocket is; a
  request from another origin (an ``Origin`` header that is not this host) is refused.
- Its size is refused early: a ``Content-Length`` over the limit is answered 413 before any
  of the body is read, and Tornado's own limit (``set_max_body_size``) closes a connection
  that sends more while streaming; a request without a length is answered 411.
- The bytes go to whatever the session's page registered with :func:`accept_uploads` (the
  Allan tab): this layer imports nothing of the page. The receiver runs on the event loop
  and must return at once with a sentence for the browser (the page parses and fits off the
  loop, on the engine's pool); no receiver is a 409.
- With several worker processes (:mod:`app.server.router`) a new connection of an upload
  goes to its session's worker (:func:`session_of_upload`), but a browser may send it on a
  connection it keeps open to another one: that worker reads the body, answers 421 and closes
  the connection, and the page's uploader sends it again (on another connection).

Every answer is one sentence of plain text (``text/plain``), which the page shows as text.
"""

from __future__ import annotations

import logging
import weakref
from collections.abc import Callable
from urllib.parse import parse_qs, urlsplit

__all__ = ["MAX_UPLOAD_BYTES", "UPLOAD_PATH", "Receiver", "accept_uploads", "receiver_of",
           "session_of_upload", "upload_handler"]

log = logging.getLogger(__name__)

#: The endpoint's path under the server's prefix.
UPLOAD_PATH = "/inscore-upload"
#: The largest upload (bytes): a still recording of hours (two sensors at 100 Hz: ~25 MB an hour).
MAX_UPLOAD_BYTES = 30_000_000
#: The longest file name kept (characters).
MAX_NAME = 200

#: ``receiver(name, data) -> sentence``: takes an upload's bytes on the event loop, returns at once.
Receiver = Callable[[str, bytes], str]

#: session document -> weak reference to its receiver (a bound method: the page keeps its view
#: alive; the registry never keeps a closed session's document or view alive).
_RECEIVERS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def accept_uploads(doc, receiver: Receiver) -> None:
    """Send the uploads of ``doc``'s session to ``receiver`` (a bound method, held weakly)."""
    _RECEIVERS[doc] = weakref.WeakMethod(receiver) if hasattr(receiver, "__self__") else (lambda: receiver)


def receiver_of(doc) -> Receiver | None:
    """The receiver registered for ``doc`` (``None``: none, or gone)."""
    ref = _RECEIVERS.get(doc)
    return ref() if ref is not None else None


def session_of_upload(head: bytes) -> str | None:
    """The ``session`` of a request's first line when it is a POST to :data:`UPLOAD_PATH` (the
    router sends such a connection to that session's worker)."""
    line = head.split(b"\r\n", 1)[0].decode("latin-1", errors="replace")
    parts = line.split(" ")
    if len(parts) < 2 or parts[0] != "POST":
        return None
    url = urlsplit(parts[1])
    if not url.path.endswith(UPLOAD_PATH):
        return None
    return (parse_qs(url.query).get("session") or [None])[0]


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB"


def upload_handler(max_bytes: int = MAX_UPLOAD_BYTES, several_processes: bool = False,
                   app_path: str = "/"):
    """The Tornado handler of :data:`UPLOAD_PATH` (see the module docstring) for the Bokeh
    application at ``app_path``; ``several_processes``: this process is one of the router's
    workers (an unknown session may be another worker's: 421, not 403)."""
    from bokeh.protocol.exceptions import ProtocolError
    from tornado.web import RequestHandler, stream_request_body

    @stream_request_body
    class UploadHandler(RequestHandler):
        """``POST ?session=ID&name=FILE`` with the file as the body."""

        _done = False

        def _refuse(self, status: int, sentence: str, close: bool = False) -> None:
            self._done = True
            self.set_status(status)
            if close:
                self.set_header("Connection", "close")
            self.finish(sentence)

        def prepare(self):
            self.set_header("Content-Type", "text/plain; charset=utf-8")
            self.set_header("Cache-Control", "no-store")
            self._buf = bytearray()
            self._misdirected = False
            self._receiver = None
            if self.request.method != "POST":
                self._refuse(405, "uploads are sent with POST.")
                return
            origin = self.request.headers.get("Origin")
            if origin and urlsplit(origin).netloc != self.request.host:
                self._refuse(403, "an upload from another site is refused.", close=True)
                return
            length = self.request.headers.get("Content-Length")
            if length is None:
                self._refuse(411, "the upload needs its length (a Content-Length header).", close=True)
                return
            try:
                size = int(length)
            except ValueError:
                self._refuse(400, "the upload's Content-Length is not a number.", close=True)
                return
            name = self.get_query_argument("name", "upload.csv")[:MAX_NAME] or "upload.csv"
            self._name = name
            if size > max_bytes:
                self._refuse(413, f"{name} has {_mb(size)}, over the upload limit of "
                                  f"{_mb(max_bytes)}: fit it with inscore fit-sensor instead.",
                             close=True)
                return
            self.request.connection.set_max_body_size(max_bytes)
            sid = self.get_query_argument("session", "")
            try:
                session = self.application.get_session(app_path, sid) if sid else None
            except (ProtocolError, ValueError):
                session = None
            if session is None:
                if several_processes and sid:
                    self._misdirected = True     # read the body, then 421: sent again elsewhere
                    return
                self._refuse(403, "this page's session is not known to the server (it may have "
                                  "closed): reload the page and upload again.", close=True)
                return
            self._receiver = receiver_of(session.document)
            if self._receiver is None:
                self._refuse(409, "this page takes no upload now: open the Allan deviation tab "
                                  "and upload there.", close=True)

        def data_received(self, chunk: bytes) -> None:
            if self._misdirected or self._done:
                return
            if len(self._buf) + len(chunk) > max_bytes:   # a body longer than its length said
                self._refuse(413, f"{self._name} is over the upload limit of {_mb(max_bytes)}.",
                             close=True)
                return
            self._buf += chunk

        def post(self):
            if self._done:
                return
            if self._misdirected:
                self._refuse(421, "this page's session is served by another process: sending "
                                  "again.", close=True)
                return
            data, self._buf = bytes(self._buf), bytearray()
            try:
                sentence = self._receiver(self._name, data)
            except Exception:  # the receiver's own sentences come back as text; anything else is logged
                log.exception("upload: the page could not take %s", self._name)
                self._refuse(500, f"{self._name} could not be taken by the page.")
                return
            self._done = True
            self.set_status(202)
            self.finish(sentence)

    return UploadHandler
