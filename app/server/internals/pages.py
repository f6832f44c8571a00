"""Pages prepared ahead (:mod:`app.server.pool`): Bokeh's document factory, a placeholder session,
Panel's URL prefix and ``Location``, its stylesheet patch done ahead and skipped when repeated,
and a prepared page's first pull answered from its serialization. Part of :mod:`app.server.internals`.

Patches ``prepared_pages`` (the document factory: without it no page is prepared ahead and
each is built in its request), ``css_once`` and ``json_ahead`` (without them a prepared page's
stylesheets are patched and its JSON made in its request, as Panel does)."""

from __future__ import annotations

import weakref

from .base import InternalsChanged, apply_patch, patch_enabled

__all__ = ["check", "install_document_factory", "patch_css_as_the_page_will", "placeholder_session",
           "serve_json_once", "set_session_prefix", "skip_repeated_css_patch", "take_request_location"]


def install_document_factory(factory) -> bool:
    """Make Bokeh's server take each new session's document from ``factory()``; returns whether
    it does (patch ``prepared_pages``: not on versions it was not verified on).

    Internal: ``bokeh.server.contexts.ApplicationContext`` creates a new session's document
    with the module-level name ``bokeh.server.contexts.Document`` (its only use as a
    constructor; in ``create_session_if_needed`` in Bokeh 3.9, ``_create_session`` in 3.10),
    then sets its session context and calls ``Application.initialize_document``.
    :mod:`app.server.pool` returns a document built ahead from ``factory`` (or a new empty one).
    ``factory=None`` puts Bokeh's own class back.
    """
    if factory is not None:
        return apply_patch("prepared_pages", lambda: _install_document_factory(factory))
    _install_document_factory(None)
    return False


def _install_document_factory(factory) -> None:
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
    by the handler and serialized afresh (:func:`serve_json_once`). Patch ``css_once``.
    """
    if not patch_enabled("css_once"):
        return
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
    whose stylesheets it already set, it changes nothing but holds the event loop, and it is
    the largest part of a prepared page's GET. Any other page, or a changed one, is patched as
    Panel does. Idempotent; patch ``css_once``.
    """
    apply_patch("css_once", _skip_repeated_css_patch)


def _skip_repeated_css_patch() -> None:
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
    document's state, which it expects to be serialized afresh). Patch ``json_ahead``: where it
    does not apply, nothing is done (the pull serializes the document, as Bokeh does).
    """
    if not patch_enabled("json_ahead"):
        return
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


def check() -> None:
    """Raise :class:`InternalsChanged` if an internal of this module is gone (checked on the
    sources, without starting a server)."""
    import inspect

    from bokeh.server import contexts
    from panel.io import server as panel_server
    from panel.io.application import Application

    ctx = contexts.ApplicationContext
    creates = getattr(ctx, "_create_session", ctx.create_session_if_needed)  # (3.10; 3.9)
    if "doc = Document()" not in inspect.getsource(creates):
        raise InternalsChanged(f"ApplicationContext.{creates.__name__} no longer calls Document()")
    if not hasattr(contexts, "_RequestProxy") or "self._request" not in inspect.getsource(
            contexts.BokehSessionContext.__init__):
        raise InternalsChanged("bokeh.server.contexts._RequestProxy / BokehSessionContext._request are gone")
    if not callable(getattr(panel_server, "patch_model_css", None)) or "patch_model_css(root" not in \
            inspect.getsource(panel_server.server_html_page_for_session):
        raise InternalsChanged("panel.io.server.server_html_page_for_session no longer calls patch_model_css")
    if not callable(getattr(Application, "_set_session_prefix", None)):
        raise InternalsChanged("panel.io.application.Application._set_session_prefix is gone")
