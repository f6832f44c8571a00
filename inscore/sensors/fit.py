r"""Fitting a sensor to an Allan curve: ``q_white``, ``q_bias`` and ``T`` by weighted least squares.

The model is :func:`inscore.sensors.allan.adev_closed_form` (white noise plus a first-order
Gauss-Markov bias). Each point of the overlapping Allan variance ``AVAR(tau_i)`` is
chi-square distributed with ``edf_i`` degrees of freedom (Greenhall), so ``ln AVAR`` has a
standard deviation of about ``sqrt(2 / edf_i)``; the fit minimises

.. math::  \sum_i \frac{edf_i}{2}\,\bigl(\ln AVAR_i - \ln AVAR_{model}(\tau_i; q_w, q_b, T)\bigr)^2

over ``ln q_w, ln q_b, ln T`` (``scipy.optimize.least_squares``), from the best of a grid of
``T`` where the model is linear in ``q_w`` and ``sigma^2`` (non-negative least squares).
A white-noise-only model is fitted too; the bias is kept when it lowers the chi-square by more
than :data:`BIAS_DELTA_CHI2`. The 95 % intervals come from the Jacobian's covariance, scaled by
the reduced chi-square when that exceeds 1 (the points at octave-spaced ``tau`` are nearly,
not fully, independent: their errors are taken as correlated by :data:`OCTAVE_CORRELATION`
between neighbours, a generalised least squares); in log space, so they are asymmetric and
never include 0. A ``T`` longer than the recording can show is reported with an open upper end.

Measured coverage of the 95 % intervals (40 simulated recordings per case, both sensors: the
consumer and gnss-ins-sim low grades and the lab at an hour or 600 s, and white + T = 20 s):
``q_white`` 97-100 %, ``q_bias`` 90-97 %, ``T`` 87-95 %; a white-only recording showed a
bias in 0 of 30. The closed form is for continuous averaging: when ``T`` is only ~20 samples
(the lab's T2 = 0.2 s at h = 0.01 s) the fitted ``T`` is biased by ~10 % and its interval
holds the truth less often.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import cholesky, solve_triangular

from .allan import AllanCurve, adev_closed_form, allan_of_series, gm_bracket
from .grades import datasheet_figures
from .recording import check_length

__all__ = ["BIAS_DELTA_CHI2", "OCTAVE_CORRELATION", "FitParam", "SensorFit", "fit_allan",
           "fit_recording", "fit_text"]

#: The chi-square improvement (for two more parameters) needed to report a bias.
BIAS_DELTA_CHI2 = 12.0
#: Correlation of the ``ln AVAR`` errors of neighbouring octaves (see :func:`fit_allan`).
OCTAVE_CORRELATION = 0.5
_Z95 = 1.959964


@dataclass(frozen=True)
class FitParam:
    """A fitted value with its 95 % interval ``[low, high]`` (``high`` may be ``inf``)."""

    value: float
    low: float
    high: float

    def contains(self, x: float) -> bool:
        """True when ``x`` lies inside the interval."""
        return self.low <= x <= self.high

    def __str__(self) -> str:
        hi = "inf" if math.isinf(self.high) else f"{self.high:.3g}"
        return f"{self.value:.3g} [{self.low:.3g}, {hi}]"


@dataclass(frozen=True)
class SensorFit:
    """The fit of one sensor's Allan curve."""

    sensor: str
    """``"accel"`` or ``"gyro"``."""
    q_white: FitParam
    """White-noise density (m^2/s^3 or rad^2/s): q1 or q3."""
    q_bias: FitParam | None
    """Bias driving density (m^2/s^5 or rad^2/s^3): q2 or q4; ``None``: no bias detected."""
    T: FitParam | None
    """Bias correlation time (s): T1 or T2."""
    chi2: float
    dof: int
    curve: AllanCurve
    tau_max: float

    def fields(self, T_default: float = 100.0) -> dict[str, float]:
        """The Scenario fields (``q1, q2, T1`` or ``q3, q4, T2``); with no bias detected the
        bias density is 0 and ``T`` is ``T_default`` (it then has no effect)."""
        names = ("q1", "q2", "T1") if self.sensor == "accel" else ("q3", "q4", "T2")
        qb = 0.0 if self.q_bias is None else self.q_bias.value
        T = T_default if self.T is None else self.T.value
        return dict(zip(names, (self.q_white.value, qb, T), strict=True))

    def model(self, tau) -> np.ndarray:
        """The fitted closed form at ``tau``."""
        qb = 0.0 if self.q_bias is None else self.q_bias.value
        T = 1.0 if self.T is None else self.T.value
        return adev_closed_form(tau, self.q_white.value, qb, T)


def _model_log(theta, tau):
    qw, qb, T = np.exp(theta)
    return np.log(qw / tau + 0.5 * qb * T * (T / tau) ** 2 * gm_bracket(tau / T))


def _interval(theta, cov, i, upper_open=False) -> FitParam:
    sd = math.sqrt(cov[i, i]) if np.isfinite(cov[i, i]) and cov[i, i] >= 0 else math.inf
    lo = math.exp(theta[i] - _Z95 * sd) if math.isfinite(sd) else 0.0
    hi = math.inf if upper_open or not math.isfinite(sd) else math.exp(min(theta[i] + _Z95 * sd, 700))
    return FitParam(float(math.exp(theta[i])), lo, hi)


def fit_allan(curve: AllanCurve, sensor: str, tau_max: float | None = None,
              rho: float = OCTAVE_CORRELATION) -> SensorFit:
    """Fit white noise (+ a Gauss-Markov bias) to ``curve`` up to ``tau_max`` (module docstring).

    Parameters
    ----------
    curve : AllanCurve
        Overlapping ADEV with its edf (:func:`inscore.sensors.allan.allan_of_series`).
    sensor : str
        ``"accel"`` or ``"gyro"`` (names the Scenario fields).
    tau_max : float, optional
        Longest ``tau`` used (s); default all of the curve.
    rho : float
        Assumed correlation of neighbouring octaves' errors (the overlapping ADEV at ``tau`` and
        ``2 tau`` share their data), decaying as ``rho^|i-j|``: generalised least squares.

    Returns
    -------
    SensorFit
    """
    from scipy.optimize import least_squares, nnls  # imported here: start-up time (inscore/__init__.py)

    keep = np.ones(len(curve.tau), bool) if tau_max is None else curve.tau <= tau_max * (1 + 1e-9)
    tau, avar, edf = curve.tau[keep], curve.adev[keep] ** 2, curve.edf[keep]
    y, s = np.log(avar), np.sqrt(2.0 / edf)
    n = len(tau)
    k = np.arange(n)
    L = cholesky(rho ** np.abs(k[:, None] - k[None, :]), lower=True)

    def decor(r):  # residuals / s, decorrelated across octaves
        return solve_triangular(L, r / s, lower=True)

    # white noise only: ln q = generalised-least-squares mean of ln(AVAR tau)
    a1 = decor(np.ones(n))
    lq = float(a1 @ decor(y + np.log(tau)) / (a1 @ a1))
    chi2_w = float(np.sum(decor(y + np.log(tau) - lq) ** 2))
    var_w = 1.0 / (a1 @ a1) * max(1.0, chi2_w / max(n - 1, 1))
    white = FitParam(math.exp(lq), math.exp(lq - _Z95 * math.sqrt(var_w)),
                     math.exp(lq + _Z95 * math.sqrt(var_w)))
    tmax = float(tau[-1])
    fit = SensorFit(sensor, white, None, None, chi2_w, n - 1, curve, tmax)
    if n < 5:
        return fit
    # white + Gauss-Markov: start from a grid of T, linear (NNLS) in q_w and sigma^2
    best = None
    for T in np.geomspace(tau[0], 100 * tmax, 30):
        A = np.column_stack([1.0 / tau, (T / tau) ** 2 * gm_bracket(tau / T)]) / (avar * s)[:, None]
        coef, _ = nnls(A, 1.0 / s)
        if coef[0] <= 0 or coef[1] <= 0:
            continue
        theta = np.log([coef[0], 2 * coef[1] / T, T])
        c2 = float(np.sum(decor(y - _model_log(theta, tau)) ** 2))
        if best is None or c2 < best[0]:
            best = (c2, theta)
    if best is None:
        return fit
    lo_T, hi_T = math.log(tau[0] / 10), math.log(1e3 * tmax)
    theta0 = best[1].copy()
    theta0[2] = np.clip(theta0[2], lo_T + 1e-6, hi_T - 1e-6)
    res = least_squares(lambda th: decor(y - _model_log(th, tau)), theta0,
                        bounds=([-np.inf, -np.inf, lo_T], [np.inf, np.inf, hi_T]), x_scale="jac")
    chi2_gm = float(2 * res.cost)
    if chi2_w - chi2_gm <= BIAS_DELTA_CHI2:
        return fit
    J = res.jac
    try:
        cov = np.linalg.inv(J.T @ J) * max(1.0, chi2_gm / max(n - 3, 1))
    except np.linalg.LinAlgError:
        cov = np.full((3, 3), np.inf)
    t_open = res.x[2] > hi_T - 0.05 or math.exp(res.x[2]) > 10 * tmax
    return SensorFit(sensor, _interval(res.x, cov, 0), _interval(res.x, cov, 1),
                     _interval(res.x, cov, 2, upper_open=t_open), chi2_gm, n - 3, curve, tmax)


def fit_text(fit: SensorFit) -> str:
    """The fit of one sensor as a few lines (values with their 95 % intervals)."""
    q = ("q1", "q2", "T1") if fit.sensor == "accel" else ("q3", "q4", "T2")
    lines = [f"{fit.sensor}: tau {fit.curve.tau[0]:.3g} .. {fit.tau_max:.3g} s, "
             f"chi2 {fit.chi2:.3g} on {fit.dof} dof",
             f"  {q[0]} (white) {fit.q_white}"]
    if fit.q_bias is None:
        lines.append(f"  no Gauss-Markov bias detected up to tau = {fit.tau_max:.3g} s: {q[1]} = 0")
    else:
        lines.append(f"  {q[1]} (bias) {fit.q_bias}")
        lines.append(f"  {q[2]} (s) {fit.T}")
    f = fit.fields()
    qw, qb, T = f[q[0]], f[q[1]], f[q[2]]
    fig = datasheet_figures(qw, qb, qw, qb, T, T)
    if fit.sensor == "accel":
        lines.append(f"  = VRW {fig.vrw:.3g} m/s/√h ({fig.accel_nd:.3g} µg/√Hz), "
                     f"bias σ {fig.accel_bias:.3g} µg")
    else:
        lines.append(f"  = ARW {fig.arw:.3g} °/√h ({fig.gyro_nd:.3g} °/s/√Hz), "
                     f"bias σ {fig.gyro_bias:.3g} °/h")
    return "\n".join(lines)


def fit_recording(rec: dict, tau_max: float | None = None) -> dict[str, SensorFit]:
    """Fit each sensor of a recording (:func:`inscore.sensors.recording.read_recording`) up to
    ``tau_max`` (default a tenth of its length; a longer one than that is refused)."""
    out = {}
    for key, s in rec.items():
        top = check_length(s, tau_max)
        curve = allan_of_series(s.y - s.y.mean(), s.h, longest=top / s.duration)
        out[key] = fit_allan(curve, key, tau_max=top)
    return out
