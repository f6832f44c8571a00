"""Every use of a library's private internals, in one place: this package.

Bokeh, Panel, Tornado and CPython have no public API for the few things below; each function here
names the private attribute it uses. Each patch of a library's behaviour has a name, and
:data:`CHECKED_AGAINST` the library versions it was read against and tested on (those the
``constraints/`` files hold): it is applied only on those versions; on any other it is skipped
with one log line and the page works without it (:func:`~app.server.internals.base.apply_patch`).
``INSCORE_INTERNALS_OFF=name,...`` switches named patches off (``benchmarks/page_cost.py``'s
with/without figures). ``docs/internals.md`` gives each patch's upstream bug or limit, a
reproducer and a report to file. ``tests/test_internals.py`` exercises every one on the
installed versions, and :func:`check` raises :class:`InternalsChanged` naming an internal
that is gone. The parts, by what they touch:

- :mod:`app.server.internals.sessions`: Bokeh's server sessions and Panel's patch path;
- :mod:`app.server.internals.pages`: pages prepared ahead (:mod:`app.server.pool`);
- :mod:`app.server.internals.properties`: Bokeh's property system (serializing, per-class
  answers);
- :mod:`app.server.internals.process`: the interpreter's exit functions;
- :mod:`app.server.internals.web`: Tornado's gzip transform (:mod:`app.server.compression`);
- :mod:`app.server.internals.bokehjs`: the page's patches of BokehJS
  (``app/server/internals/bokehjs.js``, in every dashboard page; :func:`check` finds each name
  it uses in the installed ``bokeh.js``).

Everything is imported from here (``from app.server.internals import ...``); the figures and
the page import it too (it is the bottom of :mod:`app.server`, which imports nothing above it).

Where a public API exists it is used instead, and not listed here:

- open sessions: ``bokeh.server.server.BaseServer.get_sessions()`` (was
  ``server._tornado._applications``);
- stopping on SIGTERM: asyncio's ``loop.add_signal_handler`` on ``IOLoop.asyncio_loop`` (was
  Tornado's ``add_callback_from_signal``, deprecated in Tornado 6.4);
- a session's server object: ``BokehSessionContext.session`` (was ``session_context._session``);
- TCP_NODELAY: ``socket.setsockopt`` on every connection the multi-process router hands over.
"""

from __future__ import annotations

from . import bokehjs, pages, process, properties, sessions, web
from .base import CHECKED_AGAINST, DISABLE_ENV, TESTED, InternalsChanged, patch_enabled, verified
from .bokehjs import BOKEHJS_NAMES, BOKEHJS_PATCHES, bokehjs_patches
from .pages import (
    install_document_factory,
    patch_css_as_the_page_will,
    placeholder_session,
    serve_json_once,
    set_session_prefix,
    skip_repeated_css_patch,
    take_request_location,
)
from .process import run_exit_functions
from .properties import QUERY_NAMES, remember_class_answers, serialize_set_values_only
from .sessions import (
    REFUSED_TEXT,
    STRANDED_SENT,
    connected_from_the_pull,
    hide_tracebacks_from_clients,
    http_server,
    send_stranded_patches,
)
from .web import gzip_accepted, gzip_compressible

__all__ = ["BOKEHJS_NAMES", "BOKEHJS_PATCHES", "CHECKED_AGAINST", "DISABLE_ENV", "QUERY_NAMES",
           "REFUSED_TEXT", "STRANDED_SENT", "TESTED", "InternalsChanged", "bokehjs_patches", "check",
           "connected_from_the_pull", "gzip_accepted", "gzip_compressible",
           "hide_tracebacks_from_clients", "http_server", "install_document_factory",
           "patch_css_as_the_page_will", "patch_enabled", "placeholder_session", "remember_class_answers",
           "run_exit_functions", "send_stranded_patches", "serialize_set_values_only", "serve_json_once",
           "set_session_prefix", "skip_repeated_css_patch", "take_request_location", "verified"]


def check() -> None:
    """Raise :class:`InternalsChanged` if an internal of any part is missing from the installed
    libraries (checked on their classes and sources, without starting a server)."""
    for part in (sessions, pages, properties, process, web, bokehjs):
        part.check()
