"""The run quantities a lab's answers are written in, and the safe evaluator of those answers.

A teacher writes the expected value of a question as an expression over a run, such as
``sigma('x', 'steady')``, ``rmse('b1', after=10)`` or ``'b1' if sigma('b1') < before(sigma('b1'))
else 'neither'``. The names an expression may use:

* the quantities of :data:`QUANTITIES` (each a function of the run with simple arguments:
  a state name, a series name, a time in seconds), every one computed with the engine's public
  functions from ``run.sim``, ``run.est`` and ``run.scenario`` -- the numbers the dashboard's
  tabs show (the tab is named in each quantity's documentation);
* the functions of :data:`FUNCTIONS` (``abs``, ``sqrt``, ``min``, ``max``, ``log10``, ...) and
  the constant ``pi``;
* any field of :data:`inscore.fields.FIELDS` by name (``h``, ``T1``, ``q1``, ``mode``,
  ``seed``...): the run's value of it;
* in a prediction's answer, ``before(expr)``: ``expr`` on the run before the change.

:func:`evaluate` never calls :func:`eval`: it parses the expression (:func:`ast.parse`) and walks
the tree over a whitelist -- numbers, short strings, the names above, calls of the functions
above by name, arithmetic, comparisons, ``and``/``or``/``not`` and conditional expressions.
Attribute access, subscripts, lambdas, comprehensions and every other construct are refused, as
are long expressions (:data:`MAX_LENGTH` characters), deep ones (:data:`MAX_DEPTH`), big ones
(:data:`MAX_NODES`) and exponents above :data:`MAX_EXPONENT`. Arithmetic is on floats only (no
string arithmetic, no big integers). Every refusal is an :class:`ExpressionError` naming what it
refuses in one sentence.

It owns the quantities and the evaluator; it imports the engine below it and nothing of the lab
file (:mod:`inscore.lab.format` imports it to check a file's expressions when it reads them).
"""

from __future__ import annotations

import ast
import difflib
import math
import operator
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from ..discretize import build_model
from ..evaluate.metrics import chi2_bounds, fraction_inside, nees, rmse
from ..fields import FIELDS
from ..kalman.analysis import gain_history, steady_state
from ..kalman.modes import MODES, run_filter
from ..kalman.smoother import smooth
from ..model.errors import InscoreValueError
from ..model.scenario import Scenario, euler_variance_inflation
from ..model.values import STATE_NAMES, STATE_UNITS
from ..sensors.allan import adev_closed_form, allan_of_series, read_white_noise, still_error

__all__ = ["CONSTANTS", "FUNCTIONS", "MAX_DEPTH", "MAX_EXPONENT", "MAX_LENGTH", "MAX_NODES", "QUANTITIES",
           "SERIES", "ExpressionError", "Param", "Quantity", "evaluate", "names_in", "parse_expression",
           "quantity_table"]

#: The longest expression accepted (characters).
MAX_LENGTH = 400
#: The deepest expression tree accepted (nested operations, calls and arguments).
MAX_DEPTH = 12
#: The most nodes an expression tree may have.
MAX_NODES = 120
#: NEES is computed on at most this many samples (evenly strided) per run, as the dashboard's
#: Errors tab does (``app.page.results.NEES_SAMPLES``): a long run's P is never completed.
NEES_SAMPLES = 50_000
#: The largest exponent ``a ** b`` may use (``abs(b)``).
MAX_EXPONENT = 100.0
#: The longest string constant accepted (characters).
MAX_STRING = 40


class ExpressionError(InscoreValueError):
    """An answer expression that is refused or cannot be evaluated on this run: one sentence
    naming the name, the construct or the argument; ``param`` is that name."""


# --------------------------------------------------------------------------- the run's context
class _Run:
    """The parts of one run the quantities read, each computed once per evaluation."""

    def __init__(self, run: Any):
        self.run = run
        self.sim = run.sim
        self.est = run.est
        self.scenario = run.scenario
        self.tuning = run.tuning
        self._memo: dict = {}

    def memo(self, key, make: Callable[[], Any]):
        if key not in self._memo:
            self._memo[key] = make()
        return self._memo[key]

    @property
    def t(self) -> np.ndarray:
        return self.est.t

    def variance(self) -> np.ndarray:
        """(N, 5) the filter's variances (the dashboard's bands: ``Estimate.variance``)."""
        return self.memo("var", lambda: np.asarray(self.est.variance))

    def steady(self):
        """The DARE steady state of the run's model (the Gain tab's dashed lines)."""
        return self.memo("steady", lambda: steady_state(self.est.model, self.scenario.aid_every))

    def gains(self):
        """:func:`inscore.gain_history` of the estimate (the Gain tab)."""
        return self.memo("gains", lambda: gain_history(self.est))

    def smoothed(self):
        """The RTS smoother of the estimate: the run's own (``run.smoothed``, shared with the
        dashboard's tabs) when it has one, else :func:`inscore.smooth`."""
        return self.memo("smoothed", lambda: getattr(self.run, "smoothed", None) or smooth(self.est))

    def estimate(self, mode: str):
        """The estimate of filter ``mode`` on this run's data (the Compare tab)."""
        if mode == self.est.mode:
            return self.est
        own = getattr(self.run, "estimate", None)
        if callable(own):
            return own(mode)
        return self.memo(("est", mode), lambda: run_filter(self.sim, mode, self.tuning))

    def nees(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t, NEES)`` as the Errors tab computes them: on every sample, or on every k-th one
        (evenly strided to at most :data:`NEES_SAMPLES`) in a long run, without completing ``P``."""
        def make():
            sim, est = self.sim, self.est
            stride = max(1, -(-self.t.shape[0] // NEES_SAMPLES))
            sub = slice(0, None, stride)
            x_true = np.column_stack([getattr(sim, s)[sub] for s in STATE_NAMES])
            return self.t[sub], nees(x_true, est.x_hat[sub], est.covariance.rows(sub))
        return self.memo("nees", make)

    def index(self, t: float) -> int:
        """The sample nearest time ``t`` (s)."""
        ts = self.t
        k = int(np.searchsorted(ts, t))
        if k >= ts.shape[0]:
            return ts.shape[0] - 1
        if k > 0 and t - ts[k - 1] <= ts[k] - t:
            return k - 1
        return k

    def window(self, after: float, until: float | None) -> np.ndarray:
        """The mask of the samples with ``after <= t`` (and ``t <= until``)."""
        keep = self.t >= after - 1e-9 * max(self.scenario.h, 1.0)
        if until is not None:
            keep &= self.t <= until + 1e-9
        if not keep.any():
            raise ExpressionError(f"no sample lies between t = {after:g} s and "
                                  f"{'the end' if until is None else f'{until:g} s'} of this "
                                  f"{self.scenario.duration:g} s run.", "after")
        return keep


# --------------------------------------------------------------------------- arguments
@dataclass(frozen=True)
class Param:
    """One argument of a quantity: its name, its kind (which values it takes) and its default
    (:data:`REQUIRED` when it has none).

    Kinds: ``"state"`` (one of x, v, b1, theta, b2), ``"bias"`` (b1 or b2), ``"sensor"``
    (accel or gyro), ``"series"`` (a name of :data:`SERIES`), ``"mode"`` (a filter mode),
    ``"discretization"`` (euler or exact), ``"side"`` (low or high), ``"time"`` (seconds),
    ``"at"`` (seconds, or "steady" or "end"), ``"number"``, ``"count"`` (a whole number >= 1)."""

    name: str
    kind: str
    default: Any = None
    required: bool = False


def _p(name: str, kind: str, default: Any = None) -> Param:
    return Param(name, kind, default, required=False)


def _req(name: str, kind: str) -> Param:
    return Param(name, kind, None, required=True)


_CHOICES = {"state": STATE_NAMES, "bias": ("b1", "b2"), "sensor": ("accel", "gyro"), "mode": MODES,
            "discretization": ("euler", "exact"), "side": ("low", "high")}


def _check_arg(q: str, p: Param, value: Any, run: _Run | None = None) -> Any:
    """``value`` for argument ``p`` of quantity ``q``, or :class:`ExpressionError`."""
    where = f"{q}(): {p.name} = {value!r}"
    if p.kind in _CHOICES or p.kind == "series":
        allowed = SERIES if p.kind == "series" else _CHOICES[p.kind]
        if not isinstance(value, str) or value not in allowed:
            hint = difflib.get_close_matches(str(value), list(allowed), n=1)
            tip = f" (did you mean {hint[0]!r}?)" if hint else ""
            shown = ", ".join(map(repr, allowed)) if len(allowed) < 12 else \
                "a name of inscore.lab.SERIES, e.g. 'x', 'est_x', 'err_b1', 'nees'"
            raise ExpressionError(f"{where} is not allowed{tip}: give {shown}.", p.name)
        return value
    if p.kind == "at" and isinstance(value, str):
        if value not in ("steady", "end"):
            raise ExpressionError(f"{where} is not allowed: give a time in s, 'steady' or 'end'.", p.name)
        return value
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        what = {"at": "a time in s, 'steady' or 'end'", "time": "a time in s",
                "count": "a whole number >= 1"}.get(p.kind, "a number")
        raise ExpressionError(f"{where} is not allowed: give {what}.", p.name)
    value = float(value)
    if p.kind == "count":
        if value < 1 or value != int(value):
            raise ExpressionError(f"{where} is not allowed: give a whole number >= 1.", p.name)
        return int(value)
    if p.kind in ("time", "at") and run is not None:
        d = run.scenario.duration
        if not 0.0 <= value <= d * (1 + 1e-12):
            raise ExpressionError(f"{where} s is not allowed: this run lasts from 0 to {d:g} s.", p.name)
    return value


# --------------------------------------------------------------------------- series
def _state(s: str) -> int:
    return STATE_NAMES.index(s)


def _series_table() -> dict[str, tuple[str, str, Callable[[_Run], tuple[np.ndarray, np.ndarray]]]]:
    """``{name: (description, unit, (run) -> (t, y))}``; the names are the dashboard's source keys."""
    out: dict = {}
    for name, desc, unit in (("a", "true acceleration", "m/s^2"), ("omega", "true angular rate", "rad/s"),
                             ("a_m", "accelerometer reading a + b1 + w1", "m/s^2"),
                             ("omega_m", "gyro reading omega + b2 + w3", "rad/s")):
        out[name] = (desc, unit, lambda r, n=name: (r.t, getattr(r.sim, n)))
    for i, (s, unit) in enumerate(zip(STATE_NAMES, STATE_UNITS, strict=True)):
        out[s] = (f"true {s}", unit, lambda r, s=s: (r.t, getattr(r.sim, s)))
        out[f"est_{s}"] = (f"the filter's estimate of {s}", unit, lambda r, i=i: (r.t, r.est.x_hat[:, i]))
        out[f"err_{s}"] = (f"the filter's error in {s} (estimate - true)", unit,
                           lambda r, i=i, s=s: (r.t, r.est.x_hat[:, i] - getattr(r.sim, s)))
        out[f"sigma_{s}"] = (f"the filter's sigma of {s}", unit,
                             lambda r, i=i: (r.t, np.sqrt(r.variance()[:, i])))
        out[f"ins_{s}"] = (f"the free INS's error in {s} (no aiding)", unit,
                           lambda r, i=i, s=s: (r.t, r.est.x_ins[:, i] - getattr(r.sim, s)))
        out[f"smooth_{s}"] = (f"the RTS smoother's estimate of {s}", unit,
                              lambda r, i=i: (r.t, r.smoothed().x_s[:, i]))
        out[f"smerr_{s}"] = (f"the RTS smoother's error in {s}", unit,
                             lambda r, i=i, s=s: (r.t, r.smoothed().x_s[:, i] - getattr(r.sim, s)))
        out[f"smsigma_{s}"] = (f"the RTS smoother's sigma of {s}", unit,
                               lambda r, i=i: (r.t, np.asarray(r.smoothed().sigma_s[:, i])))
    out["y_x"] = ("the position aiding y1", "m", lambda r: (r.sim.t_aid, r.sim.y[:, 0]))
    out["y_theta"] = ("the angle aiding y2", "rad", lambda r: (r.sim.t_aid, r.sim.y[:, 1]))
    out["nis"] = ("the NIS at each aiding epoch", "", lambda r: (r.sim.t_aid, r.est.nis))
    return out


#: The series :func:`peak`, :func:`mean`, :func:`final` and :func:`value` read, by name:
#: ``{name: (description, unit, function of the run -> (t, y))}``. The names are the
#: dashboard's: a state's truth (``x``), ``est_x``, ``err_x``, ``sigma_x``, ``ins_x``,
#: ``smooth_x``, ``smerr_x``, ``smsigma_x`` for every state, and ``a``, ``omega``, ``a_m``,
#: ``omega_m``, ``y_x``, ``y_theta``, ``nis``.
SERIES = _series_table()


def _series(r: _Run, name: str, after: float = 0.0, until: float | None = None) -> np.ndarray:
    t, y = SERIES[name][2](r)
    t, y = np.asarray(t), np.asarray(y, dtype=float)
    keep = t >= after - 1e-9
    if until is not None:
        keep &= t <= until + 1e-9
    if not keep.any():
        raise ExpressionError(f"the series {name!r} has no value between t = {after:g} s and "
                              f"{'the end' if until is None else f'{until:g} s'}.", name)
    return y[keep]


# --------------------------------------------------------------------------- the quantities
@dataclass(frozen=True)
class Quantity:
    """One quantity of a run: its name, what it is (``doc``, one or two sentences that say which
    tab shows it), its unit, its signature as a teacher writes it, its parameters and the
    function that computes it (``function(run_context, *arguments)``)."""

    name: str
    doc: str
    unit: str
    signature: str
    params: tuple[Param, ...] = ()
    function: Callable[..., Any] = field(default=None, repr=False, compare=False)  # type: ignore[assignment]


def _sigma(r: _Run, state: str, at: Any) -> float:
    i = _state(state)
    if at == "steady":
        ss = r.steady()
        if ss is not None:
            return float(ss.sigma_post[i])
        at = "end"
    k = r.t.shape[0] - 1 if at == "end" else r.index(at)
    return float(math.sqrt(r.variance()[k, i]))


def _rms_sigma(r: _Run, state: str, after: float) -> float:
    return float(math.sqrt(np.mean(r.variance()[r.window(after, None), _state(state)])))


def _rmse(r: _Run, state: str, after: float, until: float | None) -> float:
    keep = r.window(after, until)
    i = _state(state)
    return float(rmse(r.sim.x_true[keep, i], r.est.x_hat[keep, i]))


def _consistency(which: str, inside: bool) -> Callable[[_Run, float], float]:
    """The time mean (or the fraction inside the 95 % band) of the NEES or the NIS from ``after``
    on: the numbers of the Errors tab's table (:func:`inscore.summarize`'s, on a long run's
    strided NEES as that table does)."""
    def f(r: _Run, after: float) -> float:
        if which == "nees":
            t, v = r.nees()
        else:
            t, v = r.sim.t_aid, r.est.nis
        v = np.asarray(v)[np.asarray(t) >= after]
        if inside:
            return fraction_inside(v, chi2_bounds(5 if which == "nees" else 2))
        return float(np.mean(v)) if v.size else math.nan
    return f


def _chi2(r: _Run, dof: int, side: str) -> float:
    lo, hi = chi2_bounds(dof)
    return lo if side == "low" else hi


def _peak(r: _Run, series: str, after: float, until: float | None) -> float:
    return float(np.max(np.abs(_series(r, series, after, until))))


def _mean(r: _Run, series: str, after: float, until: float | None) -> float:
    return float(np.mean(_series(r, series, after, until)))


def _final(r: _Run, series: str) -> float:
    return float(_series(r, series)[-1])


def _value(r: _Run, series: str, t: float) -> float:
    ts, y = SERIES[series][2](r)
    ts = np.asarray(ts)
    k = int(np.argmin(np.abs(ts - t))) if ts.size else -1
    if k < 0:
        raise ExpressionError(f"the series {series!r} has no value in this run.", series)
    return float(np.asarray(y)[k])


def _measurement(i: int) -> int:
    return 0 if i in (0, 1, 2) else 1  # x, v, b1 gain on the position; theta, b2 on the angle


def _gain(r: _Run, state: str, at: Any) -> float:
    i = _state(state)
    m = _measurement(i)
    if at == "steady":
        ss = r.steady()
        if ss is None:
            raise ExpressionError("gain(): the Riccati equation has no steady state for this run "
                                  "(a zero noise density?).", "gain")
        return float(ss.K[i, m])
    gh = r.gains()
    if gh.t_aid.size == 0:
        raise ExpressionError("gain(): this run has no aiding epoch.", "gain")
    t = r.t[-1] if at == "end" else at
    j = int(np.argmin(np.abs(gh.t_aid - t)))
    return float(gh.K[j, i, m])


def _settle_time(r: _Run) -> float:
    gh = r.gains()
    if gh.settle_time is None:
        raise ExpressionError("settle_time(): the gains do not settle in this run (before its end or "
                              "its first outage).", "settle_time")
    return float(gh.settle_time)


def _bias(bias: str) -> tuple[str, str]:
    return ("q2", "T1") if bias == "b1" else ("q4", "T2")


def _bias_sigma(r: _Run, bias: str) -> float:
    q, T = _bias(bias)
    return float(math.sqrt(getattr(r.scenario, q) * getattr(r.scenario, T) / 2.0))


def _euler_inflation(r: _Run, bias: str) -> float:
    return float(euler_variance_inflation(r.scenario.h, getattr(r.scenario, _bias(bias)[1])))


def _phi(r: _Run, row: str, col: str, discretization: str | None) -> float:
    model = r.est.model
    if discretization is not None and discretization != r.scenario.discretization:
        try:
            model = r.memo(("model", discretization), lambda: build_model(
                r.scenario.replace(discretization=discretization), r.tuning))
        except InscoreValueError as exc:
            raise ExpressionError(f"phi(): {exc}", "discretization") from None
    return float(model.Phi[_state(row), _state(col)])


def _outage(r: _Run, name: str) -> tuple[float, float]:
    if not r.scenario.outages:
        raise ExpressionError(f"{name}() needs an outage: this run has none (switch the outage on).", name)
    return r.scenario.outages[0]


def _outage_sigma(r: _Run, state: str) -> float:
    s0, s1 = _outage(r, "outage_sigma")
    inside = (r.t >= s0) & (r.t < s1)
    return float(math.sqrt(np.max(r.variance()[inside, _state(state)])))


def _outage_growth(r: _Run, state: str) -> float:
    s0, _ = _outage(r, "outage_growth")
    k0 = int(np.searchsorted(r.t, s0))
    start = math.sqrt(r.variance()[min(k0, r.t.shape[0] - 1), _state(state)])
    return _outage_sigma(r, state) / start


def _outage_edge(side: int, name: str) -> Callable[[_Run], float]:
    def f(r: _Run) -> float:
        return float(_outage(r, name)[side])
    return f


def _smoothed_rmse(r: _Run, state: str, after: float) -> float:
    keep = r.window(after, None)
    i = _state(state)
    return float(rmse(r.sim.x_true[keep, i], r.smoothed().x_s[keep, i]))


def _smoothed_sigma(r: _Run, state: str, at: Any) -> float:
    k = {"steady": r.index(r.scenario.duration / 2), "end": r.t.shape[0] - 1}.get(at) if \
        isinstance(at, str) else r.index(at)
    return float(r.smoothed().sigma_s[k, _state(state)])


def _max_diff(r: _Run, mode: str | None) -> float:
    direct = r.estimate("direct").x_hat
    modes = [mode] if mode not in (None, "direct") else ["indirect-feedforward", "indirect-feedback"]
    return max(float(np.max(np.abs(direct - r.estimate(m).x_hat))) for m in modes)


def _noise(sensor: str) -> tuple[str, str, str]:
    return ("q1", "q2", "T1") if sensor == "accel" else ("q3", "q4", "T2")


def _noise_density(r: _Run, sensor: str) -> float:
    return float(math.sqrt(getattr(r.scenario, _noise(sensor)[0])))


def _adev(r: _Run, sensor: str, tau: float) -> float:
    if not tau > 0:
        raise ExpressionError(f"adev(): tau = {tau!r} is not allowed: give a time > 0 s.", "tau")
    qw, qb, T = (getattr(r.scenario, n) for n in _noise(sensor))
    return float(adev_closed_form(tau, qw, qb, T))


#: The still recording the Allan tab simulates by default (s).
ALLAN_DURATION = 3600.0


@lru_cache(maxsize=8)
def _white_read(sensor: str, fields: tuple, seed: int) -> float:
    """The Allan tab's reading of one sensor (its ``_sensor_curves``): the still recording of the
    sensor's fields ``(h, q_white, q_bias, T, discretization)``, cached on them."""
    h, qw, qb, T, disc = fields
    # the other sensor's fields mirror this one's: valid whenever these are, and never read
    sc = Scenario(h=h, aid_interval=h, q1=qw, q2=qb, q3=qw, q4=qb, T1=T, T2=T, discretization=disc)
    curve = allan_of_series(still_error(sc, sensor, seed=seed, duration=ALLAN_DURATION), sc.h)
    return float(read_white_noise(curve.tau, curve.adev))


def _adev_read(r: _Run, sensor: str) -> float:
    sc = r.scenario
    qw, qb, T = (getattr(sc, n) for n in _noise(sensor))
    seed = r.sim.seed if isinstance(r.sim.seed, int) else 0
    return _white_read(sensor, (sc.h, qw, qb, T, sc.discretization), int(seed))


_S = "the state's unit (x m, v m/s, b1 m/s^2, theta rad, b2 rad/s)"
_SER = "the series' unit"

_TABLE = (
    Quantity("sigma", "The filter's one-sigma of a state: 'steady' is the steady state just after an "
             "update (the Gain and covariance tab's steady posterior sigma, from the Riccati equation), "
             "'end' the last sample, a number the sample nearest that time (the Estimates tab's "
             "band is +-2 sigma: its half-width is 2 sigma).", _S, "sigma(state, at='steady')",
             (_req("state", "state"), _p("at", "at", "steady")), _sigma),
    Quantity("rms_sigma", "The RMS over time of the filter's sigma of a state, from `after` s on (the "
             "Errors tab's 'RMS sigma (filter)' column at after=0).", _S, "rms_sigma(state, after=0)",
             (_req("state", "state"), _p("after", "time", 0.0)), _rms_sigma),
    Quantity("rmse", "The RMSE of the filter's estimate of a state against the truth over "
             "after <= t (<= until) (the Errors tab's RMSE column at after=0).", _S,
             "rmse(state, after=0, until=None)",
             (_req("state", "state"), _p("after", "time", 0.0), _p("until", "time")), _rmse),
    Quantity("nees_mean", "The time mean of the NEES from `after` s on (5 for a consistent filter; the "
             "Errors tab's table).", "", "nees_mean(after=0)", (_p("after", "time", 0.0),),
             _consistency("nees", inside=False)),
    Quantity("nis_mean", "The mean NIS over the aiding epochs from `after` s on (2 for a consistent "
             "filter; the Errors tab's table).", "", "nis_mean(after=0)", (_p("after", "time", 0.0),),
             _consistency("nis", inside=False)),
    Quantity("inside_nees", "The fraction (0 to 1) of samples from `after` s on whose NEES lies inside "
             "its 95 % chi-square(5) band (0.95 for a consistent filter).", "", "inside_nees(after=0)",
             (_p("after", "time", 0.0),), _consistency("nees", inside=True)),
    Quantity("inside_nis", "The fraction (0 to 1) of aiding epochs from `after` s on whose NIS lies "
             "inside its 95 % chi-square(2) band.", "", "inside_nis(after=0)",
             (_p("after", "time", 0.0),), _consistency("nis", inside=True)),
    Quantity("chi2_band", "An edge of the 95 % chi-square band of one run's NEES (dof = 5) or NIS "
             "(dof = 2): the dashed lines of the NEES and NIS figures.", "", "chi2_band(dof, side)",
             (_req("dof", "count"), _req("side", "side")), _chi2),
    Quantity("peak", "The largest magnitude, max abs(y), of a series over after <= t (<= until).", _SER,
             "peak(series, after=0, until=None)",
             (_req("series", "series"), _p("after", "time", 0.0), _p("until", "time")), _peak),
    Quantity("mean", "The time mean of a series over after <= t (<= until).", _SER,
             "mean(series, after=0, until=None)",
             (_req("series", "series"), _p("after", "time", 0.0), _p("until", "time")), _mean),
    Quantity("final", "The last value of a series (at the end of the run).", _SER, "final(series)",
             (_req("series", "series"),), _final),
    Quantity("value", "A series' value at the sample nearest time t.", _SER, "value(series, t)",
             (_req("series", "series"), _req("t", "time")), _value),
    Quantity("gain", "The Kalman gain of a state for its measurement (x, v, b1: the position; theta, "
             "b2: the angle): 'steady' from the Riccati equation (the Gain tab's dashed line), a number "
             "the gain at the aiding epoch nearest that time.", "state unit / measurement unit",
             "gain(state, at='steady')", (_req("state", "state"), _p("at", "at", "steady")), _gain),
    Quantity("settle_time", "When every gain has settled to within 1 % of its steady state (the Gain "
             "tab's 'Settled after ...').", "s", "settle_time()", (), _settle_time),
    Quantity("bias_sigma", "The stationary sigma sqrt(q T / 2) of a Gauss-Markov bias (b1: q2, T1; b2: "
             "q4, T2), as the sidebar's side text gives it.", "m/s^2 (b1), rad/s (b2)", "bias_sigma(bias)",
             (_req("bias", "bias"),), _bias_sigma),
    Quantity("euler_inflation", "Forward Euler's inflation 1 / (1 - h / 2T) of a bias's variance at this "
             "run's h and T (the discretization line under the figures).", "", "euler_inflation(bias)",
             (_req("bias", "bias"),), _euler_inflation),
    Quantity("phi", "An entry Phi[row, col] of the discrete transition matrix of the run's model, or of "
             "the other discretization's (the Model tab).", "", "phi(row, col, discretization=None)",
             (_req("row", "state"), _req("col", "state"), _p("discretization", "discretization")), _phi),
    Quantity("outage_sigma", "The filter's largest sigma of a state inside the (first) outage window: "
             "where the band is widest, just before the aiding returns (the INS drift tab).", _S,
             "outage_sigma(state)", (_req("state", "state"),), _outage_sigma),
    Quantity("outage_growth", "How many times the filter's sigma of a state grows inside the (first) "
             "outage: outage_sigma(state) over the sigma at the outage's start.", "",
             "outage_growth(state)", (_req("state", "state"),), _outage_growth),
    Quantity("outage_start", "The start of the (first) outage window.", "s", "outage_start()", (),
             _outage_edge(0, "outage_start")),
    Quantity("outage_end", "The end of the (first) outage window.", "s", "outage_end()", (),
             _outage_edge(1, "outage_end")),
    Quantity("smoothed_rmse", "The RMSE of the RTS smoother's estimate of a state from `after` s on "
             "(the Smoother tab's table at after=0).", _S, "smoothed_rmse(state, after=0)",
             (_req("state", "state"), _p("after", "time", 0.0)), _smoothed_rmse),
    Quantity("smoothed_sigma", "The RTS smoother's sigma of a state at a time ('steady': the middle of "
             "the run, 'end': the last sample; the Smoother tab's band).", _S,
             "smoothed_sigma(state, at='steady')", (_req("state", "state"), _p("at", "at", "steady")),
             _smoothed_sigma),
    Quantity("max_diff", "The largest difference abs(direct - indirect) over every state and time, for "
             "one indirect mode or both (the Compare tab's text).", "state units", "max_diff(mode=None)",
             (_p("mode", "mode"),), _max_diff),
    Quantity("noise_density", "A sensor's white-noise density, sqrt(q1) (accel) or sqrt(q3) (gyro): the "
             "Allan deviation's -1/2 line at tau = 1 s (VRW, ARW in SI units).",
             "m/s^2/sqrt(Hz) (accel), rad/s/sqrt(Hz) (gyro)", "noise_density(sensor)",
             (_req("sensor", "sensor"),), _noise_density),
    Quantity("adev", "The closed-form Allan deviation of a still sensor's error at averaging time tau "
             "(the Allan tab's thin black curve).", "m/s^2 (accel), rad/s (gyro)", "adev(sensor, tau)",
             (_req("sensor", "sensor"), _req("tau", "number")), _adev),
    Quantity("adev_read", "The -1/2 line read at tau = 1 s from the simulated still recording of the "
             "Allan tab (one hour at this h and seed): the tab's 'read at 1 s' marker.",
             "m/s^2/sqrt(Hz) (accel), rad/s/sqrt(Hz) (gyro)", "adev_read(sensor)",
             (_req("sensor", "sensor"),), _adev_read),
)

#: The run quantities by name (see :class:`Quantity`; :func:`quantity_table` lists them).
QUANTITIES: dict[str, Quantity] = {q.name: q for q in _TABLE}


def _fn(f: Callable[..., float], name: str) -> Callable[..., float]:
    def g(*args):
        for a in args:
            if isinstance(a, bool) or not isinstance(a, int | float):
                raise ExpressionError(f"{name}() takes numbers, not {a!r}.", name)
        try:
            return float(f(*(float(a) for a in args)))
        except (ValueError, OverflowError, ZeroDivisionError) as exc:
            raise ExpressionError(f"{name}{tuple(args)!r} has no value ({exc}).", name) from None
    return g


#: The plain functions an expression may call: ``{name: (function, signature, doc)}``.
FUNCTIONS: dict[str, tuple[Callable[..., float], str, str]] = {
    "abs": (_fn(abs, "abs"), "abs(x)", "The absolute value."),
    "sqrt": (_fn(math.sqrt, "sqrt"), "sqrt(x)", "The square root."),
    "exp": (_fn(math.exp, "exp"), "exp(x)", "The exponential function."),
    "log": (_fn(math.log, "log"), "log(x)", "The natural logarithm."),
    "log10": (_fn(math.log10, "log10"), "log10(x)", "The base-10 logarithm."),
    "min": (_fn(min, "min"), "min(a, b, ...)", "The smallest argument."),
    "max": (_fn(max, "max"), "max(a, b, ...)", "The largest argument."),
    "round": (_fn(lambda x, n=0: round(x, int(n)), "round"), "round(x, digits=0)",
              "The number rounded to that many decimals."),
}
_ARITY = {"abs": (1, 1), "sqrt": (1, 1), "exp": (1, 1), "log": (1, 1), "log10": (1, 1), "min": (1, 20),
          "max": (1, 20), "round": (1, 2)}

#: Named constants an expression may use.
CONSTANTS = {"pi": math.pi}

#: The special function of a prediction's answer: its argument evaluated on the run before.
BEFORE = "before"


def _field_value(r: _Run, name: str) -> Any:
    """The run's value of field ``name`` (the scenario's, the tuning's, or the dashboard's)."""
    f = FIELDS[name]
    values = getattr(r.run, "values", None) or {}
    if f.target == "scenario":
        return getattr(r.scenario, name)
    if f.target == "tuning":
        return getattr(r.tuning, name)
    if name == "mode":
        return r.run.mode
    if name == "seed":
        seed = r.sim.seed
        return seed if isinstance(seed, int) else values.get("seed", f.default)
    if name == "outage":
        return bool(r.scenario.outages)
    if name == "tuning":
        return values.get("tuning", "matched" if r.tuning.is_matched else "mistuned")
    if f.kind == "range":
        raise ExpressionError(f"{name} is a pair: use outage_start() and outage_end().", name)
    return values.get(name, f.default)


# --------------------------------------------------------------------------- parsing
_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
           ast.FloorDiv: operator.floordiv, ast.Mod: operator.mod, ast.Pow: operator.pow}
_CMPOPS = {ast.Lt: operator.lt, ast.LtE: operator.le, ast.Gt: operator.gt, ast.GtE: operator.ge,
           ast.Eq: operator.eq, ast.NotEq: operator.ne}
_CONSTRUCTS = {ast.Attribute: "attribute access", ast.Subscript: "a subscript ([...])",
               ast.Lambda: "a lambda", ast.ListComp: "a comprehension", ast.SetComp: "a comprehension",
               ast.DictComp: "a comprehension", ast.GeneratorExp: "a comprehension",
               ast.List: "a list", ast.Tuple: "a tuple", ast.Dict: "a dict", ast.Set: "a set",
               ast.Starred: "a starred argument", ast.NamedExpr: "an assignment (:=)",
               ast.JoinedStr: "an f-string", ast.Await: "await", ast.Yield: "yield",
               ast.YieldFrom: "yield"}


def _known(name: str) -> bool:
    return name in QUANTITIES or name in FUNCTIONS or name in CONSTANTS or name in FIELDS or name == BEFORE


def _unknown(name: str) -> ExpressionError:
    pool = [*QUANTITIES, *FUNCTIONS, *CONSTANTS, *FIELDS]
    hint = difflib.get_close_matches(name, pool, n=1)
    tip = f" (did you mean {hint[0]!r}?)" if hint else ""
    return ExpressionError(f"{name!r} is not a quantity, function or field of the lab{tip}: the "
                           f"quantities are {', '.join(QUANTITIES)}.", name)


def _describe(node: ast.AST) -> str:
    try:
        return ast.unparse(node)[:60]
    except Exception:  # pragma: no cover (unparse of a tree ast.parse made)
        return type(node).__name__


def _validate(tree: ast.Expression, allow_before: bool) -> None:
    """Refuse every construct, name and size outside the whitelist (see the module docstring)."""
    count = 0

    def visit(node: ast.AST, depth: int, in_before: bool) -> None:
        nonlocal count
        count += 1
        if count > MAX_NODES:
            raise ExpressionError(f"the expression has more than {MAX_NODES} parts: write a shorter one.",
                                  "expression")
        if depth > MAX_DEPTH:
            raise ExpressionError(f"the expression nests more than {MAX_DEPTH} deep: write a flatter one.",
                                  "expression")
        d = depth + 1
        if isinstance(node, ast.Expression):
            visit(node.body, d, in_before)
        elif isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, str):
                if len(v) > MAX_STRING:
                    raise ExpressionError(f"the string {v[:20]!r}... is longer than {MAX_STRING} characters.",
                                          "string")
            elif isinstance(v, bool) or (isinstance(v, int | float) and not isinstance(v, complex)):
                if isinstance(v, int) and not isinstance(v, bool) and abs(v) > 10**15:
                    raise ExpressionError(f"the number {v} is too large: write it as a float (e.g. 1e15).",
                                          "number")
            else:
                raise ExpressionError(f"the constant {v!r} is not allowed: use numbers and short strings.",
                                      "constant")
        elif isinstance(node, ast.Name):
            if not isinstance(node.ctx, ast.Load):
                raise ExpressionError(f"assigning to {node.id!r} is not allowed.", node.id)
            if not _known(node.id):
                raise _unknown(node.id)
            if node.id in QUANTITIES or node.id in FUNCTIONS or node.id == BEFORE:
                sig = QUANTITIES[node.id].signature if node.id in QUANTITIES else \
                    FUNCTIONS[node.id][1] if node.id in FUNCTIONS else "before(expression)"
                raise ExpressionError(f"{node.id} is a function: call it, e.g. {sig}.", node.id)
        elif isinstance(node, ast.Call):
            _validate_call(node, allow_before, in_before)
            inner = in_before or (isinstance(node.func, ast.Name) and node.func.id == BEFORE)
            for a in node.args:
                visit(a, d, inner)
            for k in node.keywords:
                visit(k.value, d, inner)
        elif isinstance(node, ast.BinOp):
            if type(node.op) not in _BINOPS:
                raise ExpressionError(f"the operator in {_describe(node)!r} is not allowed: use "
                                      "+ - * / // % **.", "operator")
            if isinstance(node.op, ast.Pow):
                e = node.right
                if isinstance(e, ast.UnaryOp) and isinstance(e.op, ast.USub | ast.UAdd):
                    e = e.operand
                if isinstance(e, ast.Constant) and isinstance(e.value, int | float) and \
                        abs(e.value) > MAX_EXPONENT:
                    raise ExpressionError(f"the exponent {e.value!r} in {_describe(node)!r} is too large: at "
                                          f"most {MAX_EXPONENT:g}.", "**")
            visit(node.left, d, in_before)
            visit(node.right, d, in_before)
        elif isinstance(node, ast.UnaryOp):
            if not isinstance(node.op, ast.USub | ast.UAdd | ast.Not):
                raise ExpressionError(f"the operator in {_describe(node)!r} is not allowed.", "operator")
            visit(node.operand, d, in_before)
        elif isinstance(node, ast.BoolOp):
            for operand in node.values:
                visit(operand, d, in_before)
        elif isinstance(node, ast.Compare):
            for op in node.ops:
                if type(op) not in _CMPOPS:
                    raise ExpressionError(f"the comparison in {_describe(node)!r} is not allowed: use "
                                          "< <= > >= == !=.", "comparison")
            visit(node.left, d, in_before)
            for c in node.comparators:
                visit(c, d, in_before)
        elif isinstance(node, ast.IfExp):
            visit(node.test, d, in_before)
            visit(node.body, d, in_before)
            visit(node.orelse, d, in_before)
        else:
            what = _CONSTRUCTS.get(type(node), type(node).__name__)
            raise ExpressionError(f"{what} ({_describe(node)!r}) is not allowed in an answer: use the "
                                  "quantities by name, e.g. sigma('x', 'steady').", what)

    visit(tree, 0, False)


def _validate_call(node: ast.Call, allow_before: bool, in_before: bool) -> None:
    """A call: a known function by name, with the arguments it takes (constants checked now)."""
    if not isinstance(node.func, ast.Name):
        what = "attribute access" if isinstance(node.func, ast.Attribute) else "calling an expression"
        raise ExpressionError(f"{what} ({_describe(node.func)!r}) is not allowed in an answer: call the "
                              "quantities by name, e.g. sigma('x', 'steady').", _describe(node.func))
    name = node.func.id
    if not _known(name):
        raise _unknown(name)
    if name == BEFORE:
        if not allow_before:
            raise ExpressionError("before(...) is only for a prediction's answer (the run before its "
                                  "change).", BEFORE)
        if in_before:
            raise ExpressionError("before(...) inside before(...) is not allowed.", BEFORE)
        if len(node.args) != 1 or node.keywords:
            raise ExpressionError("before() takes one expression, e.g. before(sigma('x')).", BEFORE)
        return
    if name in FUNCTIONS:
        lo, hi = _ARITY[name]
        if node.keywords or not lo <= len(node.args) <= hi:
            raise ExpressionError(f"{name}() takes {lo if lo == hi else f'{lo} to {hi}'} argument(s): "
                                  f"{FUNCTIONS[name][1]}.", name)
        return
    if name not in QUANTITIES:
        raise ExpressionError(f"{name} is a field, not a function: write {name} without brackets.", name)
    q = QUANTITIES[name]
    names = [p.name for p in q.params]
    if len(node.args) > len(q.params):
        raise ExpressionError(f"{name}() takes at most {len(q.params)} argument(s): {q.signature}.", name)
    given = dict(zip(names, node.args, strict=False))
    for k in node.keywords:
        if k.arg is None or k.arg not in names:
            raise ExpressionError(f"{name}() has no argument {k.arg!r}: {q.signature}.", name)
        if k.arg in given:
            raise ExpressionError(f"{name}() is given {k.arg} twice: {q.signature}.", name)
        given[k.arg] = k.value
    for p in q.params:
        if p.required and p.name not in given:
            raise ExpressionError(f"{name}() needs its argument {p.name}: {q.signature}.", name)
        arg = given.get(p.name)
        if isinstance(arg, ast.Constant):
            _check_arg(name, p, arg.value)


@lru_cache(maxsize=256)
def _parse(expr: str, allow_before: bool) -> ast.Expression:
    if not isinstance(expr, str) or not expr.strip():
        raise ExpressionError("the expression is empty: write one, e.g. sigma('x', 'steady').", "expression")
    if len(expr) > MAX_LENGTH:
        raise ExpressionError(f"the expression has {len(expr)} characters, over the limit of {MAX_LENGTH}.",
                              "expression")
    try:
        tree = ast.parse(expr.strip(), mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError) as exc:
        msg = getattr(exc, "msg", None) or str(exc) or type(exc).__name__
        raise ExpressionError(f"{expr.strip()[:60]!r} does not parse: {msg}.", "expression") from None
    _validate(tree, allow_before)
    return tree


def parse_expression(expr: str, allow_before: bool = False) -> ast.Expression:
    """Parse and check an answer expression without a run: the syntax, every name (a quantity,
    function, constant or field), every call's arguments (their number and names, and the
    constant ones' values: a state, a series...), and the limits of the module docstring.

    ``allow_before``: whether ``before(...)`` may appear (a prediction's answer). Returns the
    checked tree; raises :class:`ExpressionError` naming what is wrong.
    """
    return _parse(expr, bool(allow_before))


def names_in(expr: str) -> set[str]:
    """The names an (accepted) expression uses: quantities, functions, constants and fields."""
    return {n.id for n in ast.walk(parse_expression(expr, allow_before=True)) if isinstance(n, ast.Name)}


# --------------------------------------------------------------------------- evaluation
def _number(v: Any, where: ast.AST) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ExpressionError(f"{_describe(where)!r} does arithmetic on {v!r}: only numbers may be added, "
                              "multiplied or compared by size.", _describe(where))
    return float(v)


class _Evaluator:
    def __init__(self, run: _Run, before: _Run | None):
        self.run, self.before = run, before

    def eval(self, node: ast.AST, r: _Run) -> Any:
        if isinstance(node, ast.Expression):
            return self.eval(node.body, r)
        if isinstance(node, ast.Constant):
            v = node.value
            return float(v) if isinstance(v, int) and not isinstance(v, bool) else v
        if isinstance(node, ast.Name):
            if node.id in CONSTANTS:
                return CONSTANTS[node.id]
            return _field_value(r, node.id)
        if isinstance(node, ast.Call):
            return self.call(node, r)
        if isinstance(node, ast.BinOp):
            a = _number(self.eval(node.left, r), node)
            b = _number(self.eval(node.right, r), node)
            if isinstance(node.op, ast.Pow):
                if abs(b) > MAX_EXPONENT:
                    raise ExpressionError(f"the exponent {b:g} in {_describe(node)!r} is too large: at most "
                                          f"{MAX_EXPONENT:g}.", "**")
                if a < 0 and b != int(b):
                    raise ExpressionError(f"{_describe(node)!r} has no real value (a negative number to a "
                                          "fractional power).", "**")
            try:
                return float(_BINOPS[type(node.op)](a, b))
            except ZeroDivisionError:
                raise ExpressionError(f"{_describe(node)!r} divides by zero on this run.", "/") from None
            except OverflowError:
                raise ExpressionError(f"{_describe(node)!r} is too large a number.", "**") from None
        if isinstance(node, ast.UnaryOp):
            v = self.eval(node.operand, r)
            if isinstance(node.op, ast.Not):
                return not v
            v = _number(v, node)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BoolOp):
            if isinstance(node.op, ast.And):
                v = True
                for e in node.values:
                    v = self.eval(e, r)
                    if not v:
                        return v
                return v
            v = False
            for e in node.values:
                v = self.eval(e, r)
                if v:
                    return v
            return v
        if isinstance(node, ast.Compare):
            left = self.eval(node.left, r)
            for op, c in zip(node.ops, node.comparators, strict=True):
                right = self.eval(c, r)
                if isinstance(op, ast.Eq | ast.NotEq):
                    if isinstance(left, str) != isinstance(right, str):
                        raise ExpressionError(f"{_describe(node)!r} compares a string with a number.",
                                              "comparison")
                elif isinstance(left, str) or isinstance(right, str):
                    raise ExpressionError(f"{_describe(node)!r} orders strings: compare numbers by size, "
                                          "strings only with == and !=.", "comparison")
                if not _CMPOPS[type(op)](left, right):
                    return False
                left = right
            return True
        if isinstance(node, ast.IfExp):
            return self.eval(node.body if self.eval(node.test, r) else node.orelse, r)
        raise ExpressionError(f"{_describe(node)!r} is not allowed.", "expression")  # pragma: no cover

    def call(self, node: ast.Call, r: _Run) -> Any:
        name = node.func.id  # type: ignore[attr-defined]  # checked to be a Name (_validate_call)
        if name == BEFORE:
            if self.before is None:
                raise ExpressionError("before(...) needs the run before the change: it is a prediction's "
                                      "answer, checked after its change.", BEFORE)
            return self.eval(node.args[0], self.before)
        args = [self.eval(a, r) for a in node.args]
        if name in FUNCTIONS:
            return FUNCTIONS[name][0](*args)
        q = QUANTITIES[name]
        given = dict(zip([p.name for p in q.params], args, strict=False))
        for k in node.keywords:
            given[str(k.arg)] = self.eval(k.value, r)  # no **kwargs: _validate_call refuses them
        values = []
        for p in q.params:
            v = given.get(p.name, p.default)
            values.append(None if v is None and not p.required else _check_arg(name, p, v, r))
        try:
            out = q.function(r, *values)
        except ExpressionError:
            raise
        except (InscoreValueError, ValueError, FloatingPointError, ZeroDivisionError) as exc:
            raise ExpressionError(f"{name}() cannot be computed on this run: {exc}", name) from None
        return out


def evaluate(expr: str, run: Any, before: Any = None) -> float | str:
    """The value of answer expression ``expr`` on ``run`` (and ``before``, the run before a
    prediction's change, for ``before(...)``).

    Parameters
    ----------
    expr : str
        An expression over the quantities (see the module docstring).
    run
        Anything with ``scenario``, ``tuning``, ``mode``, ``sim`` (:class:`inscore.Simulation`)
        and ``est`` (:class:`inscore.Estimate`); ``smoothed``, ``estimate(mode)`` and ``values``
        are used when it has them (the dashboard's run does: the same smoother and filters).
    before : optional
        The run before a prediction's change.

    Returns
    -------
    float or str
        A number (every number is a float) or a string (a prediction's option).

    Raises
    ------
    ExpressionError
        The expression is refused (a name, a construct, a limit), an argument is wrong for this
        run (a time after its end, an outage it does not have), or its value is True/False.
    """
    tree = parse_expression(expr, allow_before=True)
    ctx = _Run(run)
    out = _Evaluator(ctx, None if before is None else _Run(before)).eval(tree, ctx)
    if isinstance(out, bool):
        raise ExpressionError(f"{expr.strip()[:60]!r} is a comparison (True or False): give the answer "
                              "itself, e.g. 'yes' if ... else 'no'.", "expression")
    if isinstance(out, int | float):
        return float(out)
    if isinstance(out, str):
        return out
    raise ExpressionError(f"{expr.strip()[:60]!r} gives {type(out).__name__}: an answer is a number or "
                          "a string.", "expression")  # pragma: no cover


def quantity_table() -> str:
    """A Markdown table of the quantities, the functions and the other names an answer may use
    (for the teachers' documentation)."""
    rows = ["| expression | unit | what it is |", "| --- | --- | --- |"]
    for q in QUANTITIES.values():
        rows.append(f"| `{q.signature}` | {q.unit or '-'} | {q.doc} |")
    for _, sig, doc in FUNCTIONS.values():
        rows.append(f"| `{sig}` | - | {doc} |")
    rows.append("| `pi` | - | 3.14159... |")
    rows.append("| `h`, `T1`, `q1`, `mode`, `seed`, ... | the field's | The run's value of any field of "
                "`inscore.fields.FIELDS` (the sidebar's controls). |")
    rows.append("| `before(expression)` | - | In a prediction's answer only: the expression on the run "
                "before the change. |")
    states = ", ".join(f"`{s}`" for s in STATE_NAMES)
    return ("\n".join(rows) + f"\n\nStates: {states}. Series (for peak, mean, final, value): a state's "
            "truth (`x`), `est_x`, `err_x`, `sigma_x`, `ins_x`, `smooth_x`, `smerr_x`, `smsigma_x` for every "
            "state, and `a`, `omega`, `a_m`, `omega_m`, `y_x`, `y_theta`, `nis`. Times are in seconds.\n")
