"""Compare tab: the direct and both indirect filters on the same data, and their difference.

The tab runs the filters it needs itself (:meth:`app.page.results.RunResult.estimate`, a few
milliseconds for the lab), whatever mode the sidebar selects.
"""

from __future__ import annotations

import inscore

from .figures import FigureView, note_pane
from .texts import VIEW_TEXT

__all__ = ["CompareView"]


class CompareView(FigureView):
    """Position error of each filter, and the direct - indirect difference of every state."""

    title = "Compare filters"
    text = VIEW_TEXT["compare"]
    rows = (("cmp_direct", "cmp_indirect"), ("cmp_diff",))

    def extras(self) -> list:
        """The largest difference and why it is rounding."""
        self.panes["compare"] = note_pane("compare", markdown=True)
        return [self.panes["compare"]]

    def prepare(self, run) -> dict:
        """Run the modes the run lacks (worker thread), then the series and the text."""
        for mode in inscore.MODES:
            run.estimate(mode)
        return super().prepare(run)

    def texts(self, run) -> dict[str, str]:
        """The compare text of the run."""
        return {"compare": run.compare}
