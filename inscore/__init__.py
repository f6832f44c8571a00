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

The packages, bottom to top (each imports only those below it; this module only re-exports,
and :data:`__all__` is the public API): :mod:`inscore.arrays` and :mod:`inscore.caches`;
:mod:`inscore.model` (what a run is made of); :mod:`inscore.discretize`,
:mod:`inscore.simulate` and :mod:`inscore.io`; :mod:`inscore.kalman` (the filters, the
smoother, the analysis); :mod:`inscore.evaluate` (metrics, consistency, Monte Carlo);
:mod:`inscore.sensors` (grades, Allan deviation, recordings, fits); :mod:`inscore.fields`
(the parameter table); :mod:`inscore.lab` (the guided lab: its file, quantities and checks);
:mod:`inscore.sweep`; :mod:`inscore.cli`. The engine never imports
panel, bokeh or the dashboard (``app``).

Start-up: ``import inscore`` takes numpy, scipy.linalg and numba, which a run needs.
scipy.stats, scipy.signal and scipy.optimize are imported inside the functions
that use them (the Allan tools and fits), so every ``inscore`` command, ``--help`` included,
and every dashboard process starts without them. The chi-square bands and the whiteness
test's p-value come from scipy.special, with scipy.stats' own formulas, because every
dashboard page draws them.
"""

from . import sensors
from .discretize import Model, build_model, continuous_model, euler, exact, gauss_markov
from .evaluate.consistency import Whiteness, monte_carlo_series, whiteness
from .evaluate.metrics import Summary, chi2_bounds, fraction_inside, nees, rmse, summarize
from .evaluate.montecarlo import MonteCarloResult, run_monte_carlo
from .io import load_npz, save_csv, save_npz
from .kalman.analysis import FilterStep, GainHistory, SteadyState, filter_step, gain_history, steady_state
from .kalman.modes import MODES, Estimate, free_ins, run_filter
from .kalman.quadratic import nis
from .kalman.reference import predict, reference_filter, update
from .kalman.sequence import CovarianceSequence, covariance_sequence
from .kalman.smoother import Smoothed, smooth
from .lab.format import LabFileError, default_lab, parse_lab, read_lab
from .model.errors import InscoreValueError, InscoreWarning
from .model.profiles import PROFILES
from .model.scenario import MAX_STEPS, Scenario, euler_variance_inflation, snap_aid_interval, step_count
from .model.tuning import Tuning
from .model.values import STATE_NAMES, STATE_UNITS
from .sensors import allan, recording
from .sensors import fit as allan_fit
from .sensors.allan import (
    GM_PEAK_RATIO,
    GM_PEAK_TAU,
    AllanCurve,
    AllanResult,
    IEEEReadings,
    adev_closed_form,
    allan_deviation,
    allan_of_series,
    bias_instability_region,
    ieee_readings,
    read_white_noise,
    still_error,
    still_errors,
)
from .sensors.fit import FitParam, SensorFit, fit_allan, fit_recording, fit_text
from .sensors.grades import (
    AIDING_GRADES,
    SENSOR_GRADES,
    AidingGrade,
    DatasheetFigures,
    SensorGrade,
    aiding_grade,
    datasheet_figures,
    sensor_grade,
)
from .sensors.recording import parse_export, parse_recording, read_recording
from .simulate import Simulation, simulate
from .warmup import warm_up

#: The version, written only here: pyproject.toml reads it (``[tool.setuptools.dynamic]``) and
#: ``inscore --version`` prints the installed package's.
__version__ = "0.1.0"

__all__ = [
    "AIDING_GRADES",
    "GM_PEAK_RATIO",
    "GM_PEAK_TAU",
    "IEEEReadings",
    "MAX_STEPS",
    "MODES",
    "PROFILES",
    "SENSOR_GRADES",
    "STATE_NAMES",
    "STATE_UNITS",
    "AidingGrade",
    "AllanCurve",
    "AllanResult",
    "CovarianceSequence",
    "DatasheetFigures",
    "Estimate",
    "FilterStep",
    "FitParam",
    "GainHistory",
    "InscoreValueError",
    "InscoreWarning",
    "LabFileError",
    "Model",
    "MonteCarloResult",
    "Scenario",
    "SensorFit",
    "SensorGrade",
    "Simulation",
    "Smoothed",
    "SteadyState",
    "Summary",
    "Tuning",
    "Whiteness",
    "adev_closed_form",
    "aiding_grade",
    "allan",
    "allan_deviation",
    "allan_fit",
    "allan_of_series",
    "bias_instability_region",
    "build_model",
    "chi2_bounds",
    "continuous_model",
    "covariance_sequence",
    "datasheet_figures",
    "default_lab",
    "euler",
    "euler_variance_inflation",
    "exact",
    "filter_step",
    "fit_allan",
    "fit_recording",
    "fit_text",
    "ieee_readings",
    "fraction_inside",
    "free_ins",
    "gain_history",
    "gauss_markov",
    "load_npz",
    "monte_carlo_series",
    "nees",
    "nis",
    "parse_export",
    "parse_lab",
    "parse_recording",
    "predict",
    "read_lab",
    "read_recording",
    "read_white_noise",
    "recording",
    "reference_filter",
    "rmse",
    "run_filter",
    "run_monte_carlo",
    "save_csv",
    "save_npz",
    "sensor_grade",
    "sensors",
    "simulate",
    "smooth",
    "snap_aid_interval",
    "steady_state",
    "step_count",
    "still_error",
    "still_errors",
    "summarize",
    "update",
    "warm_up",
    "whiteness",
]
