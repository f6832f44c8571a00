"""Bokeh's server sessions and Panel's patch path: the HTTP server, tracebacks kept from clients,
and two fixes of changes a page could lose (a change before ``document_ready``, a patch left
queued). Part of :mod:`app.server.internals`.

Each patch is applied only where :func:`app.server.internals.base.patch_enabled` says so (the
versions it was verified against, :data:`~app.server.internals.base.CHECKED_AGAINST`)."""

from __future__ import annotations

import logging
from typing import Any

from .base import InternalsChanged, apply_patch

__all__ = ["REFUSED_TEXT", "STRANDED_SENT", "check", "connected_from_the_pull",
           "hide_tracebacks_from_clients", "http_server", "send_stranded_patches"]

log = logging.getLogger(__name__)

#: The sentence a client gets instead of Bokeh's ERROR text and traceback.
REFUSED_TEXT = "The server refused this change: the value is not valid for this control."


def http_server(server) -> Any:
    """The ``tornado.httpserver.HTTPServer`` of a Bokeh ``Server``.

    Internal: ``bokeh.server.server.BaseServer._http`` (set in ``BaseServer.__init__``).
    The multi-process router (:mod:`app.server.router`) hands accepted connections to it with the
    public ``HTTPServer.handle_stream``.
    """
    from tornado.httpserver import HTTPServer

    http = getattr(server, "_http", None)
    if not isinstance(http, HTTPServer):
        raise InternalsChanged("bokeh.server.server.BaseServer._http is no longer the HTTPServer")
    return http


def hide_tracebacks_from_clients() -> None:
    """Keep Python tracebacks in the server log, out of the browser.

    Bokeh answers a websocket message it cannot apply (e.g. a slider value of the wrong type)
    with an ERROR message whose content carries the server's traceback; it has no setting to
    turn that off. Internal: wraps ``bokeh.server.connection.ServerConnection.error`` (a
    public method of a class Bokeh documents as internal) so the content is one sentence.
    Idempotent; patch ``tracebacks`` (not applied on versions it was not verified on: the
    browser then gets Bokeh's text, and the page works as before).
    """
    apply_patch("tracebacks", _hide_tracebacks)


def _hide_tracebacks() -> None:
    from bokeh.server.connection import ServerConnection

    original = getattr(ServerConnection, "error", None)
    if original is None:
        raise InternalsChanged("bokeh.server.connection.ServerConnection.error is gone")
    if getattr(original, "_inscore_safe", False):
        return

    def error(self, message, text):
        msg = original(self, message, text)
        msg.content = {"text": REFUSED_TEXT, "traceback": None}
        return msg

    error._inscore_safe = True
    error.__wrapped__ = original
    ServerConnection.error = error


def connected_from_the_pull() -> None:
    """Send every change made after a page has pulled its document, even before Panel has
    processed that page's ``document_ready``.

    Panel 1.9 counts a session as connected (``panel.io.state._connected[doc]``) only once it
    has processed the page's ``document_ready`` (``state._on_load``). A ``hold()`` that ends
    before then drops the held model changes, on the premise that the whole document will be
    serialized when the session connects. But the browser has already pulled it: a first run
    drawn between the pull and ``document_ready`` (a busy server, a slow browser) is never
    sent, and a page that never says ``document_ready`` loses every change
    (``tests/test_deploy_load.py`` checks both). Panel 1.10 keeps such changes itself
    (``panel.io.document._client_has_document``): patch ``pull_connects`` is for Panel 1.9.
    Internal: re-wraps ``bokeh.server.session.ServerSession._handle_pull`` (its
    ``__wrapped__`` under Bokeh's ``_needs_document_lock``) so that, inside the document's lock
    and before the document is serialized, Panel's ``state._connected[doc]`` is set: from then
    on a change is sent as a patch (at worst one the page's pulled state already holds).
    Idempotent.
    """
    apply_patch("pull_connects", _connected_from_the_pull)


def _connected_from_the_pull() -> None:
    from bokeh.server import session as bokeh_session
    from panel.io.state import state

    cls = bokeh_session.ServerSession
    current = getattr(cls, "_handle_pull", None)
    if getattr(current, "_inscore_connected", False):
        return
    inner = getattr(current, "__wrapped__", None)
    lock = getattr(bokeh_session, "_needs_document_lock", None)
    connected = getattr(type(state), "_connected", None)
    if inner is None or lock is None or connected is None:
        raise InternalsChanged("bokeh ServerSession._handle_pull.__wrapped__ / _needs_document_lock or "
                               "panel state._connected are gone")

    def _handle_pull(self, message, connection):
        state._connected[self.document] = True
        return inner(self, message, connection)

    wrapped = lock(_handle_pull)
    wrapped._inscore_connected = True
    cls._handle_pull = wrapped


#: Patches :func:`send_stranded_patches` found waiting with no writer left, in this process.
STRANDED_SENT = [0]


def send_stranded_patches() -> None:
    """Never leave a page's patch unsent when two of Panel's socket writers overlap.

    When a socket is busy, Panel queues a session's patch (``panel.io.document._WRITE_MSGS``
    in Panel 1.9, ``_WRITE_EVENTS`` in 1.10), marks the document blocked (``_WRITE_BLOCK``) and
    starts a writer task (``_dispatch_msgs``), which returns at once if the document is not
    blocked. A writer that finishes deletes the block. A patch queued while an earlier writer
    was still awaiting its writes starts a second writer; if the first wakes up and deletes the
    block before the second runs (both on the event loop: the first's flush completed in the
    same loop turn), the second returns and the patch waits in the queue until the session's
    *next* change sends it: the student sees the slider move and no new plot, for a few
    changes in a class's hundreds under load.
    Internal: wraps ``panel.io.document._dispatch_msgs`` (looked up by name at each call) so
    that a writer finding queued patches and no block restores the block and writes them;
    :data:`STRANDED_SENT` counts those. Idempotent; patch ``stranded_writes``.
    """
    apply_patch("stranded_writes", _send_stranded_patches)


def _queued_writes():
    """Panel's queue of patches waiting for a writer (``_WRITE_EVENTS``, or 1.9's ``_WRITE_MSGS``)."""
    from panel.io import document as panel_document

    for name in ("_WRITE_EVENTS", "_WRITE_MSGS"):
        queued = getattr(panel_document, name, None)
        if queued is not None:
            return queued
    raise InternalsChanged("panel.io.document._WRITE_EVENTS / _WRITE_MSGS are gone")


def _send_stranded_patches() -> None:
    from panel.io import document as panel_document

    current = getattr(panel_document, "_dispatch_msgs", None)
    if getattr(current, "_inscore_stranded", False):
        return
    block = getattr(panel_document, "_WRITE_BLOCK", None)
    queued = _queued_writes()
    if not callable(current) or block is None:
        raise InternalsChanged("panel.io.document._dispatch_msgs / _WRITE_BLOCK are gone")

    async def _dispatch_msgs(doc):
        if doc not in block and queued.get(doc):
            block[doc] = True
            STRANDED_SENT[0] += 1
        await current(doc)

    _dispatch_msgs._inscore_stranded = True
    _dispatch_msgs.__wrapped__ = current
    panel_document._dispatch_msgs = _dispatch_msgs


def check() -> None:
    """Raise :class:`InternalsChanged` if an internal of this module is gone (checked on the
    classes' constructors and sources, without starting a server)."""
    import inspect

    from bokeh.server import session as bokeh_session
    from bokeh.server.connection import ServerConnection
    from bokeh.server.server import BaseServer
    from bokeh.server.session import ServerSession
    from panel.io import document as panel_document
    from panel.io.state import state

    for cls, attr in ((BaseServer, "_http"),):
        if f"self.{attr} =" not in inspect.getsource(cls.__init__):
            raise InternalsChanged(f"{cls.__module__}.{cls.__name__}.__init__ no longer sets {attr}")
    if not callable(getattr(ServerConnection, "error", None)):
        raise InternalsChanged("bokeh.server.connection.ServerConnection.error is gone")
    pull = getattr(ServerSession, "_handle_pull", None)
    needs_lock = getattr(bokeh_session, "_needs_document_lock", None)
    if getattr(pull, "__wrapped__", None) is None or not callable(needs_lock):
        raise InternalsChanged("bokeh ServerSession._handle_pull.__wrapped__ / _needs_document_lock are gone")
    if not hasattr(type(state), "_connected"):
        raise InternalsChanged("panel.io.state._state._connected is gone")
    for attr in ("_dispatch_msgs", "_WRITE_BLOCK", "schedule_write_events"):
        if not hasattr(panel_document, attr):
            raise InternalsChanged(f"panel.io.document.{attr} is gone")
    _queued_writes()
