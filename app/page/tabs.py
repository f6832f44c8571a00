"""The dashboard's half of the tab protocol (:class:`app.views.TabView`): build a tab when it
first opens, prepare it off the event loop, show it on the document's thread."""

from __future__ import annotations

import logging
from typing import Any, Protocol

import inscore

from ..views.common import markdown

__all__ = ["TabHost", "ViewContext"]

log = logging.getLogger(__name__)


class _Host(Protocol):
    """What a :class:`ViewContext` calls of its dashboard (:class:`app.page.dashboard.Dashboard`)."""

    figs: Any

    def refresh_tab(self, i: int) -> None: ...

    def push(self, serial: int, data: dict) -> None: ...

    def load(self, scenario: inscore.Scenario, tuning: inscore.Tuning | None = None) -> None: ...

    def current(self) -> tuple[inscore.Scenario, inscore.Tuning]: ...


class ViewContext:
    """What the dashboard offers one tab (see :class:`app.views.TabContext`)."""

    def __init__(self, dash: _Host, index: int):
        self._dash, self._index = dash, index
        self.figs = dash.figs

    def rerun(self) -> None:
        """Prepare (worker thread) and show (document thread) this tab again for the run on screen."""
        self._dash.refresh_tab(self._index)

    def push(self, serial: int, data: dict) -> None:
        """Put ``data`` into the sources that do not show run ``serial`` yet (document thread)."""
        self._dash.push(serial, data)

    def load(self, scenario: inscore.Scenario, tuning: inscore.Tuning | None = None) -> None:
        """Load a scenario into the main view (:meth:`Dashboard.load`)."""
        self._dash.load(scenario, tuning)

    def current(self) -> tuple[inscore.Scenario, inscore.Tuning]:
        """The scenario and tuning on screen (:meth:`Dashboard.current`)."""
        return self._dash.current()



class TabHost:
    """Mixin of :class:`app.page.dashboard.Dashboard`: its tabs. Expects ``views``, ``tabs``,
    ``figs``, ``_contexts``, ``_built``, ``_build_lock``, ``_shows``, ``_drawn``, ``_pending``,
    ``_active``, ``_doc`` and ``_request()``."""

    def _served(self) -> bool:
        """Whether this page is a server's session (else: a test, a notebook)."""
        return self._doc is not None and self._doc.session_context is not None

    def push(self, serial: int, data: dict) -> None:
        """Document thread: swap ``data`` into the sources that show a run older than ``serial``
        (or none): a source never goes back to an older run (serials grow with every run)."""
        stale = {k: v for k, v in data.items() if self._shows.get(k, -1) < serial}
        self.figs.update(stale)
        for k in stale:
            self._shows[k] = serial

    def shows(self, key: str) -> int | None:
        """The serial number of the run source ``key`` shows (None: never filled)."""
        return self._shows.get(key)

    # ------------------------------------------------------------------ tabs
    def _build_tab(self, i: int):
        """Tab ``i``'s content the first time (None afterwards). Any thread: the objects are
        not in the document yet.

        In a served page a tab whose build raises shows one sentence (the traceback goes to the
        log): it never takes a student's page down. Outside a server (a test, a notebook) the
        error is raised."""
        with self._build_lock:
            if i in self._built:
                return None
            try:
                content = self.views[i].build(self._contexts[i])
            except Exception as exc:
                if not self._served():
                    raise
                log.exception("dashboard: building tab %d failed", i)
                content = markdown(f"This tab could not be built ({type(exc).__name__}).")
            self._built.add(i)
        if i == 0:
            self.tabs[0].append(content)
            return None
        return content

    def _on_tab(self, event) -> None:
        """Another tab opens: build it the first time (here: a Panel callback thread when
        served) and ask for its payload like any change (latest wins); the content is appended
        with its first payload, so a figure arrives with the current run's data, never empty."""
        i = self._active = int(event.new)
        new = self._build_tab(i)
        if new is not None:
            self._pending[i] = new
        self._request()

    def _prepare_tab(self, i: int, run):
        """Worker thread: tab ``i``'s payload for ``run`` (None: not built, or no run). An error
        is logged in a served page, raised outside a server."""
        if run is None or i not in self._built:
            return None
        try:
            return self.views[i].prepare(run)
        except Exception:
            if not self._served():
                raise
            log.exception("dashboard: preparing tab %d failed", i)
            return None

    def _show_tab(self, i: int, ticket: int, payload) -> None:
        """Document thread: show tab ``i``'s ``payload`` of request ``ticket`` unless the tab
        shows a newer request's already; append its content the first time."""
        if payload is not None and ticket > self._drawn.get(i, -1):
            self._drawn[i] = ticket
            self.views[i].show(payload)
        new = self._pending.pop(i, None)
        if new is not None:
            self.tabs[i].append(new)

    def open_tab(self, title_or_index) -> None:
        """Open a tab by title or index (test hook: what a click on the tab does)."""
        i = title_or_index if isinstance(title_or_index, int) else \
            [v.title for v in self.views].index(title_or_index)
        self.tabs.active = i

    def refresh_tab(self, i: int) -> None:
        """Prepare the open tab again (on a worker thread, latest wins with the runs) and show it
        on the document's thread; tab ``i`` is the caller's (the open one)."""
        if i in self._built:
            self._request()
