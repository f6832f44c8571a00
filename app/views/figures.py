"""The base of the figure tabs: rows of :mod:`app.figures.plots` figures filled from a run's series."""

from __future__ import annotations

from typing import Any

import panel as pn

from ..figures.common import ROW_CSS, figure_pane
from . import RunLike, TabContext, TabView

__all__ = ["FigureView", "note_pane"]


def note_pane(name: str, markdown: bool = False):
    """An empty text pane of a tab (a table, a sentence), filled by :meth:`FigureView.show`."""
    cls = pn.pane.Markdown if markdown else pn.pane.HTML
    return cls("", sizing_mode="stretch_width", name=name, margin=(0, 10))


class FigureView(TabView):
    """A tab of figures. Subclasses set :attr:`title`, :attr:`text` and :attr:`rows` (figure
    keys of :mod:`app.figures.plots`), and may add text panes by overriding :meth:`extras` and
    :meth:`texts`.

    It draws through its context's ``figs`` (the session's :class:`app.figures.plots.Figures`)
    and ``push(serial, data)``, and reads the run's ``series`` and ``serial``
    (:class:`app.views.RunLike`).
    """

    #: Rows of figure keys (each row wraps on narrow screens).
    rows: tuple[tuple[str, ...], ...] = ()
    #: The session's context (set by :meth:`build`).
    ctx: TabContext

    def __init__(self) -> None:
        self.panes: dict[str, Any] = {}

    def figure_keys(self) -> list[str]:
        """Every figure key of this tab, in order."""
        return [k for row in self.rows for k in row]

    def figure_names(self) -> tuple[str, ...]:
        """The figures a lab step may show: every figure key of the tab."""
        return tuple(k for row in type(self).rows for k in row)

    def source_keys(self) -> list[str]:
        """The source keys this tab's figures draw (available once built)."""
        return self.ctx.figs.sources_of(self.figure_keys())

    def extras(self) -> list:
        """Objects shown after the figures (made in :meth:`build`); none by default."""
        return []

    def texts(self, run: RunLike) -> dict[str, str]:
        """``{pane name: text}`` for the panes of :meth:`extras` (on the worker thread)."""
        return {}

    def build(self, ctx: TabContext) -> pn.viewable.Viewable:
        """The tab's figures, row by row (each row a wrapping flex box), then :meth:`extras`."""
        self.ctx = ctx
        rows = [pn.Row(*(figure_pane(ctx.figs.figure(k)) for k in row), sizing_mode="stretch_width",
                       margin=0, stylesheets=[ROW_CSS]) for row in self.rows]
        return pn.Column(*rows, *self.extras(), sizing_mode="stretch_width", margin=0)

    def prepare(self, run: RunLike) -> dict:
        """The run's series of this tab's sources and its texts (worker thread); with the
        ``smooth`` switch on (``run.values``), the smoother overlay's series too (the smoother
        runs once per run, :attr:`app.page.results.RunResult.smoothed`; off, it does not run)."""
        keys = self.source_keys()
        overlay = self.ctx.figs.overlay_sources(self.figure_keys())
        smooth = bool(overlay) and bool(run.values.get("smooth"))
        data = run.series(keys + overlay if smooth else keys)
        return {"serial": run.serial, "data": data, "texts": self.texts(run), "smooth": smooth}

    def show(self, payload: dict) -> None:
        """Show or hide the smoother overlay (made the first time it is shown), swap the series
        into the sources that do not show this run yet; set the texts."""
        self.ctx.figs.show_overlay(self.figure_keys(), payload.get("smooth", False))
        self.ctx.push(payload["serial"], payload["data"])
        for name, text in payload["texts"].items():
            pane = self.panes.get(name)
            if pane is not None and pane.object != text:
                pane.object = text
