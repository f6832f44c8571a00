r"""The run: truth, sensors, aiding and discretization (:class:`Scenario`, a frozen dataclass).

The physics, stated once for the whole package
----------------------------------------------
Truth (lab Task 1-2): :math:`\dot x = v`, :math:`\dot v = a`, :math:`\dot\theta = \omega`.

IMU (Task 3), the bias *adds* to the reading:

.. math::

    a_m = a + b_1 + w_1, \qquad \omega_m = \omega + b_2 + w_3,

    \dot b_1 = -b_1/T_1 + w_2, \qquad \dot b_2 = -b_2/T_2 + w_4 .

``q1..q4`` are the continuous-time (two-sided) power spectral densities of
``w1..w4``. A sampled IMU reading carries white noise of *sample* variance
``q/h``, so the velocity increment it causes, ``h w``, has variance ``q h``:
exactly the ``Qd = h Q`` of the filter (lab eq. 13). Changing ``h`` therefore
never changes the sensors. A bias in stationarity has variance ``q T / 2``.

Aiding: ``y1 = x + v1`` (position) and ``y2 = theta + v2`` (angle) every
``aid_interval`` seconds, with densities ``r1, r2``: the sample variance of
``v`` is ``r / aid_interval`` (``Rd = R / h_aid``), except inside outage windows
``[start, end)`` where there is no aiding.

The filter state is ``[x, v, b1, theta, b2]``, its input the IMU readings
``u = [a_m, omega_m]``. Because the bias adds to the reading, the filter
subtracts it: ``v' = a_m - b1 - w1``. The report's ``A`` matrix carries ``+1``
in the bias columns, i.e. the opposite sign convention (``a_m = a - b1``); the
structure (eq. 4, 7, 11) is otherwise the same.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

from .errors import InscoreValueError
from .profiles import PROFILES
from .values import fail, finite, nonneg, positive, vector

__all__ = [
    "DISCRETIZATIONS",
    "MAX_STEPS",
    "Scenario",
    "bytes_per_step",
    "euler_variance_inflation",
    "snap_aid_interval",
    "step_count",
]

#: The largest run (number of IMU samples) the engine accepts.
MAX_STEPS = 20_000_000

#: The allowed ``Scenario.discretization`` values (:mod:`inscore.discretize`).
DISCRETIZATIONS = ("euler", "exact")


def bytes_per_step() -> int:
    """Approximate memory one IMU sample costs in a simulated and filtered run (bytes).

    Simulation (10 float64 series) + one estimate (``x_hat``, ``x_ins``: 5 each,
    ``P``: 25) + the cached covariance sequence (25): 70 float64 values.
    """
    return 70 * 8


def step_count(duration: float, h: float) -> int:
    """Number of IMU samples of a run of ``duration`` s at step ``h`` s: ``floor(duration / h) + 1``
    (t = 0, h, ..., (N-1) h <= duration).

    The ``+ 1e-9`` (of a step) absorbs the binary rounding of ``duration / h``: 0.3 / 0.1 is
    2.9999999999999996, and a 0.3 s run at h = 0.1 s keeps its last sample, while no real
    fraction of a step a user can mean is that small.

    Parameters
    ----------
    duration : float
        Length of the run (s), >= 0.
    h : float
        Sample interval (s), > 0.

    Returns
    -------
    int
        ``int(floor(duration / h + 1e-9)) + 1``; :attr:`Scenario.n_steps` is this of its fields.
    """
    return int(math.floor(duration / h + 1e-9)) + 1


def snap_aid_interval(h: float, aid_interval: float) -> float:
    """The aiding interval as the nearest whole multiple of ``h``, at least one step:
    ``max(1, round(aid_interval / h)) * h`` (s).

    A :class:`Scenario` accepts only whole multiples of ``h``; an aiding grade's rate and a
    dashboard's slider give any interval, and this is the one they run at.

    Parameters
    ----------
    h : float
        IMU sample interval (s), > 0.
    aid_interval : float
        The wanted time between aiding measurements (s).

    Returns
    -------
    float
    """
    return max(1, round(aid_interval / h)) * h


def euler_variance_inflation(h: float, T: float) -> float:
    """Factor by which forward Euler inflates a Gauss-Markov variance: ``1 / (1 - h / 2T)``.

    The Euler recursion ``b[k+1] = (1 - h/T) b[k] + w``, ``var w = q h``, has the
    stationary variance ``(q T / 2) / (1 - h / (2 T))`` instead of ``q T / 2``.
    Returns ``inf`` where Euler is unstable (``h >= 2 T``).
    """
    r = h / (2.0 * T)
    return math.inf if r >= 1.0 else 1.0 / (1.0 - r)




@dataclass(frozen=True)
class Scenario:
    """One run of the lab: truth, IMU, aiding and the discretization.

    Every field is checked when the scenario is made; a bad value raises
    :class:`~inscore.InscoreValueError` naming the field, the value and the
    allowed range. Make variants with :func:`dataclasses.replace` (or
    :meth:`replace`), which checks again.

    Defaults are the lab's (h, duration, aid_interval, T1, T2, profile) and noise
    levels chosen so the figures look like the report's: raw ``a_m`` has a noise
    sigma of 1 m/s^2 against a 0.5 m/s^2 signal, raw ``omega_m`` 0.5 rad/s against
    0.2 rad/s, the biases wander with sigma 0.2 m/s^2 and 0.1 rad/s, the aiding
    has sigma 0.1 m and 0.02 rad, and the filter settles within about 1 s. (With
    the lab's short correlation times the biases are only weakly observable:
    raise T1, T2 to watch the filter lock on to them.)
    """

    h: float = 0.01
    """IMU sample interval and filter step (s), > 0."""
    duration: float = 100.0
    """Length of the run (s), > 0; the run has ``floor(duration / h) + 1`` samples (:attr:`n_steps`)."""
    aid_interval: float = 0.1
    """Time between aiding measurements (s): a whole multiple of ``h`` (lab: 0.1 s, every 10th sample)."""
    T1: float = 0.5
    """Correlation time of the accelerometer bias b1 (s), > 0."""
    T2: float = 0.2
    """Correlation time of the gyro bias b2 (s), > 0."""
    q1: float = 0.01
    """PSD of the accelerometer white noise w1 ((m/s^2)^2/Hz = m^2/s^3); sample sigma sqrt(q1/h)."""
    q2: float = 0.16
    """PSD of the b1 driving noise w2 ((m/s^2)^2 / s per Hz = m^2/s^5); stationary var q2 T1 / 2."""
    q3: float = 0.0025
    """PSD of the gyro white noise w3 ((rad/s)^2/Hz = rad^2/s); sample sigma sqrt(q3/h)."""
    q4: float = 0.1
    """PSD of the b2 driving noise w4 (rad^2/s^3); stationary var q4 T2 / 2."""
    r1: float = 0.001
    """PSD of the position aiding noise v1 (m^2 s); sample variance r1 / aid_interval."""
    r2: float = 4e-5
    """PSD of the angle aiding noise v2 (rad^2 s); sample variance r2 / aid_interval."""
    profile: str = "lab"
    """Motion profile, one of :data:`inscore.PROFILES` ("lab", "sine", "step", "still")."""
    amplitude: float = 0.5
    """Acceleration amplitude of the "sine" and "step" profiles (m/s^2)."""
    rate_amplitude: float = 0.2
    """Angular-rate amplitude of the "sine" and "step" profiles (rad/s)."""
    frequency: float = 1.0 / (2.0 * math.pi)
    """Frequency of the "sine" profile (Hz), >= 0; the default is the lab's 1 rad/s."""
    step_time: float = 1.0
    """Time of the "step" profile's step (s), >= 0."""
    outages: tuple[tuple[float, float], ...] = ()
    """Windows ``(start, end)`` in s, ``0 <= start < end <= duration``, with no aiding in ``[start, end)``."""
    discretization: str = "euler"
    """"euler" (the lab's: Phi = I + hA, Qd = hQ) or "exact" (the exact one-step model of an IMU that
    samples: each reading held over the step, biases decaying by exp(-h/T)); truth and filter use it."""
    x0: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    """Mean of the initial state ``[x, v, b1, theta, b2]`` (the filter's prior mean when matched)."""
    P0: tuple[float, ...] | None = None
    """Variances of the initial state (diagonal); ``None``: (0.1 m^2, 0.01 (m/s)^2,
    stationary var b1, 0.01 rad^2, stationary var b2). The truth starts at a draw from N(x0, P0)."""

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731  (frozen)
        h = positive("h", self.h, "s")
        set_("h", h)
        duration = positive("duration", self.duration, "s")
        set_("duration", duration)
        for name in ("T1", "T2"):
            set_(name, positive(name, getattr(self, name), "s"))
        for name in ("q1", "q2", "q3", "q4"):
            set_(name, nonneg(name, getattr(self, name), ""))
        for name in ("r1", "r2"):
            set_(name, positive(name, getattr(self, name),
                                 "(a Kalman update with zero measurement noise divides by zero)"))
        if self.profile not in PROFILES:
            fail("profile", self.profile, f"choose one of {', '.join(map(repr, PROFILES))}")
        for name in ("amplitude", "rate_amplitude"):
            set_(name, finite(name, getattr(self, name)))
        freq = finite("frequency", self.frequency)
        if freq < 0:
            fail("frequency", self.frequency, "it must be >= 0 Hz")
        set_("frequency", freq)
        st = finite("step_time", self.step_time)
        if st < 0:
            fail("step_time", self.step_time, "it must be >= 0 s")
        set_("step_time", st)
        if self.discretization not in DISCRETIZATIONS:
            fail("discretization", self.discretization, 'choose "euler" or "exact"')

        # --- the run's size --------------------------------------------------
        ratio = duration / h
        if not ratio < MAX_STEPS:  # also catches an overflow to inf
            steps = self.n_steps if ratio < 1e15 else ratio
            gb = steps * bytes_per_step() / 1e9
            count = f"{steps:,}" if isinstance(steps, int) else f"{steps:.3g}"
            raise InscoreValueError(
                f"duration / h = {duration:g} s / {h:g} s = {count} steps is over the limit of "
                f"{MAX_STEPS:,} steps: it would need about {gb:.3g} GB of memory. Shorten "
                f"duration or increase h.", "duration")

        # --- aiding --------------------------------------------------------
        ai = finite("aid_interval", self.aid_interval)
        # Tolerances for decimal values stored in binary: 1e-9 (relative) keeps aid_interval = h
        # or = duration legal when computed differently (0.3 / 3 = 0.09999999999999999); 1e-6 of
        # the ratio takes 0.3 at h = 0.1 (ratio 2.9999999999999996) as exactly 3 steps (snapped
        # below) but refuses a real fraction of a step (0.15 at h = 0.1, off by 0.5).
        if ai < h * (1 - 1e-9):
            fail("aid_interval", self.aid_interval, f"it must be >= h = {h:g} s")
        if ai > duration * (1 + 1e-9):
            fail("aid_interval", self.aid_interval, f"it must be <= duration = {duration:g} s")
        ratio = ai / h
        if abs(ratio - round(ratio)) > 1e-6 * ratio:
            lo, hi = math.floor(ratio) * h, math.ceil(ratio) * h
            fail("aid_interval", self.aid_interval,
                  f"it must be a whole multiple of h = {h:g} s (for example {lo:g} or {hi:g} s)")
        set_("aid_interval", round(ratio) * h)

        # --- outages -------------------------------------------------------
        try:
            windows = tuple(tuple(w) for w in self.outages)
        except TypeError:
            fail("outages", self.outages, "give a sequence of (start, end) pairs in s")
        clean = []
        for i, w in enumerate(windows):
            if len(w) != 2:
                fail(f"outages[{i}]", w, "each outage is a (start, end) pair in s")
            s0 = finite(f"outages[{i}] start", w[0])
            s1 = finite(f"outages[{i}] end", w[1])
            if not (0.0 <= s0 < s1 <= duration):
                fail(f"outages[{i}]", w,
                      f"it needs 0 <= start < end <= duration = {duration:g} s")
            clean.append((s0, s1))
        set_("outages", tuple(clean))

        # --- initial state ---------------------------------------------------
        set_("x0", vector("x0", self.x0, 5))
        if self.P0 is not None:
            set_("P0", vector("P0", self.P0, 5, positive=True))

        # --- forward Euler of the Gauss-Markov biases --------------------------
        if self.discretization == "euler":
            for name in ("T1", "T2"):
                T = getattr(self, name)
                if h >= 2.0 * T:
                    raise InscoreValueError(
                        f"h = {h:g} s is not allowed with {name} = {T:g} s and forward Euler: "
                        f"the bias recursion b[k+1] = (1 - h/{name}) b[k] is unstable for "
                        f"h >= 2*{name} = {2 * T:g} s. Use h < {2 * T:g} s or "
                        f'discretization="exact".', "h")

    # ------------------------------------------------------------------ diagnostics
    def notes(self) -> tuple[str, ...]:
        """Diagnostics a user should read, as data (never raised, never warned).

        Today: forward Euler inflating a bias variance by more than 5 %
        (:func:`euler_variance_inflation`). The CLI prints each as a warning line, the
        dashboard shows it beside the figures, a sweep reports each once.
        """
        out = []
        if self.discretization == "euler":
            for name, state in (("T1", "b1"), ("T2", "b2")):
                T = getattr(self, name)
                infl = euler_variance_inflation(self.h, T)
                if infl > 1.05:
                    out.append(
                        f"forward Euler with h = {self.h:g} s and {name} = {T:g} s inflates the "
                        f"{state} variance by {100 * (infl - 1):.1f}% (1/(1 - h/2{name})); "
                        f'use a smaller h or discretization="exact".')
        return tuple(out)

    # ------------------------------------------------------------------ derived
    @property
    def n_steps(self) -> int:
        """Number of IMU samples ``N = floor(duration / h) + 1`` (t = 0, h, ..., (N-1) h <= duration;
        :func:`step_count`)."""
        return step_count(self.duration, self.h)

    @property
    def aid_every(self) -> int:
        """Aiding every ``aid_every``-th IMU sample (``aid_interval / h``)."""
        return int(round(self.aid_interval / self.h))

    def stationary_variances(self) -> tuple[float, float]:
        """Stationary variances of ``(b1, b2)`` under this scenario's discretization."""
        out = []
        for T, q in ((self.T1, self.q2), (self.T2, self.q4)):
            infl = euler_variance_inflation(self.h, T) if self.discretization == "euler" else 1.0
            out.append(0.5 * q * T * infl)
        return out[0], out[1]

    def P0_diag(self) -> tuple[float, float, float, float, float]:
        """The initial-state variances actually used (``P0`` or its documented default)."""
        if self.P0 is not None:
            return self.P0  # type: ignore[return-value]
        vb1, vb2 = self.stationary_variances()
        # A bias with q = 0 has variance 0; keep the prior proper (NEES needs P0 > 0).
        return (0.1, 0.01, max(vb1, 1e-12), 0.01, max(vb2, 1e-12))

    def replace(self, **changes) -> Scenario:
        """A copy with ``changes`` applied and checked again (``dataclasses.replace``)."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The public fields as plain JSON-able values."""
        d = {f.name: getattr(self, f.name) for f in fields(self) if not f.name.startswith("_")}
        d["outages"] = [list(w) for w in self.outages]
        d["x0"] = list(self.x0)
        d["P0"] = None if self.P0 is None else list(self.P0)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Scenario:
        """Inverse of :meth:`to_dict`; unknown keys are refused with their names."""
        names = {f.name for f in fields(cls) if not f.name.startswith("_")}
        unknown = sorted(set(d) - names)
        if unknown:
            raise InscoreValueError(
                f"unknown scenario field(s) {', '.join(unknown)}; the fields are "
                f"{', '.join(sorted(names))}.", unknown[0])
        d = dict(d)
        if "outages" in d and d["outages"] is not None:
            d["outages"] = tuple(tuple(w) for w in d["outages"])
        for k in ("x0", "P0"):
            if d.get(k) is not None:
                d[k] = tuple(d[k])
        return cls(**d)


