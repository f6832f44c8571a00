"""Truth and sensors tab (lab Fig. 1-5): the simulated motion, biases and measurements."""

from __future__ import annotations

from .figures import FigureView
from .texts import VIEW_TEXT

__all__ = ["TruthView"]


class TruthView(FigureView):
    """The true motion, the Gauss-Markov biases, and what the IMU and the aiding report."""

    title = "Truth and sensors (Fig. 1-5)"
    text = VIEW_TEXT["truth"]
    rows = (("fig1_a", "fig1_omega"), ("fig2_x", "fig2_v", "fig2_theta"), ("fig3_b1", "fig3_b2"),
            ("fig4_a", "fig4_x"), ("fig5_omega", "fig5_theta"))
