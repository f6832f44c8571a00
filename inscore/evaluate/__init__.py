"""Is the filter right? Accuracy and consistency of filter runs against the truth and against
their own covariances: RMSE, NEES, NIS and their chi-square bands, the innovations'
whiteness, and Monte Carlo averages over independent runs.

It owns the statistics of finished runs (it runs filters only to average them, in
:func:`run_monte_carlo`); it must not change how a filter runs (:mod:`inscore.kalman`, which
it imports and which never imports it) nor know about sensors, sweeps or the command line.
"""

from .consistency import Whiteness, monte_carlo_series, whiteness
from .metrics import Summary, chi2_bounds, fraction_inside, nees, nis, quadratic_form, rmse, summarize
from .montecarlo import MonteCarloResult, run_monte_carlo

__all__ = [
    "MonteCarloResult",
    "Summary",
    "Whiteness",
    "chi2_bounds",
    "fraction_inside",
    "monte_carlo_series",
    "nees",
    "nis",
    "quadratic_form",
    "rmse",
    "run_monte_carlo",
    "summarize",
    "whiteness",
]
