"""The dashboard's explanations for a student: one short paragraph per view."""

from __future__ import annotations

__all__ = ["COMPARE_EXPLANATION", "INTRO", "VIEW_TEXT"]

INTRO = (
    "A vehicle moves along a line and turns; an IMU measures its acceleration **a** and angular "
    "rate **omega**, with noise and slowly wandering biases **b1**, **b2**. Every aiding interval "
    "a position and an angle measurement arrive. A Kalman filter blends both. Move a slider and "
    "release it: the run is simulated and filtered again. The URL holds the settings: copy it to "
    "share this exact scenario."
)

VIEW_TEXT = {
    "estimates": (
        "**What am I looking at?** The filter's estimates (blue) against the truth (black), with a "
        "shaded band of plus/minus two standard deviations the filter itself predicts. About 95% of "
        "the time the truth should lie inside the band. Position and angle are measured directly and "
        "stay close; velocity and the biases are only inferred, so their bands are wider. With the "
        "smoother overlay on (Filter section), the RTS smoother's estimate (long-dashed vermillion) and its "
        "narrower band use the data after each time as well. Raise T1 or T2 and watch the filter lock "
        "on to the biases (lab figures 6-9)."
    ),
    "truth": (
        "**What am I looking at?** The simulated world (lab figures 1-5): the true motion (Fig. 1-2), "
        "the sensor biases as Gauss-Markov processes (Fig. 3), and what the sensors report (Fig. 4-5): "
        "the IMU readings are buried in noise around the truth, the aiding measurements scatter around "
        "the true position and angle. Grey shading marks an aiding outage."
    ),
    "errors": (
        "**What am I looking at?** Estimation error (estimate minus truth) of each state, with the "
        "filter's own plus/minus two sigma band. A consistent filter keeps the error inside the band "
        "about 95% of the time. NEES compares the error with the covariance (it needs the truth); NIS "
        "does the same for the innovations (it does not). Both should stay between the dashed chi-square "
        "bounds. With the smoother overlay on, the RTS smoother's error (long-dashed vermillion) and its "
        "band are drawn too: smaller, because it also uses the measurements that come later. Mistune Q "
        "or R and watch them leave the band."
    ),
    "ins": (
        "**What am I looking at?** A free-running INS integrates the raw IMU readings without any "
        "aiding (red): its errors grow without bound because the biases and noise are integrated "
        "(once for velocity, twice for position). The Kalman filter (blue) stays near zero. Switch "
        "on an outage: inside the grey window the filter has no aiding, its error and its band grow "
        "like the INS's, and shrink again when the aiding returns. The smoother overlay adds the RTS "
        "smoother's error (long-dashed vermillion) and its band, computed from the whole run.\n\n"
        "**Try this:** switch on an outage and the smoother overlay (Filter section): inside the grey "
        "window the filter's band balloons until the aiding returns, while the smoother's stays narrow "
        "and bulges only mid-outage, because it knows where the vehicle was when the aiding came back: "
        "the textbook case of using the future."
    ),
    "compare": (
        "**What am I looking at?** The same data filtered by the direct (total-state) filter and by "
        "the indirect (error-state) filters, feedforward and feedback. Left and right look the same; "
        "the bottom plot shows their difference for every state."
    ),
}

COMPARE_EXPLANATION = (
    "For this linear model the indirect filter is only a change of variables of the direct one "
    "(error = state minus INS), so both compute the same gains, covariances and estimates. What is "
    "left, around 1e-12, is floating-point rounding; the lab report's \"indirect was worse\" came "
    "from a different implementation or tuning, not from the method."
)
