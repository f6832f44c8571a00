"""Errors and consistency tab: estimation errors with +-2 sigma, NEES, NIS and the RMSE table."""

from __future__ import annotations

import panel as pn

from .figures import FigureView, note_pane
from .texts import VIEW_TEXT

__all__ = ["ErrorsView"]

TABLE_CSS = """
table.inscore-summary { border-collapse: collapse; font-size: 13px; margin: 4px 0; }
table.inscore-summary th, table.inscore-summary td { border-bottom: 1px solid #ddd; padding: 3px 10px;
  text-align: right; }
table.inscore-summary th:first-child, table.inscore-summary td:first-child { text-align: left; }
"""


class ErrorsView(FigureView):
    """Every state's error and band, NEES and NIS with chi-square bounds, and the summary table."""

    title = "Errors and consistency"
    text = VIEW_TEXT["errors"]
    rows = (("err_x", "err_v", "err_theta"), ("err_b1", "err_b2"), ("nees", "nis"))

    def extras(self) -> list:
        """The RMSE/sigma table under its heading."""
        table = self.panes["table"] = note_pane("summary")
        table.stylesheets = [TABLE_CSS]
        return [pn.pane.HTML("<b>RMSE and the filter's own sigma, per state</b>", margin=(4, 10)), table]

    def texts(self, run) -> dict[str, str]:
        """The table of the run."""
        return {"table": run.table}
