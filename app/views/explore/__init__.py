"""Explore tab: two-parameter Monte Carlo sweeps (:class:`app.explore.ExploreView`) that start
from the main view's current scenario and tuning, and load a clicked cell back into it."""

from __future__ import annotations

from ..explore import ExploreView
from . import TabView

__all__ = ["ExploreTab"]


class ExploreTab(TabView):
    """The sweep view as a tab; the context offers ``load(scenario, tuning)`` and
    ``current() -> (scenario, tuning)`` (the run on screen)."""

    title = "Explore"
    text = ("**What am I looking at?** A sweep: every cell is a Monte Carlo run of the current "
            "scenario with two parameters changed. Try Q scale against R scale, then click a cell "
            "to load it into the other tabs.")

    def __init__(self) -> None:
        self.view: ExploreView | None = None

    def build(self, ctx):
        """The sweep view, starting from ``ctx.current()``."""
        self.view = ExploreView(on_load=ctx.load, base=ctx.current)
        return self.view

    def prepare(self, run):
        """Nothing per run: a sweep starts from the current view when it starts."""
        return None

    def show(self, payload) -> None:
        """Nothing per run."""
