"""Every use of a library's private internals, in one place.

Bokeh, Panel and Tornado have no public API for the few things below; each function here
names the private attribute it uses, and :data:`CHECKED_AGAINST` the versions it was read
against. ``tests/test_internals.py`` exercises every one on the installed versions, so an
upgrade that removes or renames one fails that test loudly (and :func:`check` raises
:class:`InternalsChanged` naming it) instead of the dashboard silently losing the feature.

Where a public API exists it is used instead, and not listed here:

- open sessions: ``bokeh.server.server.BaseServer.get_sessions()`` (was
  ``server._tornado._applications``);
- stopping on SIGTERM: asyncio's ``loop.add_signal_handler`` on ``IOLoop.asyncio_loop`` (was
  Tornado's ``add_callback_from_signal``, deprecated in Tornado 6.4);
- a session's server object: ``BokehSessionContext.session`` (was ``session_context._session``);
- TCP_NODELAY: ``WebSocketHandler.set_nodelay`` once the handler is found (below), and
  ``socket.setsockopt`` on every connection the multi-process router hands over.

BokehJS internals the page patches in the browser are in ``app/internals.js`` (its text goes in
every dashboard page through :func:`bokehjs_patches`, and :func:`check` finds each name in the
installed ``bokeh.js``).
"""

from __future__ import annotations

import logging
import weakref
from typing import Any

__all__ = ["CHECKED_AGAINST", "InternalsChanged", "bokehjs_patches", "check", "connected_from_the_pull",
           "hide_tracebacks_from_clients", "http_server", "install_document_factory",
           "patch_css_as_the_page_will", "placeholder_session", "send_stranded_patches",
           "serialize_busy_events", "serialize_set_values_only", "serve_json_once", "session_websockets",
           "set_nodelay", "set_session_prefix", "skip_repeated_css_patch", "take_request_location",
           "visit_set_references_only"]

log = logging.getLogger(__name__)

#: The library versions every internal below was read against (``pip show``), and is tested on.
CHECKED_AGAINST = {"bokeh": "3.9.2", "panel": "1.9.4", "tornado": "6.6.2"}

#: The sentence a client gets instead of Bokeh's ERROR text and traceback.
REFUSED_TEXT = "The server refused this change: the value is not valid for this control."


class InternalsChanged(RuntimeError):
    """A private attribute this module relies on is gone: the library changed."""

    def __init__(self, what: str):
        versions = ", ".join(f"{k} {v}" for k, v in CHECKED_AGAINST.items())
        super().__init__(f"{what} (app/internals.py was checked against {versions}; read the new "
                         "version's source and update app/internals.py)")


def http_server(server) -> Any:
    """The ``tornado.httpserver.HTTPServer`` of a Bokeh ``Server``.

    Internal: ``bokeh.server.server.BaseServer._http`` (set in ``BaseServer.__init__``).
    The multi-process router (:mod:`app.router`) hands accepted connections to it with the
    public ``HTTPServer.handle_stream``.
    """
    from tornado.httpserver import HTTPServer

    http = getattr(server, "_http", None)
    if not isinstance(http, HTTPServer):
        raise InternalsChanged("bokeh.server.server.BaseServer._http is no longer the HTTPServer")
    return http


def session_websockets(session) -> list:
    """The Tornado ``WebSocketHandler`` of each connection subscribed to a Bokeh ``ServerSession``.

    Internals: ``ServerSession._subscribed_connections`` (a set of ``ServerConnection``) and
    ``ServerConnection._socket`` (its ``bokeh.server.views.ws.WSHandler``).
    """
    conns = getattr(session, "_subscribed_connections", None)
    if conns is None:
        raise InternalsChanged("bokeh.server.session.ServerSession._subscribed_connections is gone")
    out = []
    for conn in list(conns):
        sock = getattr(conn, "_socket", None)
        if sock is None:
            raise InternalsChanged("bokeh.server.connection.ServerConnection._socket is gone")
        out.append(sock)
    return out


def set_nodelay(doc) -> bool:
    """Switch off Nagle's algorithm on the websocket(s) of ``doc``'s session.

    Bokeh sends a patch as many small frames (header, metadata, content, one per buffer);
    with Nagle on, the last frames can wait for the browser's delayed ACK (~40 ms); Tornado
    documents ``WebSocketHandler.set_nodelay(True)`` as the cure. Returns whether a
    connection was found; a failure is logged and ignored (the page only loses those ms).
    """
    try:
        session = doc.session_context.session  # public: BokehSessionContext.session
        sockets = session_websockets(session)
        for ws in sockets:
            ws.set_nodelay(True)
        return bool(sockets)
    except Exception:
        log.debug("internals: could not set TCP_NODELAY", exc_info=True)
        return False


def hide_tracebacks_from_clients() -> None:
    """Keep Python tracebacks in the server log, out of the browser.

    Bokeh answers a websocket message it cannot apply (e.g. a slider value of the wrong type)
    with an ERROR message whose content carries the server's traceback; it has no setting to
    turn that off. Internal: wraps ``bokeh.server.connection.ServerConnection.error`` (a
    public method of a class Bokeh documents as internal) so the content is one sentence.
    Idempotent.
    """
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


_BUSY_METHODS = ("_add_busy_event", "_remove_busy_event", "_cleanup_busy_counter", "_update_busy_counter")


def _busy_state_class() -> type:
    """``type(panel.state)``, checked to have every method of :data:`_BUSY_METHODS`."""
    from panel.io.state import state

    cls = type(state)
    missing = [m for m in _BUSY_METHODS if not callable(getattr(cls, m, None))]
    if missing:
        raise InternalsChanged(f"panel.io.state._state.{missing[0]} is gone")
    return cls


def serialize_busy_events() -> None:
    """Make Panel's server-wide busy bookkeeping safe for its callback threads.

    With ``--num-threads``, Panel processes each session's change in a thread pool, and every
    change adds and removes an entry of ``state._busy_counter`` and sets the read-only
    ``state.busy`` inside ``param.edit_readonly(state)``. Those steps are not atomic: two
    sessions' changes at once lose entries (``state.busy`` then stays True for the entries'
    30 s time-out) or one thread's ``edit_readonly`` ends while the other writes, which raises
    "Read-only parameter 'busy' cannot be modified" and drops that student's change (the
    class-load test saw it once or twice per 300 changes with Panel's debounce off).
    Internal: wraps the ``panel.io.state._state`` methods in :data:`_BUSY_METHODS` with one
    re-entrant lock (the counter's watcher runs inside the add). Idempotent.
    """
    import threading

    cls = _busy_state_class()
    lock = getattr(cls, "_inscore_busy_lock", None) or threading.RLock()
    cls._inscore_busy_lock = lock

    def locked(original):
        def method(self, *args, **kwargs):
            with lock:
                return original(self, *args, **kwargs)
        method._inscore_locked = True
        method.__wrapped__ = original
        method.__name__ = original.__name__
        return method

    for name in _BUSY_METHODS:
        original = getattr(cls, name)
        if not getattr(original, "_inscore_locked", False):
            setattr(cls, name, locked(original))


def connected_from_the_pull() -> None:
    """Send every change made after a page has pulled its document, even before Panel has
    processed that page's ``document_ready``.

    Panel counts a session as connected (``panel.io.state._connected[doc]``) only once it has
    processed the page's ``document_ready`` (``state._on_load``), which with ``--num-threads``
    runs in its thread pool, behind whatever else is queued there. A ``hold()`` that ends
    before then drops the held model changes, on the premise that the whole document will be
    serialized when the session connects. But the browser has already pulled it: a student's
    first change, made while ``document_ready`` waited in a busy pool, was computed and drawn
    and never sent (the time-outs of ``tests/test_deploy_memory.py`` in CI; here
    a stress of 60 pages with a CPU hog lost 3 first changes; a page that never says
    ``document_ready`` lost every one: ``tests/test_deploy_load.py``).
    Internal: re-wraps ``bokeh.server.session.ServerSession._handle_pull`` (its
    ``__wrapped__`` under Bokeh's ``_needs_document_lock``) so that, inside the document's lock
    and before the document is serialized, Panel's ``state._connected[doc]`` is set: from then
    on a change is sent as a patch (at worst one the page's pulled state already holds).
    Idempotent.
    """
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

    When a socket is busy, Panel queues a session's patch (``panel.io.document._WRITE_MSGS``),
    marks the document blocked (``_WRITE_BLOCK``) and starts a writer task
    (``_dispatch_msgs``), which returns at once if the document is not blocked. A writer that
    finishes deletes the block. A patch queued while an earlier writer was still awaiting its
    writes starts a second writer; if the first deletes the block before the second runs, the
    second returns and the patch waits in the queue until the session's *next* change sends it.
    A student saw the slider move and no new plot (the class-load test under a parallel test
    run: 1 to 2 of 300 changes; a 30-student stress beside two CPU hogs: 5 of 900).
    Internal: wraps ``panel.io.document._dispatch_msgs`` (looked up by name at each call) so
    that a writer finding queued patches and no block restores the block and writes them;
    :data:`STRANDED_SENT` counts those. Idempotent.
    """
    from panel.io import document as panel_document

    current = getattr(panel_document, "_dispatch_msgs", None)
    if getattr(current, "_inscore_stranded", False):
        return
    block = getattr(panel_document, "_WRITE_BLOCK", None)
    queued = getattr(panel_document, "_WRITE_MSGS", None)
    if not callable(current) or block is None or queued is None:
        raise InternalsChanged("panel.io.document._dispatch_msgs / _WRITE_BLOCK / _WRITE_MSGS are gone")

    async def _dispatch_msgs(doc):
        if doc not in block and queued.get(doc):
            block[doc] = True
            STRANDED_SENT[0] += 1
        await current(doc)

    _dispatch_msgs._inscore_stranded = True
    _dispatch_msgs.__wrapped__ = current
    panel_document._dispatch_msgs = _dispatch_msgs


# ---------------------------------------------------------------- prepared pages (app.pool)
def install_document_factory(factory) -> None:
    """Make Bokeh's server take each new session's document from ``factory()``.

    Internal: ``bokeh.server.contexts.ApplicationContext.create_session_if_needed`` creates the
    document with the module-level name ``bokeh.server.contexts.Document`` (its only use as a
    constructor), then sets its session context and calls ``Application.initialize_document``.
    :mod:`app.pool` returns a document built ahead from ``factory`` (or a new empty one).
    ``factory=None`` puts Bokeh's own class back.
    """
    from bokeh.document import Document
    from bokeh.server import contexts

    current = getattr(contexts, "Document", None)
    if current is not Document and not getattr(current, "_inscore_factory", False):
        raise InternalsChanged("bokeh.server.contexts.Document is no longer bokeh's Document class")
    if factory is None:
        contexts.Document = Document
        return

    def document():
        return factory()

    document._inscore_factory = True
    contexts.Document = document


def placeholder_session(doc, server_context, session_id: str):
    """A session context for ``doc`` while it is built ahead, with a request for ``/`` with no
    query, cookies or headers, so the app builds it as a served page on the link's defaults.
    Bokeh replaces it with the real session's before :meth:`Application.initialize_document`.
    Returns it: the caller keeps it alive.

    Internals: ``Document._session_context`` (a weak reference, as Bokeh sets it),
    ``BokehSessionContext._request`` and ``bokeh.server.contexts._RequestProxy`` (as
    ``ApplicationContext.create_session_if_needed`` sets them).
    """
    import weakref

    from bokeh.server.contexts import BokehSessionContext, _RequestProxy
    from tornado.httputil import HTTPHeaders, HTTPServerRequest, RequestStartLine

    if not hasattr(doc, "_session_context"):
        raise InternalsChanged("bokeh.document.Document._session_context is gone")
    ctx = BokehSessionContext(session_id, server_context, doc)
    request = HTTPServerRequest(start_line=RequestStartLine("GET", "/", "HTTP/1.1"),
                                headers=HTTPHeaders({"Host": "localhost"}))
    ctx._request = _RequestProxy(request, arguments={}, cookies={}, headers={})
    doc._session_context = weakref.ref(ctx)
    return ctx


def set_session_prefix(application, doc) -> None:
    """Panel's per-session URL prefix (``--prefix``, a proxy's path) from ``doc``'s request.

    Internal: ``panel.io.application.Application._set_session_prefix`` (called by Panel's
    ``initialize_document``, which a prepared page skips).
    """
    fn = getattr(application, "_set_session_prefix", None)
    if fn is None:
        raise InternalsChanged("panel.io.application.Application._set_session_prefix is gone")
    fn(doc)


def take_request_location(location, request) -> None:
    """Set a Panel ``Location``'s values from a session's ``request`` without telling its
    Bokeh model (the browser sends its own URL when the page loads), so that a page built
    ahead reads its link's query and its serialized JSON stays valid.

    Uses ``panel.io.location.Location.from_request`` (public) for the values and
    ``panel.util.edit_readonly`` (Panel's helper for its read-only parameters).
    """
    import param
    from panel.io.location import Location
    from panel.util import edit_readonly

    values = {k: v for k, v in Location.from_request(request).param.values().items() if k != "name"}
    with edit_readonly(location), param.parameterized.discard_events(location):
        location.param.update(values)


#: Documents prepared ahead whose stylesheets point at this ``dist_url`` and which have not
#: changed since (:func:`serve_json_once` drops a document at its first change or pull).
_CSS_PATCHED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def patch_css_as_the_page_will(doc) -> None:
    """Do now, on a page built ahead, what Panel's page handler does to every document when it
    writes the page: point each stylesheet's URL at this server's ``static/extensions/panel``
    folder (``panel.io.server.server_html_page_for_session`` calls
    ``panel.io.resources.patch_model_css`` with ``dist_url`` from the session's
    ``state.rel_path``). Done twice with the same URL, the second changes nothing, so the
    JSON taken ahead stays valid; a page whose URL differs (another ``rel_path``) is changed
    by the handler and serialized afresh (:func:`serve_json_once`).
    """
    from panel.io.resources import LOCAL_DIST, patch_model_css
    from panel.io.state import set_curdoc, state

    with set_curdoc(doc):
        dist_url = f"{state.rel_path}/{LOCAL_DIST}" if state.rel_path else LOCAL_DIST
    for root in doc.roots:
        patch_model_css(root, dist_url=dist_url)
    _CSS_PATCHED[doc] = dist_url


def skip_repeated_css_patch() -> None:
    """Make Panel's page handler skip the stylesheet patch of a page prepared ahead
    (:func:`patch_css_as_the_page_will`) that has not changed since and asks for the same URL.

    Internal: the module global ``panel.io.server.patch_model_css``, which
    ``server_html_page_for_session`` calls for each root in every page's GET. The patch walks
    every model of the page to find its stylesheets (``Model.select``); done again on a page
    whose stylesheets it already set, it changes nothing but costs ~40 ms of the event loop
    a page on this 2-core machine (py-spy over a burst of 30 pages: 0.8-1.2 s per process, the
    largest part of a prepared page's GET). Any other page, or a changed one, is patched as
    before. Idempotent.
    """
    from panel.io import server

    original = getattr(server, "patch_model_css", None)
    if not callable(original):
        raise InternalsChanged("panel.io.server.patch_model_css is gone")
    if getattr(original, "inscore_skips_repeats", False):
        return

    def patch_model_css(root, dist_url) -> None:
        doc = root.document
        if doc is not None and _CSS_PATCHED.get(doc) == dist_url:
            return
        original(root, dist_url=dist_url)

    patch_model_css.inscore_skips_repeats = True
    server.patch_model_css = patch_model_css


def serve_json_once(doc, serialized, used=None) -> None:
    """Answer ``doc``'s first pull with ``serialized`` (``doc.to_json()`` taken ahead) if the
    document has not changed since; any change drops it. ``used(bool)`` is told, at that
    pull, whether it was.

    Internals: instance attributes over the public ``Document.to_json`` (which Bokeh's
    ``PULL-DOC-REPLY`` calls) and over ``doc.callbacks.trigger_on_change``, through which
    every change of a model, a column, a root or the title passes (``notify_change`` and the
    ``Document`` methods call it) before any hold: ``Document.on_change`` would not do, since
    Panel drops the events of a hold that ends before the session connects (they are in the
    document's state, which it expects to be serialized afresh).
    """
    from bokeh.document import Document
    from bokeh.document.events import DocumentPatchedEvent, MessageSentEvent

    callbacks = doc.callbacks
    original = getattr(callbacks, "trigger_on_change", None)
    if not callable(getattr(Document, "to_json", None)) or original is None:
        raise InternalsChanged("bokeh.document.Document.to_json / callbacks.trigger_on_change are gone")
    cache = [serialized]

    def trigger_on_change(event) -> None:
        if isinstance(event, DocumentPatchedEvent) and not isinstance(event, MessageSentEvent):
            cache.clear()  # the document's state changed (a message to send does not change it)
            _CSS_PATCHED.pop(doc, None)  # and may hold stylesheets not yet patched
        original(event)

    def to_json(*, deferred: bool = True):
        out = cache.pop() if cache and deferred else None
        cache.clear()
        if used is not None:
            used(out is not None)
        _CSS_PATCHED.pop(doc, None)
        doc.__dict__.pop("to_json", None)  # once: later pulls (a reconnect) serialize afresh
        callbacks.__dict__.pop("trigger_on_change", None)
        return out if out is not None else Document.to_json(doc, deferred=deferred)

    callbacks.trigger_on_change = trigger_on_change
    doc.to_json = to_json


def serialize_set_values_only() -> None:
    """Make Bokeh serialize a model without computing the default of every property it leaves
    out.

    ``HasProps.query_properties_with_values(include_defaults=False)``, which serializes every
    model a pull or a patch sends, gets the value of *every* property and only then drops those
    neither set nor an unstable default: Bokeh's comment there says it gets the value first only
    because "there's currently no reliable way of checking if a property is unset". Each such
    default is made afresh, copied and validated, for nothing. It was ~70 % of a tab switch's
    server time (py-spy, a 5-figure tab shown again) and of a page's pull (``doc.to_json()`` of
    the lab page: ~200 -> ~55 ms in-process). The replacement keeps the same result (same keys,
    same values, in the same order; ``tests/test_internals.py`` compares both on every model
    of a page) and the one thing the early read was for: a required property (no default) left
    unset still raises ``UnsetValueError``.
    Internal: replaces the method on ``bokeh.core.has_props.HasProps``; reads ``_property_values``,
    ``_unstable_default_values`` and ``Property._default``. ``include_defaults=True`` calls
    go to Bokeh's own. Idempotent.
    """
    from bokeh.core.has_props import HasProps
    from bokeh.core.property.singletons import Undefined
    from bokeh.core.property.wrappers import PropertyValueContainer

    original = HasProps.__dict__.get("query_properties_with_values")
    if original is None:
        raise InternalsChanged("bokeh.core.has_props.HasProps.query_properties_with_values is gone")
    if getattr(original, "inscore_set_values_only", False):
        return

    def query_properties_with_values(self, query, *, include_defaults: bool = True,
                                     include_undefined: bool = False) -> dict:
        if include_defaults:
            return original(self, query, include_defaults=True, include_undefined=include_undefined)
        selected = set(self._property_values) | set(self._unstable_default_values)
        themed = self.themed_values()
        themed_keys = set(themed) if themed is not None else set()
        selected |= themed_keys
        result = {}
        for key in self.properties(_with_props=True):
            descriptor = self.lookup(key)
            if not query(descriptor):
                continue
            if key not in selected:  # a default left out: read only a required one (it raises)
                if not include_undefined and descriptor.property._default is Undefined:
                    descriptor.get_value(self)
                continue
            value = descriptor.get_value(self)
            if key not in themed_keys and isinstance(value, PropertyValueContainer) \
                    and key in self._unstable_default_values:
                continue
            result[key] = value
        return result

    query_properties_with_values.inscore_set_values_only = True
    query_properties_with_values.__wrapped__ = original
    query_properties_with_values.__doc__ = original.__doc__
    HasProps.query_properties_with_values = query_properties_with_values


def visit_set_references_only() -> None:
    """Make Bokeh's walk of a model's references skip the properties that are unset and whose
    default is a scalar (``None``, a number, a string): a value that refers to no model.

    ``bokeh.model.util.visit_immediate_value_references`` reads every property that may hold a
    model (``getattr``), and an unset one has its default made afresh, copied and validated,
    only to be found to be ``None``. Bokeh walks the references at every ``Model.references()``:
    each document recompute, Panel's search for models with callbacks on every layout change
    (``Model.select``), a new page's build. With serialization it was most of what was left of
    a tab switch's server time. The replacement visits the same models in the same order
    (``tests/test_internals.py`` compares ``references()`` and ``collect_models`` on every
    model of a page with Bokeh's walk). Internal: replaces that module global, which
    ``collect_filtered_models`` and ``visit_value_and_its_immediate_references`` call; reads
    ``_property_values``, ``properties_with_refs()``, ``_overridden_defaults()`` and
    ``Property._default``. Idempotent.
    """
    import functools

    from bokeh.core.has_props import HasProps
    from bokeh.model import util

    original = getattr(util, "visit_immediate_value_references", None)
    visit_value = getattr(util, "visit_value_and_its_immediate_references", None)
    if not callable(original) or not callable(visit_value):
        raise InternalsChanged("bokeh.model.util.visit_immediate_value_references is gone")
    if getattr(original, "inscore_set_references_only", False):
        return
    scalars = (type(None), bool, int, float, str)

    @functools.cache
    def plan(cls) -> tuple:
        """(name, whether unset means a scalar default) of each property of ``cls`` that may
        refer to a model, in Bokeh's order."""
        overridden = cls._overridden_defaults()
        return tuple((name, type(prop._default) in scalars and name not in overridden)
                     for name, prop in cls.properties_with_refs().items())

    def visit_immediate_value_references(value, visitor) -> None:
        if not isinstance(value, HasProps):
            visit_value(value, visitor)
            return
        set_values, themed = value._property_values, value.themed_values()
        for name, scalar in plan(type(value)):
            if scalar and name not in set_values and (themed is None or name not in themed):
                continue  # the class's scalar default: no model there
            visit_value(getattr(value, name), visitor)

    visit_immediate_value_references.inscore_set_references_only = True
    visit_immediate_value_references.__wrapped__ = original
    visit_immediate_value_references.__doc__ = original.__doc__
    util.visit_immediate_value_references = visit_immediate_value_references


#: What :func:`serialize_set_values_only` repeats of Bokeh's ``query_properties_with_values``.
QUERY_NAMES = ("selected_keys = set(self._property_values.keys()) | "
               "set(self._unstable_default_values.keys())", "themed_keys = set(themed_values.keys())",
               "value = descriptor.get_value(self)",
               "if key not in selected_keys:",
               "if isinstance(value, PropertyValueContainer) and key in self._unstable_default_values:")


#: What ``app/internals.js`` uses of BokehJS, as written in the installed ``bokeh.js``.
BOKEHJS_NAMES = ("/* core/dom.js */", "class InlineStyleSheet extends StyleSheet", "_update(css) {",
                 "/* models/annotations/legend.js */", "class LegendView ", "_render_items() {",
                 "get _should_rerender_items() {", "_toggle_inactive({ el, item }) {",
                 "/* styles/legend.css.js */", "exports.hidden = ",
                 "/* models/plots/plot_canvas.js */", "class PlotView ", "_invalidate_layout_if_needed() {",
                 "/* models/layouts/layout_dom.js */", "class LayoutDOMView ", "_compute_layout() {",
                 "measure_layout() {", "update_bbox() {", "after_layout() {", "invalidate_layout() {",
                 "this._layout_computed = true;",
                 "/* core/visuals/visual.js */", "class VisualProperties {", "_get_css_value(name) {",
                 "return style.getPropertyValue(`${this.css_prefix}${name}`);")


def bokehjs_patches() -> str:
    """A ``<script>`` of ``app/internals.js``: the page's patches of BokehJS (a repaint that forces
    no style recalculation per annotation, a legend not rebuilt for new data, a figure whose
    inside changed laid out alone instead of the whole page). It must come
    after ``bokeh.min.js`` and before a document is drawn (the page template's postamble)."""
    from pathlib import Path

    return "<script>\n" + Path(__file__).with_name("internals.js").read_text() + "</script>"


def check() -> None:
    """Raise :class:`InternalsChanged` if an internal above is missing from the installed
    libraries (checked on the classes' constructors, without starting a server)."""
    import inspect

    from bokeh.server.connection import ServerConnection
    from bokeh.server.server import BaseServer
    from bokeh.server.session import ServerSession

    for cls, attr in ((BaseServer, "_http"), (ServerSession, "_subscribed_connections"),
                      (ServerConnection, "_socket")):
        if f"self.{attr} =" not in inspect.getsource(cls.__init__):
            raise InternalsChanged(f"{cls.__module__}.{cls.__name__}.__init__ no longer sets {attr}")
    if not callable(getattr(ServerConnection, "error", None)):
        raise InternalsChanged("bokeh.server.connection.ServerConnection.error is gone")
    from bokeh.server import session as bokeh_session
    from panel.io.state import state

    pull = getattr(ServerSession, "_handle_pull", None)
    needs_lock = getattr(bokeh_session, "_needs_document_lock", None)
    if getattr(pull, "__wrapped__", None) is None or not callable(needs_lock):
        raise InternalsChanged("bokeh ServerSession._handle_pull.__wrapped__ / _needs_document_lock are gone")
    if not hasattr(type(state), "_connected"):
        raise InternalsChanged("panel.io.state._state._connected is gone")
    from panel.io import document as panel_document

    for attr in ("_dispatch_msgs", "_WRITE_BLOCK", "_WRITE_MSGS", "schedule_write_events"):
        if not hasattr(panel_document, attr):
            raise InternalsChanged(f"panel.io.document.{attr} is gone")
    _busy_state_class()
    from bokeh.server import contexts
    from panel.io.application import Application

    if "doc = Document()" not in inspect.getsource(contexts.ApplicationContext.create_session_if_needed):
        raise InternalsChanged("ApplicationContext.create_session_if_needed no longer calls Document()")
    if not hasattr(contexts, "_RequestProxy") or "self._request" not in inspect.getsource(
            contexts.BokehSessionContext.__init__):
        raise InternalsChanged("bokeh.server.contexts._RequestProxy / BokehSessionContext._request are gone")
    from panel.io import server as panel_server

    if not callable(getattr(panel_server, "patch_model_css", None)) or "patch_model_css(root" not in \
            inspect.getsource(panel_server.server_html_page_for_session):
        raise InternalsChanged("panel.io.server.server_html_page_for_session no longer calls patch_model_css")
    if not callable(getattr(Application, "_set_session_prefix", None)):
        raise InternalsChanged("panel.io.application.Application._set_session_prefix is gone")
    from bokeh.core.has_props import HasProps

    query = HasProps.query_properties_with_values
    query = getattr(query, "__wrapped__", query)  # (Bokeh's own, once serialize_set_values_only ran)
    for text in QUERY_NAMES:
        if text not in inspect.getsource(query):
            raise InternalsChanged(f"HasProps.query_properties_with_values no longer has {text!r}")
    from bokeh.model import util

    visit = util.visit_immediate_value_references
    visit = getattr(visit, "__wrapped__", visit)
    if "for attr in value.properties_with_refs():" not in inspect.getsource(visit):
        raise InternalsChanged("bokeh.model.util.visit_immediate_value_references no longer reads "
                               "properties_with_refs()")
    from pathlib import Path

    import bokeh

    source = (Path(bokeh.__file__).parent / "server" / "static" / "js" / "bokeh.js").read_text()
    for name in BOKEHJS_NAMES:
        if name not in source:
            raise InternalsChanged(f"bokeh.js no longer has {name!r} (app/internals.js patches it)")
