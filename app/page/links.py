"""The page's link: :class:`Link` reads the URL query into the session's state and writes the
state back into the query.

Reading validates every key as the controls do (:func:`app.page.urlstate.read_query`): the
usable values and extras are set in one :meth:`~app.page.state.SessionState.change`, and each
unusable part comes back as one sentence. Writing puts the state's query
(:func:`app.page.urlstate.url_query`) into ``location.search``, keeping the keys that are not
ours. A page built ahead (:mod:`app.server.pool`) takes the location of the request that
opens it (:meth:`Link.take`) before it reads it.
"""

from __future__ import annotations

import dataclasses
import urllib.parse
from typing import Any

from ..server.internals import take_request_location
from .state import SessionState
from .urlstate import URL_EXTRAS, URL_PARAMS, read_query, url_query

__all__ = ["Link"]


class Link:
    """The URL query of one session's page and its :class:`~app.page.state.SessionState`.

    Parameters
    ----------
    state : SessionState
        The values the link sets and shows.
    location : panel.io.location.Location or None
        The page's location (``pn.state.location`` when served); ``None``: nothing is read or
        written.
    ready : bool
        Whether the page applies location changes yet (a served page: only once it has
        loaded; until then :meth:`write` does nothing).
    """

    def __init__(self, state: SessionState, location: Any = None, ready: bool = True):
        self.state = state
        self.location = location
        self.ready = ready

    def _query(self) -> dict[str, str]:
        """The page's query, the values as typed (Panel's ``query_params`` drops a value it
        cannot parse as JSON)."""
        return dict(urllib.parse.parse_qsl((self.location.search or "").lstrip("?")))

    def read(self) -> tuple[dict[str, Any], dict[str, Any], list[str]]:
        """``(values, extras, errors)`` of the page's query (:func:`~app.page.urlstate.read_query`)."""
        if self.location is None:
            return {}, {}, []
        try:
            query = self._query()
        except Exception:
            return {}, {}, ["the query could not be read."]
        return read_query(query)

    def apply(self, quiet: bool = False) -> tuple[bool, list[str]]:
        """Set the state from the query: ``(whether it set anything, one sentence per part that
        could not be used)``. ``quiet``: the state's watchers are not told (the caller runs)."""
        values, extras, errors = self.read()
        with self.state.lock:
            more: dict[str, Any] = {}
            own = {k: extras[k] for k in ("Q", "R") if k in extras}
            if own:
                more["tuning_base"] = dataclasses.replace(self.state.tuning_base, **own)
            if "more_outages" in extras:
                more["more_outages"] = extras["more_outages"]
            self.state.change(values, quiet=quiet, **more)
        return bool(values or extras), errors

    def take(self, request) -> None:
        """Give the location the query of the HTTP ``request`` that opens this page (a page built
        ahead was made for an empty one)."""
        if request is not None and self.location is not None:
            take_request_location(self.location, request)

    def write(self, snapshot: tuple | None = None) -> None:
        """Put the state's ``snapshot`` (default: the state now, read without waiting for a
        writer: this runs on the document's thread) into the query, once the page is
        :attr:`ready`, keeping the keys that are not ours."""
        if self.location is None or not self.ready:
            return
        query = {k: v for k, v in self._query().items() if k not in URL_PARAMS and k not in URL_EXTRAS}
        query.update(url_query(*(snapshot or self.state.snapshot(wait=False))))
        search = "?" + urllib.parse.urlencode(query, safe=",")
        if search != self.location.search:
            self.location.search = search
