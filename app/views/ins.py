"""INS drift tab: the free-running INS against the Kalman filter, outages shaded."""

from __future__ import annotations

from .figures import FigureView
from .texts import VIEW_TEXT

__all__ = ["InsView"]


class InsView(FigureView):
    """Position and angle error of the free INS and of the filter."""

    title = "INS drift and outages"
    text = VIEW_TEXT["ins"]
    rows = (("ins_x",), ("ins_theta",))
