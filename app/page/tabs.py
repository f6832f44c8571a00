"""The session's tabs: :class:`TabSet`, the page's half of the tab protocol (:mod:`app.views`).

A tab is built when it first opens and prepared, both on a worker thread (the session's job,
on the engine's pool: its objects are not in the document yet), and shown on the event loop.
The TabSet does not run anything itself: opening a tab, or a view's ``ctx.rerun()``, calls ``refresh`` -- the
session's latest-wins request (:class:`app.server.scheduler.LatestWins`), which prepares the
open tab (:meth:`TabSet.prepare`) and shows it (:meth:`TabSet.show`). Two rules keep the
screen from going back in time: a tab shows a payload only if its request is newer than the
one it shows, and a figure source takes a run's series only if that run is newer than the one
it shows (:meth:`TabSet.push`; run serials grow with every run).

Each view gets a :class:`Context` (:class:`app.views.TabContext`): the session's figures,
``push``, ``rerun``, the session's ``load`` and ``current`` (the Explore tab), and ``change``,
``controls`` and ``open`` (the Lab tab).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Sequence
from typing import Any

import inscore

from ..figures.plots import Figures
from ..views import RunLike, TabView
from ..views.common import markdown
from .layout import tab_widget

__all__ = ["Context", "TabSet"]

log = logging.getLogger(__name__)


class Context:
    """What the session offers one view (it meets :class:`app.views.TabContext`)."""

    def __init__(self, tabs: TabSet, load: Callable[..., None],
                 current: Callable[[], tuple[inscore.Scenario, inscore.Tuning]],
                 change: Callable[..., list[str]] | None = None,
                 controls: Callable[[Sequence[str]], Any] | None = None):
        self._tabs = tabs
        self._load = load
        self._current = current
        self._change = change
        self._controls = controls
        self.figs: Figures = tabs.figs

    def rerun(self) -> None:
        """Prepare the open tab again for the run on screen and show it (latest wins)."""
        self._tabs.refresh()

    def push(self, serial: int, data: dict[str, dict]) -> None:
        """Put ``data`` into the sources that show a run older than ``serial`` (document thread)."""
        self._tabs.push(serial, data)

    def load(self, scenario: inscore.Scenario, tuning: inscore.Tuning | None = None) -> None:
        """Set the session's values from a scenario (:meth:`app.page.dashboard.Dashboard.load`)."""
        self._load(scenario, tuning)

    def current(self) -> tuple[inscore.Scenario, inscore.Tuning]:
        """The scenario and tuning on screen."""
        return self._current()

    def change(self, values: dict[str, Any], reset: bool = False) -> list[str]:
        """Set the session's field ``values`` (each validated as the sidebar's; ``reset``: every
        other value back to the lab's first) in one change, one run; returns a sentence for each
        value refused (the Lab tab's "Set up this step")."""
        if self._change is None:
            raise NotImplementedError("this session offers no change()")
        return self._change(values, reset=reset)

    def controls(self, names: Sequence[str]) -> Any:
        """The session's own controls of fields ``names`` (values, validation and side texts as
        the sidebar's), for a view to show beside its content (a lab step's)."""
        if self._controls is None:
            raise NotImplementedError("this session offers no controls()")
        return self._controls(names)

    def open(self, title: str) -> None:
        """Open the tab of ``title``, as a click on its header does."""
        self._tabs.open(title)


class TabSet:
    """The views of one session as the page's tabs.

    Parameters
    ----------
    views : sequence of TabView
        The tabs, left to right (:func:`app.views.registry.make_tabs`).
    figs : Figures
        The session's figures and their sources.
    refresh : callable
        Asks for the open tab to be prepared and shown again: the session's latest-wins
        request (called when a tab opens and by a view's ``ctx.rerun()``).
    load, current : callable
        The session's ``load(scenario, tuning)`` and ``current() -> (scenario, tuning)``,
        offered to the views.
    change, controls : callable, optional
        The session's ``change(values, reset=False) -> [sentence, ...]`` and ``controls(names)``
        (:meth:`Context.change`, :meth:`Context.controls`: the Lab tab's).
    served : bool
        A server's session: a tab whose build or prepare raises is logged (its build shows one
        sentence instead) and never takes the page down; outside a server (a test) it raises.

    Attributes
    ----------
    widget : panel.Tabs
        The tab strip; each tab a column holding its text, the view's content appended with
        its first payload (the first tab's at :meth:`build_first`).
    active : int
        The open tab.
    """

    def __init__(self, views: Sequence[TabView], figs: Figures, *, refresh: Callable[[], None],
                 load: Callable[..., None], current: Callable[[], tuple[inscore.Scenario, inscore.Tuning]],
                 change: Callable[..., list[str]] | None = None,
                 controls: Callable[[Sequence[str]], Any] | None = None, served: bool = False):
        self.views = list(views)
        self.figs = figs
        self.refresh = refresh
        self.served = served
        self.widget = tab_widget(self.views)
        self.active = 0
        self.contexts = [Context(self, load, current, change, controls) for _ in self.views]
        self._built: set[int] = set()
        self._build_lock = threading.Lock()
        self._pending: dict[int, Any] = {}  # tab -> its content, appended with its first payload
        self._drawn: dict[int, int] = {}    # tab -> the request whose payload it shows
        self._shows: dict[str, int] = {}    # source -> serial of the run it shows
        self.widget.param.watch(self._on_tab, "active")

    # ------------------------------------------------------------------ building
    def _build(self, i: int):
        """Tab ``i``'s content the first time (None afterwards); see ``served``."""
        with self._build_lock:
            if i in self._built:
                return None
            try:
                content = self.views[i].build(self.contexts[i])
            except Exception as exc:
                if not self.served:
                    raise
                log.exception("dashboard: building tab %d failed", i)
                content = markdown(f"This tab could not be built ({type(exc).__name__}).")
            self._built.add(i)
            return content

    def build_first(self) -> None:
        """Build the first tab and put its content in place (the first run fills it)."""
        content = self._build(0)
        if content is not None:
            self.widget[0].append(content)

    def _on_tab(self, event) -> None:
        """Another tab opens (on the event loop when served): ask for its job, which builds it
        the first time and prepares its payload; its content follows with that payload, never
        empty."""
        self.active = int(event.new)
        self.refresh()

    def open(self, title_or_index: str | int) -> None:
        """Open a tab by title or index, as a click on its header does."""
        i = title_or_index if isinstance(title_or_index, int) else \
            [v.title for v in self.views].index(title_or_index)
        self.widget.active = i

    # ------------------------------------------------------------------ drawing
    def prepare(self, run: RunLike | None) -> tuple[int, Any]:
        """Worker thread: ``(open tab, its payload for run)``, the tab built first if it never
        was (its content shown with the payload); the payload is None when there is no run
        (see ``served`` for an error)."""
        i = self.active
        content = self._build(i)
        if content is not None:
            self._pending[i] = content
        if run is None:
            return i, None
        try:
            return i, self.views[i].prepare(run)
        except Exception:
            if not self.served:
                raise
            log.exception("dashboard: preparing tab %d failed", i)
            return i, None

    def show(self, i: int, request: int, payload: Any) -> None:
        """Document thread: show tab ``i``'s ``payload`` of ``request`` (a number that grows with
        each request) unless the tab shows a newer request's; the tab's content the first time."""
        if payload is not None and request > self._drawn.get(i, -1):
            self._drawn[i] = request
            self.views[i].show(payload)
        content = self._pending.pop(i, None)
        if content is not None:
            self.widget[i].append(content)

    def push(self, serial: int, data: dict[str, dict]) -> None:
        """Document thread: swap ``data`` into the sources that show a run older than ``serial``
        (or none): a source never goes back to an older run."""
        stale = {k: v for k, v in data.items() if self._shows.get(k, -1) < serial}
        self.figs.update(stale)
        for k in stale:
            self._shows[k] = serial

    def shows(self, key: str) -> int | None:
        """The serial of the run source ``key`` shows (None: never filled)."""
        return self._shows.get(key)
