r"""Fitting a sensor to an Allan curve: ``q_white``, ``q_bias`` and ``T`` by weighted least squares,
beside the IEEE readings of the same curve (:func:`inscore.sensors.allan.ieee_readings`).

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

A recording (:func:`fit_recording`) is fitted from the first tau its own filtering has not
bent (the IEEE readings detect those taus), and :meth:`SensorFit.agreement` says over which tau
range the fitted model stays within :data:`AGREEMENT` of the measured curve, and
:meth:`SensorFit.outside` what lies beyond it (a flicker floor or a random walk the model
cannot follow); :func:`fit_text` prints all of it with what the chi-square means.

Measured coverage of the 95 % intervals (40 simulated recordings per case, both sensors: the
consumer and gnss-ins-sim low grades and the lab at an hour or 600 s, and white + T = 20 s):
``q_white`` 97-100 %, ``q_bias`` 90-97 %, ``T`` 87-95 %; a white-only recording showed a
bias in 0 of 30. The closed form is for continuous averaging: when ``T`` is only ~20 samples
(the lab's T2 = 0.2 s at h = 0.01 s) the fitted ``T`` is biased by ~10 % and its interval
holds the truth less often.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.linalg import cholesky, solve_triangular

from .allan import (
    RRW_READ_TAU,
    AllanCurve,
    IEEEReadings,
    adev_closed_form,
    allan_of_series,
    gm_bracket,
    ieee_readings,
)
from .grades import G0, datasheet_figures
from .recording import Progress, check_length

__all__ = ["AGREEMENT", "BIAS_DELTA_CHI2", "OCTAVE_CORRELATION", "RECORDING_MAX_SAMPLES", "FitParam",
           "SensorFit", "chi2_text", "fit_allan", "fit_recording", "fit_text", "readings_text"]

#: The chi-square improvement (for two more parameters) needed to report a bias.
BIAS_DELTA_CHI2 = 12.0
#: Correlation of the ``ln AVAR`` errors of neighbouring octaves (see :func:`fit_allan`).
OCTAVE_CORRELATION = 0.5
_Z95 = 1.959964
#: How close (relative) the fitted model must stay to the measured curve to count as following it.
AGREEMENT = 0.25
#: A recording's ADEV is computed on its own samples up to this length (block means beyond):
#: its shortest taus are where the phone's filtering shows.
RECORDING_MAX_SAMPLES = 20_000_000
_DEG = math.pi / 180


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
    ieee: IEEEReadings | None = None
    """The IEEE readings of :attr:`curve` (:func:`inscore.sensors.allan.ieee_readings`)."""
    tau_min: float | None = None
    """Shortest ``tau`` fitted (s); ``None``: the curve's first."""
    source: str = ""
    """Where the samples came from (file and column; :attr:`inscore.sensors.Series.source`)."""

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

    def agreement(self, tol: float = AGREEMENT) -> tuple[float, float] | None:
        """The widest tau range ``(low, high)`` (s), from the points fitted on, over which the
        model stays within ``tol`` (relative) of the measured curve; ``None``: nowhere."""
        tau, ad = self.curve.tau, self.curve.adev
        lo = 0 if self.tau_min is None else int(np.searchsorted(tau, self.tau_min * (1 - 1e-9)))
        ok = np.abs(self.model(tau) / ad - 1) <= tol
        ok[:lo] = False
        best, i = None, 0
        while i < len(ok):
            if ok[i]:
                k = i
                while k + 1 < len(ok) and ok[k + 1]:
                    k += 1
                if best is None or tau[k] / tau[i] > tau[best[1]] / tau[best[0]]:
                    best = (i, k)
                i = k + 1
            else:
                i += 1
        return None if best is None else (float(tau[best[0]]), float(tau[best[1]]))

    def outside(self, tol: float = AGREEMENT) -> list[str]:
        """Sentences on what lies outside :meth:`agreement`'s range: the taus bent by the
        sensor's filtering, and where and how the measured curve leaves the model."""
        tau, ad = self.curve.tau, self.curve.adev
        out = []
        r = self.ieee
        if r is not None and r.bent_below is not None:
            how = ("lies under the -1/2 line (the sensor low-passes or decimates its samples)"
                   if r.bent_kind == "flatter" else "falls faster than -1/2 (quantization)")
            out.append(f"below {r.bent_below:.3g} s the curve {how}: those taus are left out "
                       f"of the noise density and of the fit.")
        rng = self.agreement(tol)
        if rng is None:
            out.append(f"the model stays nowhere within {tol:.0%} of the measured curve.")
            return out
        lo, hi = rng
        first = tau[0] if self.tau_min is None else self.tau_min
        if lo > first * (1 + 1e-9):
            out.append(f"below {lo:.3g} s the model misses the measured curve by more than "
                       f"{tol:.0%}.")
        after = tau > hi * (1 + 1e-9)
        if after.any():
            measured, model = ad[after], self.model(tau[after])
            if np.mean(np.log(measured / model)) > 0:
                k = int(np.nonzero(after)[0][0])
                rise = float(np.median(np.diff(np.log(ad[k - 1:])) / np.diff(np.log(tau[k - 1:]))))
                if rise > 0.75:
                    out.append(f"beyond {hi:.3g} s the curve rises faster than a random walk (a "
                               f"drift, or the sensor moved): the Gauss-Markov model cannot follow "
                               f"it, and a run longer than that underestimates the bias wander.")
                else:
                    what = "a rising random walk" if rise >= 0.25 else "a flicker floor"
                    out.append(f"beyond {hi:.3g} s the recording shows {what} the Gauss-Markov "
                               f"model cannot follow: a run longer than that underestimates the "
                               f"bias wander.")
            else:
                out.append(f"beyond {hi:.3g} s the measured curve falls below the model: the "
                           f"fitted bias wanders more than this recording shows at those taus "
                           f"(few samples there: wide intervals).")
        return out


def _model_log(theta, tau):
    qw, qb, T = np.exp(theta)
    return np.log(qw / tau + 0.5 * qb * T * (T / tau) ** 2 * gm_bracket(tau / T))


def _interval(theta, cov, i, upper_open=False) -> FitParam:
    sd = math.sqrt(cov[i, i]) if np.isfinite(cov[i, i]) and cov[i, i] >= 0 else math.inf
    lo = math.exp(theta[i] - _Z95 * sd) if math.isfinite(sd) else 0.0
    hi = math.inf if upper_open or not math.isfinite(sd) else math.exp(min(theta[i] + _Z95 * sd, 700))
    return FitParam(float(math.exp(theta[i])), lo, hi)


def fit_allan(curve: AllanCurve, sensor: str, tau_max: float | None = None,
              rho: float = OCTAVE_CORRELATION, tau_min: float | None = None) -> SensorFit:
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
    tau_min : float, optional
        Shortest ``tau`` used (s); default the curve's first.

    Returns
    -------
    SensorFit
    """
    from scipy.optimize import least_squares, nnls  # imported here: start-up time (inscore/__init__.py)

    keep = np.ones(len(curve.tau), bool) if tau_max is None else curve.tau <= tau_max * (1 + 1e-9)
    if tau_min is not None:
        keep &= curve.tau >= tau_min * (1 - 1e-9)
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
    fit = SensorFit(sensor, white, None, None, chi2_w, n - 1, curve, tmax, tau_min=tau_min)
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
                     _interval(res.x, cov, 2, upper_open=t_open), chi2_gm, n - 3, curve, tmax,
                     tau_min=tau_min)


def chi2_text(chi2: float, dof: int) -> str:
    """What a fit's ``chi2`` on ``dof`` degrees of freedom means, in one sentence for a student."""
    if dof <= 0:
        return "too few points to judge the fit (no degrees of freedom left)."
    spread = math.sqrt(2 * dof)
    if chi2 <= dof + 2 * spread:
        return (f"the model passes through the measured points within their own scatter (a "
                f"right model gives about {dof} ± {spread:.2g}).")
    return (f"the measured points lie about {math.sqrt(chi2 / dof):.2g} times their own scatter "
            f"away from the model (a right model gives about {dof} ± {spread:.2g}): this sensor "
            f"is more than white noise plus one Gauss-Markov bias, so trust the model only over "
            f"the tau range below, and read the IEEE figures for the rest.")


def readings_text(r: IEEEReadings, sensor: str) -> list[str]:
    """The IEEE readings as lines, in SI and datasheet units."""
    lines = []
    if sensor == "accel":
        def nd_units(n):
            return f"{n:.3g} m/s²/√Hz = VRW {60 * n:.3g} m/s/√h = {n / G0 * 1e6:.3g} µg/√Hz"

        def b_units(b):
            return f"{b:.3g} m/s² = {b / G0 * 1e6:.3g} µg"

        def k_units(k):
            return f"{k:.3g} m/s²·√Hz = {k / G0 * 1e6:.3g} µg·√Hz"
    else:
        def nd_units(n):
            return f"{n:.3g} rad/s/√Hz = ARW {60 * n / _DEG:.3g} °/√h = {n / _DEG:.3g} °/s/√Hz"

        def b_units(b):
            return f"{b:.3g} rad/s = {b / _DEG * 3600:.3g} °/h"

        def k_units(k):
            return f"{k:.3g} rad/s·√Hz = {k / _DEG * 3600 * 60:.3g} °/h/√h"
    if r.noise_density is None:
        lines.append("  noise density: the curve has no -1/2 slope at its short taus (no white-noise "
                     "region to read)")
    else:
        assert r.white_taus is not None  # read with the noise density
        lo, hi = r.white_taus
        lines.append(f"  noise density {nd_units(r.noise_density)} (the -1/2 line fitted over tau "
                     f"{lo:.3g} .. {hi:.3g} s, read at 1 s)")
    if r.bias_instability is None:
        lines.append("  bias instability: the curve rises from its first tau, so there is no floor "
                     "to read: was the sensor still? (an Allan deviation needs a still recording)")
    else:
        if r.bias_is_floor:
            lines.append(f"  bias instability {b_units(r.bias_instability)} (the flat minimum "
                         f"/ 0.664, at tau {r.bias_tau:.3g} s)")
        else:
            lines.append(f"  bias instability below {b_units(r.bias_instability)} (the curve "
                         f"still falls at its longest tau, {r.bias_tau:.3g} s: no flat minimum yet)")
    if r.rate_random_walk is None:
        lines.append("  rate random walk: no +1/2 slope up to the longest tau")
    else:
        assert r.rrw_taus is not None  # read with the rate random walk
        lo, hi = r.rrw_taus
        lines.append(f"  rate random walk {k_units(r.rate_random_walk)} (the +1/2 line over tau "
                     f"{lo:.3g} .. {hi:.3g} s, read at {RRW_READ_TAU:g} s)")
    return lines


def fit_text(fit: SensorFit) -> str:
    """The fit of one sensor as a few lines: the IEEE readings (when the fit has them), the
    fitted values with their 95 % intervals, what the chi-square says, and the tau range over
    which the model follows the measured curve."""
    q = ("q1", "q2", "T1") if fit.sensor == "accel" else ("q3", "q4", "T2")
    lo_tau = fit.curve.tau[0] if fit.tau_min is None else fit.tau_min
    lines = [f"{fit.sensor}: tau {fit.curve.tau[0]:.3g} .. {fit.tau_max:.3g} s"]
    if fit.ieee is not None:
        lines.append(" IEEE Std 952 readings:")
        lines += readings_text(fit.ieee, fit.sensor)
    lines.append(f" white noise + Gauss-Markov fit over tau {lo_tau:.3g} .. {fit.tau_max:.3g} s: "
                 f"chi2 {fit.chi2:.3g} on {fit.dof} dof")
    lines.append(f"  = {chi2_text(fit.chi2, fit.dof)}")
    lines.append(f"  {q[0]} (white) {fit.q_white}")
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
    rng = fit.agreement()
    if rng is not None:
        lines.append(f"  the model stays within {AGREEMENT:.0%} of the measured curve over tau "
                     f"{rng[0]:.3g} .. {rng[1]:.3g} s")
    lines += [f"  {t}" for t in fit.outside()]
    return "\n".join(lines)


def fit_recording(rec: dict, tau_max: float | None = None, progress: Progress | None = None
                  ) -> dict[str, SensorFit]:
    """Fit each sensor of a recording (:func:`inscore.sensors.recording.read_recording`) up to
    ``tau_max`` (default a tenth of its length; a longer one than that is refused): its ADEV on
    its own samples (up to :data:`RECORDING_MAX_SAMPLES`), the IEEE readings, and the fit from
    the first tau not bent by the sensor's filtering. ``progress(fraction, what)`` is told
    after each sensor's ADEV and fit."""
    out = {}
    keys = list(rec)
    for i, key in enumerate(keys):
        s = rec[key]
        top = check_length(s, tau_max)
        curve = allan_of_series(s.y - s.y.mean(), s.h, longest=top / s.duration,
                                max_samples=RECORDING_MAX_SAMPLES)
        if progress is not None:
            progress((i + 0.6) / len(keys), f"{key} ADEV")
        readings = ieee_readings(curve)
        fit = fit_allan(curve, key, tau_max=top, tau_min=readings.bent_below)
        out[key] = replace(fit, ieee=readings, source=s.source)
        if progress is not None:
            progress((i + 1) / len(keys), f"{key} fit")
    return out
