"""The Explore tab: two-parameter Monte Carlo sweeps that start from the main view's current
scenario and tuning, and load a clicked cell back into it.

- :class:`ExploreTab` (here): the sweep view as a tab of the dashboard;
- :mod:`app.views.explore.sweep`: :class:`ExploreView`, which runs a sweep on a background
  thread and holds its state;
- :mod:`app.views.explore.heatmaps`: what the tab draws, its two heatmaps and its controls.
"""

from __future__ import annotations

from .. import RunLike, TabContext, TabView
from .sweep import ExploreView

__all__ = ["ExploreTab", "ExploreView"]


class ExploreTab(TabView):
    """The sweep view as a tab; the context offers ``load(scenario, tuning)`` and
    ``current() -> (scenario, tuning)`` (the run on screen)."""

    title = "Explore"
    text = ("**What am I looking at?** A sweep: every cell is a Monte Carlo run of the current "
            "scenario with two parameters changed. Try Q scale against R scale, then click a cell "
            "to load it into the other tabs.")

    def __init__(self) -> None:
        self.view: ExploreView | None = None

    def build(self, ctx: TabContext):
        """The sweep view, starting from ``ctx.current()``."""
        self.view = ExploreView(on_load=ctx.load, base=ctx.current)
        return self.view

    def prepare(self, run: RunLike):
        """Nothing per run: a sweep starts from the current view when it starts."""
        return None

    def show(self, payload) -> None:
        """Nothing per run."""
