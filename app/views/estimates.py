"""Estimates tab (lab Fig. 6-9): the filter's estimates against the truth, with +-2 sigma."""

from __future__ import annotations

from .figures import FigureView
from .texts import VIEW_TEXT

__all__ = ["EstimatesView"]


class EstimatesView(FigureView):
    """Position, velocity, angle and both biases: estimate, truth and band."""

    title = "Estimates (Fig. 6-9)"
    text = VIEW_TEXT["estimates"]
    rows = (("est_x", "est_v", "est_theta"), ("est_b1", "est_b2"))
