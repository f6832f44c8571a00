"""Per-session hooks of the dashboard on the server: Panel's exception handler turning a refused
browser value into that session's alert."""

from __future__ import annotations

import logging
import weakref

import panel as pn

__all__ = ["dashboard_of", "register"]

log = logging.getLogger(__name__)


#: session document -> weak reference to its Dashboard (for Panel's exception handler)
_BY_DOC: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def register(doc, dash) -> None:
    """Route Panel's refusals of values from ``doc``'s page to ``dash.refused``."""
    _BY_DOC[doc] = weakref.ref(dash)


def dashboard_of(doc):
    """The :class:`~app.page.dashboard.Dashboard` registered for ``doc`` (``None``: none, or gone)."""
    ref = _BY_DOC.get(doc)
    return ref() if ref is not None else None


def _exception_handler(exc: BaseException) -> None:
    """``pn.config.exception_handler``: an exception Panel caught while applying a change from
    the browser becomes that session's alert, never a traceback."""
    log.warning("dashboard: a change from the browser was refused: %s", exc)
    doc = pn.state.curdoc
    dash = dashboard_of(doc) if doc is not None else None
    if dash is not None:
        dash.refused(exc)


# Process-wide (set outside any session: Panel keeps per-session copies of settings made
# inside one). Panel calls it with the session's document as pn.state.curdoc.
if pn.config.exception_handler is None:
    pn.config.exception_handler = _exception_handler
