r"""The Allan deviation of the simulated IMU errors, its closed form, and reading it.

The errors of a still IMU are ``a_m - a = b1 + w1`` and ``omega_m - omega = b2 + w3``
(:class:`~inscore.Scenario`). For white noise of density ``q_white`` plus a first-order
Gauss-Markov bias of driving density ``q_bias`` and correlation time ``T`` (stationary
variance ``sigma^2 = q_bias T / 2``) the Allan variance is

.. math::

    \sigma_A^2(\tau) = \frac{q_{white}}{\tau}
      + \frac{\sigma^2 T^2}{\tau^2}\left(\frac{2\tau}{T} - 3 + 4 e^{-\tau/T} - e^{-2\tau/T}\right),

(IEEE Std 952-1997, annex C; the Gauss-Markov term is ``q_bias tau / 3`` for ``tau << T``, a
rate random walk, and ``q_bias T^2 / tau`` for ``tau >> T``). Hence the white part's ADEV
read at ``tau = 1 s`` is ``sqrt(q_white)``, the noise density (ARW/VRW), and the bias's
bump peaks at :data:`GM_PEAK_RATIO` ``* sigma`` near ``tau =`` :data:`GM_PEAK_TAU` ``* T``.

The recording: :func:`still_errors` draws the error series of ``simulate(scenario.replace(
profile="still"), seed)`` directly -- the same seed streams (``SeedSequence(seed)`` split into
init, w1, w2, w3, w4, v1, v2, as :mod:`inscore.simulate` documents), the same Gauss-Markov
recursion (:func:`inscore.gauss_markov`), so the numbers are those of ``sim.a_m - sim.a``
(tested), without the truth, the aiding and the filter's memory: an hour at h = 0.001 s is
3.6e6 samples of two series. Before the ADEV it is block-averaged to at most
``max_samples`` samples (a block mean of ``m`` samples is what the ADEV averages at
``tau = m h`` anyway), and the overlapping ADEV (:func:`oadev_of_rates`, NIST SP 1065's
estimator in numpy, checked against allantools) is computed on octave-spaced ``tau`` from the
first block length to ``duration / 10``, with Greenhall's equivalent degrees of freedom
(:func:`edf_greenhall`) for its confidence intervals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..caches import sized_lru_cache
from ..discretize import gauss_markov
from ..model.errors import InscoreValueError
from ..model.scenario import Scenario, step_count

__all__ = ["BENT_LIMIT", "FLICKER_FLOOR_RATIO", "GM_PEAK_RATIO", "GM_PEAK_TAU", "MIN_EDF_FLOOR",
           "RRW_READ_TAU", "SLOPE_TOLERANCE",
           "AllanCurve", "IEEEReadings", "ieee_readings", "AllanResult", "adev_closed_form",
           "allan_deviation", "allan_of_series", "bias_instability_region", "block_length", "gm_bracket",
           "edf_greenhall", "edf_overlapping", "gm_peak", "oadev_of_rates",
           "read_white_noise", "still_error", "still_errors", "taus_for"]


def gm_bracket(x: np.ndarray) -> np.ndarray:
    """``2x - 3 + 4 exp(-x) - exp(-2x)``, by its series below x = 0.01 (no cancellation)."""
    x = np.asarray(x, dtype=float)
    small = x < 1e-2
    xs = np.where(small, x, 0.0)
    series = xs ** 3 * (2 / 3 - xs / 2 + 7 * xs ** 2 / 30 - xs ** 3 / 12 + 31 * xs ** 4 / 1260)
    xl = np.where(small, 1.0, x)
    direct = 2 * xl - 3 + 4 * np.exp(-xl) - np.exp(-2 * xl)
    return np.where(small, series, direct)


def adev_closed_form(tau, q_white: float, q_bias: float = 0.0, T: float = 1.0) -> np.ndarray:
    """Allan deviation of white noise (``q_white``) plus a Gauss-Markov bias (``q_bias``, ``T``).

    Parameters
    ----------
    tau : array_like
        Averaging times (s), > 0.
    q_white : float
        White-noise density (SI^2/Hz: m^2/s^3 for q1, rad^2/s for q3).
    q_bias : float
        The bias's driving density (m^2/s^5 for q2, rad^2/s^3 for q4); 0 for none.
    T : float
        The bias's correlation time (s).

    Returns
    -------
    numpy.ndarray
        ADEV (m/s^2 or rad/s), the module docstring's formula.
    """
    tau = np.asarray(tau, dtype=float)
    sigma2 = 0.5 * q_bias * T
    avar = q_white / tau + sigma2 * (T / tau) ** 2 * gm_bracket(tau / T)
    return np.sqrt(avar)


def gm_peak() -> tuple[float, float]:
    """Where a Gauss-Markov bias's ADEV peaks, computed: ``(tau / T, ADEV / sigma)`` at the
    maximum of ``gm_bracket(x) / x^2`` (bounded search, ``xatol`` 1e-9). :data:`GM_PEAK_TAU`
    and :data:`GM_PEAK_RATIO` are its values, written out (``tests/test_allan.py`` checks
    them): computing them at import would import scipy.optimize at every start."""
    from scipy.optimize import minimize_scalar

    res = minimize_scalar(lambda x: -gm_bracket(np.array([x]))[0] / x ** 2, bounds=(0.1, 10),
                          method="bounded", options={"xatol": 1e-9})
    return float(res.x), math.sqrt(-float(res.fun))


#: ``tau / T`` at which a Gauss-Markov bias's ADEV peaks (about 1.89): ``gm_peak()[0]``.
GM_PEAK_TAU = 1.892617803694574
#: That peak's ADEV over the bias sigma (about 0.62): ``gm_peak()[1]``.
GM_PEAK_RATIO = 0.6173642831444414


def still_errors(scenario: Scenario | None = None, seed=0, duration: float | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The accelerometer and gyro errors ``(a_m - a, omega_m - omega)`` of a still recording.

    Parameters
    ----------
    scenario : Scenario, optional
        The IMU (``h, q1..q4, T1, T2, P0, discretization``); default the lab's.
    seed : int or numpy.random.SeedSequence
        The seed of :func:`inscore.simulate`: the same numbers as its ``a_m - a``.
    duration : float, optional
        Length of the recording (s); default the scenario's. Not limited by
        ``MAX_STEPS`` (no filter runs) but by memory: at most 5e7 samples.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        Two ``(N,)`` series, ``N = floor(duration / h) + 1``, in m/s^2 and rad/s.
    """
    accel, gyro = _still(scenario, seed, duration, ("accel", "gyro"))
    return accel, gyro


def still_error(scenario: Scenario | None = None, sensor: str = "accel", seed=0,
                duration: float | None = None) -> np.ndarray:
    """One sensor's error series of a still recording: ``still_errors(...)[0]`` for
    ``"accel"``, ``[1]`` for ``"gyro"``, the same numbers, without drawing the other sensor's
    (its noise streams are its own). Parameters as :func:`still_errors`."""
    if sensor not in ("accel", "gyro"):
        raise InscoreValueError(f"sensor = {sensor!r} is not allowed: choose 'accel' or 'gyro'.",
                                "sensor")
    return _still(scenario, seed, duration, (sensor,))[0]


def _still(scenario, seed, duration, sensors: tuple[str, ...]) -> tuple[np.ndarray, ...]:
    s = Scenario() if scenario is None else scenario
    dur = s.duration if duration is None else float(duration)
    if not (math.isfinite(dur) and dur > 0):
        raise InscoreValueError(f"duration = {duration!r} is not allowed: it must be > 0 s.",
                                "duration")
    n = step_count(dur, s.h)
    if n > 50_000_000:
        raise InscoreValueError(f"duration = {dur:g} s is not allowed at h = {s.h:g} s: "
                                f"{n:,} samples is over the limit of 50,000,000.", "duration")
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    init, w1, w2, w3, w4, _v1, _v2 = (np.random.Generator(np.random.PCG64(c)) for c in ss.spawn(7))
    p0 = np.asarray(s.P0_diag())
    x0 = np.asarray(s.x0) + np.sqrt(p0) * init.standard_normal(5)
    from scipy.signal import lfilter  # imported here: start-up time (inscore/__init__.py)

    parts = {"accel": (x0[2], s.T1, s.q2, s.q1, w2, w1), "gyro": (x0[4], s.T2, s.q4, s.q3, w4, w3)}
    out = []
    for b0, T, qb, qw, g_bias, g_white in (parts[k] for k in sensors):
        phi, var = gauss_markov(T, qb, s.h, s.discretization)
        e = np.empty(n)
        e[0] = b0
        e[1:] = math.sqrt(var) * g_bias.standard_normal(n - 1)
        bias = lfilter([1.0], [1.0, -phi], e)
        out.append(bias + math.sqrt(qw / s.h) * g_white.standard_normal(n))
    return tuple(out)


def taus_for(tau0: float, duration: float, per_octave: int = 1, longest: float = 0.1
             ) -> np.ndarray:
    """Averaging times (s): whole multiples of ``tau0`` nearest to ``2^(k / per_octave)`` s
    (so ``tau = 1 s`` is one of them when ``1 / tau0`` is whole), from ``tau0`` up to
    ``longest * duration``."""
    top = max(tau0, longest * duration)
    k = np.arange(math.ceil(per_octave * math.log2(tau0) - 1e-9),
                  math.floor(per_octave * math.log2(top) + 1e-9) + 1)
    m = np.round(2.0 ** (k / per_octave) / tau0).astype(np.int64)
    m = np.unique(np.concatenate([[1], m[m >= 1]]))
    lev = _level(m)
    m = np.unique(np.maximum(np.round(m / lev).astype(np.int64), 1) * lev)  # see _oadev_levels
    return m * tau0


def block_length(n: int, h: float, max_samples: int) -> int:
    """The block-averaging factor: the least that leaves at most ``max_samples`` blocks, and
    one that divides the samples of a second (so ``tau = 1 s`` stays on the grid) when it can."""
    need = max(1, int(math.ceil(n / max_samples)))
    per_s = round(1.0 / h)
    if abs(per_s * h - 1.0) > 1e-9:
        return need
    if need <= per_s:
        return next(d for d in range(need, per_s + 1) if per_s % d == 0)
    return int(math.ceil(need / per_s)) * per_s


def edf_overlapping(n: int, m: np.ndarray, slope: np.ndarray) -> np.ndarray:
    """Equivalent degrees of freedom of the overlapping Allan variance (Greenhall's algorithm,
    :func:`edf_greenhall`) for ``n`` samples at averaging factors ``m``, with the noise type
    taken from the ADEV's local log-log slope (-1/2: white FM, 0: flicker, +1/2: random walk).
    """
    out = np.empty(len(m))
    for i, (mi, sl) in enumerate(zip(m, slope, strict=True)):
        alpha = int(np.clip(np.round(-2 * sl - 1), -2, 0))
        out[i] = _edf(alpha, int(mi), int(n))
    return out


@sized_lru_cache("allan edf", maxsize=4096, entry_bytes=256)  # one float and its key
def _edf(alpha: int, m: int, n: int) -> float:
    """Greenhall's edf, cached: a dashboard asks the same again."""
    return edf_greenhall(alpha, m, n)


#: Greenhall & Riley (2004), table 2, column d = 2 (the Allan variance): ``(a0, a1)`` by alpha.
_GREENHALL_TABLE2 = {0: (2.0 / 3.0, 1.0 / 3.0), -1: (0.852, 0.375), -2: (1.079, 0.368)}
_J_MAX = 100


def _sw(t: np.ndarray, alpha: int) -> np.ndarray:
    """Greenhall's eq. (7): the generalised autocovariance kernel of noise exponent ``alpha``."""
    t = np.asarray(t, dtype=float)
    at = np.abs(t)
    if alpha == 2:
        return -at
    if alpha in (1, -1):
        logt = np.log(np.where(at > 0, at, 1.0))
        return np.where(at > 0, t ** (3 - alpha) * logt, 0.0)  # t^2 ln|t|, t^4 ln|t|
    if alpha in (0, -2):
        return at ** (3 - alpha)                                  # |t|^3, |t|^5
    raise ValueError(f"alpha = {alpha} is outside 2 .. -2")


def _sx(t: np.ndarray, F: float, alpha: int) -> np.ndarray:
    """Eq. (8): the kernel after the frequency averaging of factor ``F`` (``inf``: none)."""
    if math.isinf(F):
        return _sw(t, alpha + 2)
    return F ** 2 * (2 * _sw(t, alpha) - _sw(t - 1.0 / F, alpha) - _sw(t + 1.0 / F, alpha))


def _sz(t: np.ndarray, F: float, alpha: int) -> np.ndarray:
    """Eq. (9) for d = 2 (the second difference of the Allan variance)."""
    return (6 * _sx(t, F, alpha) - 4 * _sx(t - 1.0, F, alpha) - 4 * _sx(t + 1.0, F, alpha)
            + _sx(t - 2.0, F, alpha) + _sx(t + 2.0, F, alpha))


def _basic_sum(J: float, M: float, S: float, F: float, alpha: int) -> float:
    """Eq. (10): ``sz(0)^2 + (1 - J/M) sz(J/S)^2 + sum_{j=1}^{J-1} 2 (1 - j/M) sz(j/S)^2``."""
    first = float(_sz(np.array(0.0), F, alpha)) ** 2
    second = (1 - float(J) / float(M)) * float(_sz(np.array(float(J) / float(S)), F, alpha)) ** 2
    j = np.arange(1, int(J), dtype=float)
    third = float(np.sum(2 * (1.0 - j / float(M)) * _sz(j / float(S), F, alpha) ** 2)) if j.size else 0.0
    return first + second + third


def edf_greenhall(alpha: int, m: int, n: int) -> float:
    """Equivalent degrees of freedom of the overlapping (unmodified) Allan variance of ``n``
    samples at averaging factor ``m`` for power-law noise ``S_y(f) ~ f^alpha``, ``alpha`` in
    0 (white FM), -1 (flicker FM), -2 (random-walk FM).

    Greenhall & Riley, "Uncertainty of stability variances based on finite differences",
    35th PTTI meeting (2004), case 2 (unmodified variances, ``alpha <= 0``), with ``d = 2``,
    the estimator's stride ``S = m`` (overlapping) and the averaging factor ``F = m``: the
    basic sum of eq. (10) when it has at most 100 terms, else the fits of table 2.
    """
    if alpha not in _GREENHALL_TABLE2:
        raise InscoreValueError(f"alpha = {alpha!r} is not allowed: choose 0, -1 or -2.", "alpha")
    d = 2
    F = S = int(m)
    L = m / F + m * d                       # length of the filter on the phase samples
    M = 1 + math.floor(S * (n - L) / m)     # terms of the estimator
    J = min(M, (d + 1) * S)
    r = M / S
    if J <= _J_MAX:
        mp = float(m) if m * (d + 1) <= _J_MAX else math.inf
        inv = _basic_sum(J, M, S, mp, alpha) / (float(_sz(np.array(0.0), mp, alpha)) ** 2 * M)
    elif r > d + 1:
        a0, a1 = _GREENHALL_TABLE2[alpha]
        inv = (1.0 / r) * (a0 - a1 / r)
    else:
        mp = _J_MAX / r
        inv = (_basic_sum(_J_MAX, _J_MAX, mp, math.inf, alpha)
               / (float(_sz(np.array(0.0), math.inf, alpha)) ** 2 * _J_MAX))
    return 1.0 / inv


def oadev_of_rates(y: np.ndarray, tau0: float, m) -> np.ndarray:
    """Overlapping Allan deviation of the rate samples ``y`` (every ``tau0`` s) at averaging
    factors ``m``: the phase ``x_k = tau0 (y_1 + .. + y_k)`` (mean removed first, ``x_0 = 0``),
    then ``sqrt(sum (x_{n+2m} - 2 x_{n+m} + x_n)^2 / (2 (N + 1 - 2m))) / (m tau0)`` (NIST SP 1065
    eq. 11; the numbers of allantools' ``oadev(y, rate=1/tau0, data_type="freq")``, tested).
    """
    y = np.asarray(y, dtype=float)
    x = np.concatenate([[0.0], np.cumsum(y - np.mean(y)) * tau0])
    m = np.atleast_1d(np.asarray(m, dtype=np.int64))
    if np.any(m < 1) or np.any(2 * m >= len(x)):
        raise InscoreValueError(f"averaging factors must lie in 1 .. {(len(x) - 1) // 2} for "
                                f"{len(y)} samples.", "m")
    out = np.empty(len(m))
    for i, mj in enumerate(m):
        mj = int(mj)
        n = len(x) - 2 * mj
        v = x[2 * mj:] - 2 * x[mj:mj + n] + x[:n]
        out[i] = np.sqrt(np.sum(v * v) / (2.0 * n)) / mj / tau0
    return out


@dataclass(frozen=True)
class AllanCurve:
    """One sensor's overlapping ADEV (``tau (K,)`` s, ``adev (K,)`` SI, ``edf (K,)``)."""

    tau: np.ndarray
    adev: np.ndarray
    edf: np.ndarray

    def interval(self, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
        """Chi-square confidence interval of each ADEV point, ``(low, high)``."""
        from scipy.stats import chi2
        a = (1 - level) / 2
        return (self.adev * np.sqrt(self.edf / chi2.ppf(1 - a, self.edf)),
                self.adev * np.sqrt(self.edf / chi2.ppf(a, self.edf)))


def allan_of_series(y: np.ndarray | list[np.ndarray], h: float, max_samples: int = 400_000,
                    per_octave: int = 1, longest: float = 0.1, decimate: int | None = None) -> AllanCurve:
    """Overlapping ADEV (:func:`oadev_of_rates`) of a rate series ``y`` sampled every ``h`` s.

    ``y`` may also be a sequence of equally long recordings: their Allan variances are
    averaged (and their edf added). The series is block-averaged by ``decimate`` samples
    (default :func:`block_length`); ``tau`` runs over octaves from the block length to
    ``longest`` times the recording's length (:func:`taus_for`).
    """
    ys = [np.asarray(y, dtype=float)] if np.ndim(y) == 1 else [np.asarray(r, float) for r in y]
    m0 = decimate or block_length(len(ys[0]), h, max_samples)
    nb = len(ys[0]) // m0
    tau0 = m0 * h
    m = np.round(taus_for(tau0, nb * tau0, per_octave, longest) / tau0).astype(np.int64)
    avar = np.zeros(len(m))
    for yi in ys:
        yb = yi[: nb * m0].reshape(nb, m0).mean(axis=1) if m0 > 1 else yi
        avar += _oadev_levels(yb, tau0, m) / len(ys)
    t = m * tau0
    ad = np.sqrt(avar)
    lt, la = np.log(t), np.log(ad)
    slope = np.gradient(la, lt) if len(t) > 1 else np.array([-0.5])
    b = _level(m)
    edf = np.array([edf_overlapping(nb // bi, np.array([mi // bi]), sl[None])[0]
                    for bi, mi, sl in zip(b, m, slope, strict=True)]) * len(ys)
    return AllanCurve(tau=t, adev=ad, edf=edf)


#: At averaging factor m the series is first block-averaged by b = 2^k <= m / _MIN_RATIO.
_MIN_RATIO = 16


def _level(m: np.ndarray) -> np.ndarray:
    return 2 ** np.floor(np.log2(np.maximum(m / _MIN_RATIO, 1))).astype(np.int64)


def _oadev_levels(y: np.ndarray, tau0: float, m: np.ndarray) -> np.ndarray:
    """Overlapping AVAR at factors ``m`` (multiples of their level, see :func:`taus_for`): at
    ``m >= 32`` on the series block-averaged by ``b = 2^k`` (``m / b >= 16``), which keeps the
    estimate (successive overlapping terms are nearly equal) and costs ``N / b``: the sum over
    octaves is a few ``N`` instead of ``N`` per ``tau``."""
    out = np.empty(len(m))
    b = _level(m)
    yb, cur = y, 1
    for lev in np.unique(b):
        while cur < lev:                      # pairwise means: block length doubles
            n2 = len(yb) // 2
            yb = 0.5 * (yb[0:2 * n2:2] + yb[1:2 * n2:2])
            cur *= 2
        sel = b == lev
        out[sel] = oadev_of_rates(yb, tau0 * lev, m[sel] // lev) ** 2
    return out


@dataclass(frozen=True)
class AllanResult:
    """The ADEV of a still recording of one scenario's IMU."""

    scenario: Scenario
    duration: float
    accel: AllanCurve
    """ADEV of ``a_m - a`` (m/s^2)."""
    gyro: AllanCurve
    """ADEV of ``omega_m - omega`` (rad/s)."""

    def closed_form(self, sensor: str, tau=None) -> np.ndarray:
        """The closed form at ``tau`` (default the curve's) for ``"accel"`` or ``"gyro"``."""
        s = self.scenario
        curve = getattr(self, sensor)
        tau = curve.tau if tau is None else tau
        if sensor == "accel":
            return adev_closed_form(tau, s.q1, s.q2, s.T1)
        return adev_closed_form(tau, s.q3, s.q4, s.T2)


def allan_deviation(scenario: Scenario | None = None, duration: float = 3600.0, seed=0,
                    max_samples: int = 400_000, per_octave: int = 1, runs: int = 1) -> AllanResult:
    """Overlapping Allan deviation of a still recording of ``scenario``'s IMU.

    Parameters
    ----------
    scenario : Scenario, optional
        The IMU (``h, q1..q4, T1, T2``); default the lab's. Only its sensors matter.
    duration : float
        Recording length (s); default an hour.
    seed : int
        As :func:`inscore.simulate`.
    max_samples : int
        Block-average to at most this many samples before the ADEV (speed).
    per_octave : int
        ``tau`` values per octave.
    runs : int
        Independent recordings whose Allan variances are averaged (``seed`` spawns one seed
        each; ``runs = 1`` uses ``seed`` itself, the numbers of ``simulate``).

    Returns
    -------
    AllanResult
        ``accel`` and ``gyro`` curves, and their closed forms.
    """
    s = Scenario() if scenario is None else scenario
    if runs < 1:
        raise InscoreValueError(f"runs = {runs!r} is not allowed: it must be >= 1.", "runs")
    seeds = [seed] if runs == 1 else np.random.SeedSequence(seed).spawn(runs)
    pairs = [still_errors(s, seed=sd, duration=duration) for sd in seeds]
    kw = {"max_samples": max_samples, "per_octave": per_octave}
    return AllanResult(scenario=s, duration=float(duration),
                       accel=allan_of_series([p[0] for p in pairs], s.h, **kw),
                       gyro=allan_of_series([p[1] for p in pairs], s.h, **kw))


def read_white_noise(tau: np.ndarray, adev: np.ndarray, tol: float = 0.1) -> float:
    """The -1/2 slope line read at ``tau = 1 s``: the noise density (ARW/VRW) in SI.

    The line ``N / sqrt(tau)`` is fitted (in log-log, slope fixed at -1/2) to the shortest
    ``tau`` whose local slope is within ``tol`` of -1/2 (at least the first two points), as
    IEEE Std 952 reads the angle random walk.
    """
    lt, la = np.log(np.asarray(tau, float)), np.log(np.asarray(adev, float))
    slope = np.gradient(la, lt) if len(lt) > 1 else np.array([-0.5])
    ok = np.abs(slope + 0.5) <= tol
    k = 0
    while k < len(ok) and ok[k]:
        k += 1
    k = max(k, min(2, len(lt)))
    return float(np.exp(np.mean(la[:k] + 0.5 * lt[:k])))


def bias_instability_region(q_white: float, q_bias: float, T: float, tau_max: float,
                            flat: float = 0.25) -> tuple[float, float, float] | None:
    """Where the closed-form curve is flat (local slope within ``flat`` of 0) up to ``tau_max``:
    ``(tau_low, tau_high, adev_at_its_top)`` or ``None`` when the bias never shows."""
    if q_bias <= 0:
        return None
    tau = np.geomspace(1e-3 * T, min(tau_max, 100 * T), 400)
    ad = adev_closed_form(tau, q_white, q_bias, T)
    sl = np.gradient(np.log(ad), np.log(tau))
    idx = np.nonzero(np.abs(sl) <= flat)[0]
    if idx.size == 0:
        return None
    return float(tau[idx[0]]), float(tau[idx[-1]]), float(ad[idx].max())


# --------------------------------------------------------------------------- the IEEE readings
#: ``sqrt(2 ln 2 / pi)``: a flicker floor's ADEV over its bias instability (IEEE Std 952, C.1.3).
FLICKER_FLOOR_RATIO = 0.6642824702679597
#: The tau (s) at which the +1/2 line is read as the rate random walk K (IEEE Std 952, C.1.4).
RRW_READ_TAU = 3.0
#: How far a segment's log-log slope may stray from -1/2 and still count as that line (twice
#: as far from +1/2: the long taus where a rate random walk shows have few degrees of freedom).
SLOPE_TOLERANCE = 0.05
#: The shortest taus a sensor's own filtering may bend: the -1/2 line must start within this
#: many times the curve's first tau (six octaves) to be read as the white noise.
BENT_LIMIT = 64.0
#: The degrees of freedom a local minimum needs to count as the curve's flat minimum.
MIN_EDF_FLOOR = 20.0


@dataclass(frozen=True)
class IEEEReadings:
    r"""The figures IEEE Std 952 (annex C) reads off one sensor's Allan curve, in SI.

    * ``noise_density`` ``N``: the -1/2 line ``N / sqrt(tau)`` fitted (slope fixed, weighted by
      edf) to the points where the curve first has that slope (within :data:`BENT_LIMIT` of its
      first tau), read at ``tau = 1 s`` (m/s^2/sqrt(Hz) or rad/s/sqrt(Hz)); ``white_taus`` the
      range fitted. ``None`` when the short taus never have that slope.
    * ``bent_below``: the shortest taus, below this one, depart from -1/2 before the curve first
      takes that slope -- the sensor's own low-pass filtering or decimation (the curve lies
      under the -1/2 line there: its slope is shallower; ``bent_kind`` ``"flatter"``), or a
      slope steeper than -1/2 (``"steeper"``: quantization); they are left out of ``N`` (and
      of the fit, :func:`inscore.sensors.fit.fit_recording`). ``None``: no such taus.
    * ``bias_instability`` ``B``: the curve's flat minimum over 0.664 (the flicker floor
      ``ADEV = sqrt(2 ln 2 / pi) B``), at ``bias_tau``: its lowest interior local minimum with
      at least :data:`MIN_EDF_FLOOR` degrees of freedom, else its lowest point.
      ``bias_is_floor`` is False when that lowest point is the last and the curve still falls
      there: ``B`` is then an upper bound. ``None`` when the curve rises from its first tau (a
      recording in motion, not still).
    * ``rate_random_walk`` ``K``: the +1/2 line ``K sqrt(tau / 3)`` fitted where the curve
      rises with that slope (over at least two octaves' segments) after its minimum, read at
      tau = 3 s; ``None`` when it never does.
    """

    noise_density: float | None
    white_taus: tuple[float, float] | None
    bent_below: float | None
    bent_kind: str | None
    bias_instability: float | None
    bias_tau: float | None
    bias_is_floor: bool
    rate_random_walk: float | None
    rrw_taus: tuple[float, float] | None


def _runs(mask: np.ndarray, least: int = 2) -> list[tuple[int, int]]:
    """``(first point, last point)`` of each run of at least ``least`` true segments."""
    out, i = [], 0
    while i < len(mask):
        if mask[i]:
            k = i
            while k < len(mask) and mask[k]:
                k += 1
            if k - i >= least:
                out.append((i, k))
            i = k
        else:
            i += 1
    return out


def _segment_slopes(tau: np.ndarray, adev: np.ndarray) -> np.ndarray:
    return np.diff(np.log(adev)) / np.diff(np.log(tau))


def ieee_readings(curve: AllanCurve, tol: float = SLOPE_TOLERANCE) -> IEEEReadings:
    """The IEEE readings of ``curve`` (:class:`IEEEReadings`); ``tol`` is how far a segment's
    slope may be from -1/2 and still count as that line (``4 tol`` from +1/2)."""
    tau, adev = np.asarray(curve.tau, float), np.asarray(curve.adev, float)
    w = np.asarray(curve.edf, float) if curve.edf is not None else np.ones(len(tau))
    n = len(tau)
    if n < 2:
        return IEEEReadings(None, None, None, None, None, None, False, None, None)
    sl = _segment_slopes(tau, adev)
    white = np.abs(sl + 0.5) <= tol
    k0 = int(np.argmax(white)) if white.any() else None
    if k0 is not None and tau[k0] > BENT_LIMIT * tau[0] * (1 + 1e-9):
        k0 = None                      # a -1/2 slope only at long taus is no white-noise line
    bent_below = bent_kind = None
    nd = white_taus = None
    if k0 is not None:
        if k0 > 0:
            bent_below = float(tau[k0])
            bent_kind = "flatter" if np.mean(sl[:k0]) > -0.5 else "steeper"
        k1 = k0
        while k1 < len(sl) and white[k1]:
            k1 += 1                        # points k0 .. k1 lie on the -1/2 line
        i = slice(k0, k1 + 1)
        nd = float(np.exp(np.average(np.log(adev[i]) + 0.5 * np.log(tau[i]), weights=w[i])))
        white_taus = (float(tau[k0]), float(tau[k1]))
    start = k0 or 0
    # the flat minimum: the lowest interior local minimum among well-determined points (a
    # long-tau point of few degrees of freedom scatters into spurious minima); without one,
    # the lowest point: an upper bound when the curve still falls there
    idx = np.arange(start + 1, n - 1)
    local = idx[(adev[idx] <= adev[idx - 1]) & (adev[idx] <= adev[idx + 1]) & (w[idx] >= MIN_EDF_FLOOR)]
    if local.size:
        j = int(local[np.argmin(adev[local])])
        falling = False
    else:
        j = start + int(np.argmin(adev[start:]))
        falling = j == n - 1 and sl[-1] < -0.25
    # a minimum at the first tau of a curve that then rises is no floor: nothing to read
    bias = None if j == start and sl[start] > 0.25 else float(adev[j] / FLICKER_FLOOR_RATIO)
    rrw = rrw_taus = None
    if j < n - 1:
        rising = np.abs(sl[j:] - 0.5) <= 4 * tol   # the long taus scatter: a wider band
        runs = _runs(rising)
        if runs:                                   # the first run of >= 2 segments: a +1/2 line
            r0, r1 = (j + a for a in runs[0])
            i = slice(r0, r1 + 1)
            rrw = float(np.exp(np.average(np.log(adev[i]) - 0.5 * np.log(tau[i] / RRW_READ_TAU),
                                          weights=w[i])))
            rrw_taus = (float(tau[r0]), float(tau[r1]))
    return IEEEReadings(nd, white_taus, bent_below, bent_kind, bias, float(tau[j]),
                        bias is not None and not falling, rrw, rrw_taus)
