"""The page's link, for :class:`app.page.dashboard.Dashboard`: the URL query in (validated, with
its errors as sentences) and out (after every drawn run), and the adoption of a page built
ahead (:mod:`app.server.pool`) by the session whose link asked for it."""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import threading

from ..server.internals import take_request_location
from .grades import with_grades
from .urlstate import url_query

__all__ = ["LinkState"]

log = logging.getLogger(__name__)


class LinkState:
    """Mixin of :class:`app.page.dashboard.Dashboard`: its link. Expects ``url`` (an
    :class:`app.page.urlstate.UrlState`), ``param``, ``runs``, ``_lock``, ``_base``,
    ``_tuning_base``, ``_more_outages``, ``_adopting``, ``_linked``, ``values()``, ``_job()``,
    ``_sync_controls()`` and ``_show_error()``."""

    def _apply_link(self, quiet: bool = True) -> list[str]:
        """Set the parameters from the page's URL query (validated); returns the sentences
        about the parts that could not be used. Whether anything was set: :attr:`_linked`.
        ``quiet``: the change starts no run by itself (the caller runs once)."""
        values, extras, url_errors = self.url.read()
        self._apply_extras(extras)
        self._linked = bool(values or extras)
        if values:
            values = with_grades(self.param.values(), values)  # ?sensor=tactical: its values
            with self._quiet_params() if quiet else contextlib.nullcontext():
                self.param.update(**values)
            self._sync_controls(list(values))
        return url_errors

    @contextlib.contextmanager
    def _quiet_params(self):
        """Parameter changes that do not start a run by themselves (the caller runs once)."""
        outer, self._adopting = self._adopting, threading.get_ident()  # per thread, as _syncing
        try:
            yield
        finally:
            self._adopting = outer

    def adopt(self, request=None) -> None:
        """This page was built ahead (:mod:`app.server.pool`) on an empty URL query and now goes to
        the session whose HTTP ``request`` asked for it: apply that link's query as a new page
        does (the values, one run drawn before the page is sent, the alert for refused
        parts). Document thread."""
        if request is not None and self.url.location is not None:
            take_request_location(self.url.location, request)
        url_errors = self._apply_link()
        if self._linked:
            self.runs.request(self._job(), sync=True)
        if url_errors:
            self._show_error("The link's parameters were not all usable: " + " ".join(url_errors))

    def _apply_extras(self, extras: dict) -> None:
        with self._lock:
            tq = {k: extras[k] for k in ("Q", "R") if k in extras}
            if tq:
                self._tuning_base = dataclasses.replace(self._tuning_base, **tq)
            if "more_outages" in extras:
                self._more_outages = extras["more_outages"]

    def read_url(self) -> list[str]:
        """Apply the URL query's parameters that pass validation (a run follows, as for any
        change); one sentence per other one."""
        return self._apply_link(quiet=False)

    def query(self) -> dict[str, str]:
        """The URL query of the current state (parameters and extras)."""
        return url_query(self.values(), self._base, self._tuning_base)

    def write_url(self) -> None:
        """Put the current state into the page's URL (after every drawn run, once loaded)."""
        try:
            self.url.write(self.values(), self._base, self._tuning_base)
        except Exception:
            log.exception("dashboard: URL update failed")
