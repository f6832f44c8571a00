"""The dashboard's "Explore" tab: a two-parameter Monte Carlo sweep with heatmaps.

Stub with the final constructor; the real view follows.
"""

from __future__ import annotations

from collections.abc import Callable

import panel as pn
import param

import inscore

__all__ = ["ExploreView"]


class ExploreView(pn.viewable.Viewer):
    """Sweep two Scenario/Tuning parameters and show RMSE and NEES-consistency heatmaps.

    ``on_load(scenario, tuning)`` is called when the user clicks a heatmap cell; the
    dashboard loads that point into its main view.
    """

    status = param.String(default="Not built yet.")

    def __init__(self, on_load: Callable[[inscore.Scenario, inscore.Tuning], None] | None = None,
                 **params):
        super().__init__(**params)
        self._on_load = on_load

    def __panel__(self):
        """The view's layout."""
        return pn.Column(pn.pane.Markdown("### Explore\n" + self.status))
