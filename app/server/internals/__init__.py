"""Every use of a library's private internals, in one place: this package.

Bokeh, Panel and Tornado have no public API for the few things below; each function here
names the private attribute it uses, and :data:`CHECKED_AGAINST` the versions it was read
against. ``tests/test_internals.py`` exercises every one on the installed versions, so an
upgrade that removes or renames one fails that test loudly (and :func:`check` raises
:class:`InternalsChanged` naming it) instead of the dashboard silently losing the feature.
The parts, by what they touch:

- :mod:`app.internals.sessions`: Bokeh's server sessions and Panel's patch path;
- :mod:`app.internals.pages`: pages prepared ahead (:mod:`app.pool`);
- :mod:`app.internals.properties`: Bokeh's property system (serializing, walking references);
- :mod:`app.internals.bokehjs`: the page's patches of BokehJS (``app/internals/bokehjs.js``, in
  every dashboard page; :func:`check` finds each name it uses in the installed ``bokeh.js``).

Everything is imported from here (``from app.internals import ...``).

Where a public API exists it is used instead, and not listed here:

- open sessions: ``bokeh.server.server.BaseServer.get_sessions()`` (was
  ``server._tornado._applications``);
- stopping on SIGTERM: asyncio's ``loop.add_signal_handler`` on ``IOLoop.asyncio_loop`` (was
  Tornado's ``add_callback_from_signal``, deprecated in Tornado 6.4);
- a session's server object: ``BokehSessionContext.session`` (was ``session_context._session``);
- TCP_NODELAY: ``WebSocketHandler.set_nodelay`` once the handler is found, and
  ``socket.setsockopt`` on every connection the multi-process router hands over.
"""

from __future__ import annotations

from . import bokehjs, pages, properties, sessions
from .base import CHECKED_AGAINST, InternalsChanged
from .bokehjs import BOKEHJS_NAMES, bokehjs_patches
from .pages import (
    install_document_factory,
    patch_css_as_the_page_will,
    placeholder_session,
    serve_json_once,
    set_session_prefix,
    skip_repeated_css_patch,
    take_request_location,
)
from .properties import (
    QUERY_NAMES,
    remember_class_answers,
    serialize_set_values_only,
    visit_set_references_only,
)
from .sessions import (
    REFUSED_TEXT,
    STRANDED_SENT,
    connected_from_the_pull,
    hide_tracebacks_from_clients,
    http_server,
    not_busy,
    send_stranded_patches,
    serialize_busy_events,
    session_websockets,
    set_nodelay,
)

__all__ = ["BOKEHJS_NAMES", "CHECKED_AGAINST", "QUERY_NAMES", "REFUSED_TEXT", "STRANDED_SENT",
           "InternalsChanged", "bokehjs_patches", "check", "connected_from_the_pull",
           "hide_tracebacks_from_clients", "http_server", "install_document_factory",
           "not_busy", "patch_css_as_the_page_will", "placeholder_session", "remember_class_answers",
           "send_stranded_patches", "serialize_busy_events", "serialize_set_values_only", "serve_json_once",
           "session_websockets", "set_nodelay", "set_session_prefix", "skip_repeated_css_patch",
           "take_request_location", "visit_set_references_only"]


def check() -> None:
    """Raise :class:`InternalsChanged` if an internal of any part is missing from the installed
    libraries (checked on their classes and sources, without starting a server)."""
    for part in (sessions, pages, properties, bokehjs):
        part.check()
