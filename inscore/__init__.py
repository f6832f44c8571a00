"""inscore: the INS + Kalman filter engine of the TTK5 lab 2 (Tasks 1-5).

The conventions, stated once (details in :mod:`inscore.model.scenario`):

* truth ``x' = v``, ``v' = a``, ``theta' = omega``;
* IMU ``a_m = a + b1 + w1``, ``omega_m = omega + b2 + w3`` -- the bias adds to the
  reading; biases are first-order Gauss-Markov ``b' = -b/T + w``;
* noise given as continuous densities ``q1..q4`` (w1..w4) and ``r1, r2`` (aiding);
  an IMU sample's white noise has variance ``q/h`` so its effect ``q h`` is the
  filter's ``Qd = h Q``: changing ``h`` never changes the physics;
* filter state ``[x, v, b1, theta, b2]``; direct, indirect-feedforward and
  indirect-feedback filters give identical results for this linear model.

Typical use::

    import inscore
    sim = inscore.simulate(inscore.Scenario(), seed=1)
    est = inscore.run_filter(sim, mode="direct")
    print(inscore.summarize(est, sim))

Start-up time: ``import inscore`` takes numpy, scipy.linalg and numba, which a run needs.
scipy.stats, scipy.signal, scipy.optimize and allantools are imported inside the functions
that use them (the Allan tools and fits): at import they cost ~0.9 s here, which every
``inscore`` command, even ``--help``, and every dashboard process paid (``inscore --help``
1.7-1.9 s before, 0.8-0.9 s after, this machine). The chi-square bands and the whiteness
test's p-value come from scipy.special, with scipy.stats' own formulas: every dashboard page
draws them.
"""

from .discretize import Model, build_model, continuous_model, euler, exact, gauss_markov
from .evaluate.metrics import Summary, chi2_bounds, fraction_inside, nees, rmse, summarize
from .evaluate.montecarlo import MonteCarloResult, run_monte_carlo
from .io import load_npz, save_csv, save_npz
from .kalman import CovarianceSequence, covariance_sequence, predict, reference_filter, update
from .kalman.modes import MODES, Estimate, free_ins, run_filter
from .kalman.quadratic import nis
from .model.errors import InscoreValueError, InscoreWarning
from .model.profiles import PROFILES
from .model.scenario import MAX_STEPS, Scenario, euler_variance_inflation
from .model.tuning import Tuning
from .model.values import STATE_NAMES, STATE_UNITS
from .simulate import Simulation, simulate

__version__ = "0.1.0"


def warm_up() -> None:
    """Compile (or load from numba's cache) every compiled kernel: one tiny run of each mode,
    NEES, a two-run Monte Carlo, the RTS smoother and the gain history. ``scripts/install.sh``
    calls it once, so no user's first request pays for compilation."""
    from .kalman.analysis import gain_history
    from .kalman.smoother import smooth

    sc = Scenario(duration=1)
    sim = simulate(sc)
    for mode in MODES:
        est = run_filter(sim, mode=mode)
    run_filter(sim).x_ins  # noqa: B018  (the free INS of a direct run)
    nees(sim.x_true, est.x_hat, est.P)
    run_monte_carlo(sc, runs=2)
    smooth(est)
    smooth(est, u=sim.u)  # the general mean pass
    gain_history(est)


__all__ = [
    "MAX_STEPS",
    "MODES",
    "PROFILES",
    "STATE_NAMES",
    "STATE_UNITS",
    "CovarianceSequence",
    "Estimate",
    "InscoreValueError",
    "InscoreWarning",
    "Model",
    "MonteCarloResult",
    "Scenario",
    "Simulation",
    "Summary",
    "Tuning",
    "build_model",
    "chi2_bounds",
    "continuous_model",
    "covariance_sequence",
    "euler",
    "euler_variance_inflation",
    "exact",
    "fraction_inside",
    "free_ins",
    "gauss_markov",
    "load_npz",
    "nees",
    "nis",
    "predict",
    "reference_filter",
    "rmse",
    "run_filter",
    "run_monte_carlo",
    "save_csv",
    "save_npz",
    "simulate",
    "summarize",
    "update",
    "warm_up",
]

# --- real sensors: datasheet grades, the Allan deviation, fitting a recording (issue 11) ------
from . import sensors  # noqa: E402
from .sensors import allan, recording  # noqa: E402
from .sensors import fit as allan_fit  # noqa: E402
from .sensors.allan import (  # noqa: E402
    GM_PEAK_RATIO,
    GM_PEAK_TAU,
    AllanCurve,
    AllanResult,
    adev_closed_form,
    allan_deviation,
    allan_of_series,
    bias_instability_region,
    read_white_noise,
    still_error,
    still_errors,
)
from .sensors.fit import FitParam, SensorFit, fit_allan, fit_recording, fit_text  # noqa: E402
from .sensors.grades import (  # noqa: E402
    AIDING_GRADES,
    SENSOR_GRADES,
    AidingGrade,
    DatasheetFigures,
    SensorGrade,
    aiding_grade,
    datasheet_figures,
    sensor_grade,
)
from .sensors.recording import parse_recording, read_recording  # noqa: E402

__all__ += [
    "AIDING_GRADES",
    "GM_PEAK_RATIO",
    "GM_PEAK_TAU",
    "SENSOR_GRADES",
    "AidingGrade",
    "AllanCurve",
    "AllanResult",
    "DatasheetFigures",
    "FitParam",
    "SensorFit",
    "SensorGrade",
    "adev_closed_form",
    "aiding_grade",
    "allan",
    "allan_deviation",
    "allan_fit",
    "allan_of_series",
    "bias_instability_region",
    "datasheet_figures",
    "fit_allan",
    "fit_recording",
    "fit_text",
    "parse_recording",
    "read_recording",
    "read_white_noise",
    "recording",
    "sensor_grade",
    "sensors",
    "still_error",
    "still_errors",
]

# The mathematics on screen (issue 10): the RTS smoother with the input.
from .kalman.smoother import Smoothed, smooth  # noqa: E402

__all__ += ["Smoothed", "smooth"]
from .evaluate.consistency import Whiteness, monte_carlo_series, whiteness  # noqa: E402
from .kalman.analysis import (  # noqa: E402
    FilterStep,
    GainHistory,
    SteadyState,
    filter_step,
    gain_history,
    steady_state,
)

__all__ += ["FilterStep", "GainHistory", "SteadyState", "Whiteness", "filter_step", "gain_history",
            "monte_carlo_series", "steady_state", "whiteness"]
