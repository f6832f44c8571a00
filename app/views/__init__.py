"""The dashboard's tabs, one module each, on one small protocol (:class:`TabView`).

A tab is built when it first opens and redrawn only while it is open:

1. :meth:`TabView.build` (document thread, once): make the tab's figures, panes and local
   controls; keep ``ctx`` to call ``ctx.rerun()`` when a local control changes.
2. :meth:`TabView.prepare` (a worker thread; no Bokeh or Panel calls): compute the numbers
   to draw from ``run`` (a :class:`RunLike`), return them as a payload.
3. :meth:`TabView.show` (document thread): put the payload into the figures' sources and
   panes, in place.

The dashboard calls ``prepare`` then ``show`` for the open tab after every run, when the tab
opens, and when the view asks with ``ctx.rerun()``: each is one request of the session's
latest-wins queue, so a payload overtaken by a newer request is not drawn, and a payload older
than the one on screen never replaces it.

The tabs are listed, in order, in :mod:`app.views.registry`. What they share: the base of the
figure tabs (:mod:`~app.views.figures`), Markdown and equations (:mod:`~app.views.common`),
small native inputs for their own controls (:mod:`~app.views.inputs`), the paragraphs a
student reads (:mod:`~app.views.texts`, the page's introduction too) and the messages of the
page, where anything from outside is escaped text (:mod:`~app.views.messages`, which the
dashboard's alert and status lines use too).

Above :mod:`app.figures` and :mod:`app.server`, which it imports, and below :mod:`app.page`:
a tab never imports the page, it gets what it needs of the dashboard through its context.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from ..figures.plots import Figures

__all__ = ["Run", "RunLike", "TabContext", "TabView"]


class RunLike(Protocol):
    """What a view may read of one engine run (:class:`app.page.results.RunResult` is one)."""

    scenario: Any   #: inscore.Scenario
    tuning: Any     #: inscore.Tuning
    mode: str       #: the selected filter mode ("compare": the view shows the direct filter)
    sim: Any        #: inscore.Simulation
    est: Any        #: inscore.Estimate of the selected mode (direct when comparing)
    values: dict    #: the session's values the run was made from, by field name (inscore.fields)
    serial: int     #: the run's number: a later run has a larger one (a payload carries it)

    @property
    def smoothed(self) -> Any:
        """inscore.Smoothed of ``est`` (the RTS smoother, run on first read, then kept)."""

    def series(self, keys: Sequence[str]) -> dict[str, dict]:
        """``{source key: columns}`` of the figure sources ``keys`` (:mod:`app.figures.specs`)."""


@dataclass
class Run:
    """A plain :class:`RunLike`: one run's parts, for a view shown outside the dashboard (tests,
    benchmarks, a standalone page). It has no figure series: the tabs of figures
    (:class:`app.views.figures.FigureView`) draw :class:`app.page.results.RunResult`'s."""

    scenario: Any
    tuning: Any
    mode: str
    sim: Any
    est: Any
    values: dict = field(default_factory=dict)
    serial: int = 0

    @cached_property
    def smoothed(self):
        """The RTS smoother over :attr:`est` (:func:`inscore.smooth`), run on first read."""
        import inscore

        return inscore.smooth(self.est)

    def series(self, keys: Sequence[str]) -> dict[str, dict]:
        """Not offered: raises NotImplementedError (see the class docstring)."""
        raise NotImplementedError("a plain Run has no figure series; use app.page.results.RunResult")


class TabContext(Protocol):
    """What the session offers a view (:class:`app.page.tabs.Context` is one)."""

    #: The session's figures and their sources (:class:`app.figures.plots.Figures`).
    figs: Figures

    def rerun(self) -> None:
        """Prepare and show the open view again (off the event loop, latest wins)."""

    def push(self, serial: int, data: dict[str, dict]) -> None:
        """Put ``data`` (source key -> columns) into the sources that show a run older than
        ``serial`` (document thread)."""

    def load(self, scenario: Any, tuning: Any = None) -> None:
        """Set the session's values from an ``inscore.Scenario`` and ``inscore.Tuning``."""

    def current(self) -> tuple[Any, Any]:
        """The ``(inscore.Scenario, inscore.Tuning)`` on screen."""


class TabView:
    """Base class of a tab. Subclasses set :attr:`title` and :attr:`text` and implement the
    three steps; see the module docstring."""

    #: The tab's title.
    title: str = ""
    #: The "what am I looking at?" paragraph and one "try this" suggestion (Markdown).
    text: str = ""
    #: True when the content typesets ``$$...$$`` equations: the page loads MathJax when such a
    #: tab first opens (:mod:`app.page.lazymath`).
    math: bool = False

    @property
    def key(self) -> str:
        """The tab's short name: its module's (``estimates``, ``truth``, ``lab``...), as the lab
        file's figure names (``"<key>.<figure>"``) and the page's ``?tab=`` key write it."""
        return type(self).__module__.rsplit(".", 1)[-1]

    def figure_names(self) -> tuple[str, ...]:
        """The figures of this tab that a lab step may show beside its text (:mod:`app.views.lab`);
        none by default."""
        return ()

    def figure_pane(self, name: str) -> Any:
        """The pane of figure ``name`` (of :meth:`figure_names`), once built; a tab of
        :mod:`app.figures.plots` figures (:class:`app.views.figures.FigureView`) has none: the
        lab draws its own copies of them."""
        raise KeyError(name)

    def lab_build(self, ctx: TabContext) -> Any:
        """Build what the lab shows of this tab (its figures): :meth:`build` by default; a tab
        whose build does more than its figures (an upload endpoint) builds less."""
        return self.build(ctx)

    def build(self, ctx: TabContext) -> Any:
        """Make the tab's content (a Panel viewable); called once, on the document thread."""
        raise NotImplementedError

    def prepare(self, run: RunLike) -> Any:
        """Compute the payload from ``run`` on a worker thread (no Bokeh/Panel calls)."""
        raise NotImplementedError

    def show(self, payload: Any) -> None:
        """Put ``payload`` on screen, in place, on the document thread."""
        raise NotImplementedError
