"""The parameter table: every parameter a user can set, described once.

Each :class:`Field` gives a parameter's name (the :class:`~inscore.Scenario` or
:class:`~inscore.Tuning` field, and the URL key), its unit, its default, the range a
control offers (``bounds``), whether a control moves on a log or a linear scale, and a
one-sentence help text. The dashboard's controls, URL keys and side texts, the ``inscore
run`` flags and their help, and the sweep fields are all generated from :data:`FIELDS`.

The bounds of the noise densities and correlation times span every grade of
:mod:`inscore.sensors` (a navigation-grade gyro bias has q4 ~ 1e-19), so a grade's values
can always be shown on the controls.

``bounds`` is the range of a control (slider, URL value): the engine's own validation
(:class:`~inscore.Scenario`) is the physical rule (``h > 0``, ``aid_interval`` a multiple
of ``h``, ...) and may accept more. The names are a contract (users' scripts, links and run
files use them): never rename one; add a field instead.

Groups, in the order the lab teaches them: ``imu`` (the sensor grade, q1..q4, T1, T2 and h),
``filter`` (mode and tuning), ``run`` (duration, seed, discretization), ``aiding`` (the aiding
grade, interval, r1, r2, outage), ``profile`` (the motion).

``smooth`` is a switch (target ``"view"``): the dashboard draws the RTS smoother over the
estimates, errors and INS views, and ``inscore run --smooth`` adds it to the summary and exports.

``sensor`` and ``aiding`` are dashboard selects (target ``"view"``): a grade name of
:data:`inscore.sensors.SENSOR_GRADES` / :data:`~inscore.sensors.AIDING_GRADES`, or ``"custom"``
when the values are not a grade's; the default ``"lab"`` is the grade of the lab's values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from .model.errors import InscoreValueError
from .model.profiles import PROFILES
from .sensors.grades import AIDING_GRADES, SENSOR_GRADES

__all__ = ["FIELDS", "GROUPS", "MODE_CHOICES", "PROFILE_USES", "Field", "check_value", "cli_flag",
           "fields_in", "quote_value"]

#: Filter modes offered to a user: the three filters, and "compare" (all three, the dashboard).
MODE_CHOICES = ("direct", "indirect-feedforward", "indirect-feedback")

#: Control groups, top-down in the order the lab is taught.
GROUPS = ("imu", "filter", "run", "aiding", "profile")


@dataclass(frozen=True)
class Field:
    """One user-settable parameter.

    Attributes
    ----------
    name : the Scenario/Tuning field name, the URL key and the sweep column.
    target : ``"scenario"``, ``"tuning"``, ``"run"`` (seed, mode) or ``"view"`` (a dashboard
        setting that is not part of the engine's input, such as the outage switch).
    kind : ``"float"``, ``"int"``, ``"str"`` (a choice), ``"bool"`` or ``"range"`` (a pair).
    unit : SI unit as text (``""`` for none).
    default : the lab's value.
    bounds : the range a control offers, ``(low, high)``; ``None`` for choices and switches.
    scale : ``"log"`` or ``"linear"``: how a slider moves.
    help : one sentence for tooltips, ``--help`` and side texts.
    label : the control's visible title (with the unit).
    group : one of :data:`GROUPS`.
    choices : the allowed values of a ``"str"`` field.
    step : a linear slider's step (``None``: the control chooses).
    flag : the ``inscore run`` flag without the dashes (``None``: no flag).
    """

    name: str
    target: str
    kind: str
    unit: str
    default: Any
    bounds: tuple[float, float] | None
    scale: str
    help: str
    label: str
    group: str
    choices: tuple[str, ...] = ()
    step: float | None = None
    flag: str | None = None

    def in_bounds(self, value: float) -> bool:
        """True when ``value`` lies inside :attr:`bounds` (always true without bounds)."""
        return self.bounds is None or self.bounds[0] <= value <= self.bounds[1]

    def describe_range(self) -> str:
        """The allowed range as text, e.g. ``"between 0.0001 and 0.1 s"``."""
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.bounds is None:
            return "on or off" if self.kind == "bool" else "any value"
        unit = f" {self.unit}" if self.unit else ""
        return f"between {self.bounds[0]:g} and {self.bounds[1]:g}{unit}"


def _f(name, target, kind, unit, default, bounds, scale, help, label, group, choices=(), step=None,
       flag=...):
    if flag is ...:
        flag = name.replace("_", "-") if target in ("scenario", "tuning") else None
    return Field(name, target, kind, unit, default, bounds, scale, help, label, group,
                 tuple(choices), step, flag)


_LAB_FREQ = 1.0 / (2.0 * math.pi)

_TABLE = (
    # --- the IMU (Task 3) and its sample interval -------------------------------------------
    _f("sensor", "view", "str", "", "lab", None, "linear",
       "A datasheet IMU grade (inscore.sensors): choosing one sets q1..q4, T1 and T2; custom once "
       "one of them is moved.", "sensor grade", "imu", ("custom", *SENSOR_GRADES)),
    _f("q1", "scenario", "float", "m^2/s^3", 0.01, (1e-14, 10.0), "log",
       "PSD of the accelerometer white noise w1; an IMU sample's noise sigma is sqrt(q1/h).",
       "q1 (m^2/s^3)", "imu"),
    _f("q2", "scenario", "float", "m^2/s^5", 0.16, (1e-14, 10.0), "log",
       "PSD of the noise driving the accelerometer bias b1; its stationary variance is q2 T1/2.",
       "q2 (m^2/s^5)", "imu"),
    _f("q3", "scenario", "float", "rad^2/s", 0.0025, (1e-14, 1.0), "log",
       "PSD of the gyro white noise w3; an IMU sample's noise sigma is sqrt(q3/h).",
       "q3 (rad^2/s)", "imu"),
    _f("q4", "scenario", "float", "rad^2/s^3", 0.1, (1e-20, 10.0), "log",
       "PSD of the noise driving the gyro bias b2; its stationary variance is q4 T2/2.",
       "q4 (rad^2/s^3)", "imu"),
    _f("T1", "scenario", "float", "s", 0.5, (0.01, 10_000.0), "log",
       "Correlation time of the accelerometer bias b1 (first-order Gauss-Markov).",
       "T1 (s)", "imu", flag="T1"),
    _f("T2", "scenario", "float", "s", 0.2, (0.01, 10_000.0), "log",
       "Correlation time of the gyro bias b2 (first-order Gauss-Markov).",
       "T2 (s)", "imu", flag="T2"),
    _f("h", "scenario", "float", "s", 0.01, (1e-4, 0.1), "log",
       "IMU sample interval and filter step; changing it does not change the sensors.",
       "h (s)", "imu"),
    # --- the filter (Task 4-5) -------------------------------------------------------------
    _f("mode", "run", "str", "", "direct", None, "linear",
       "Which filter runs: direct (total state), indirect feedforward or indirect feedback.",
       "mode", "filter", MODE_CHOICES, flag="mode"),
    _f("tuning", "view", "str", "", "matched", None, "linear",
       "Matched: the filter knows the truth's Q and R; mistuned: they are scaled.",
       "tuning", "filter", ("matched", "mistuned")),
    _f("q_scale", "tuning", "float", "", 1.0, (0.01, 100.0), "log",
       "Factor on the filter's process densities q1..q4 (mistuning).", "Q scale", "filter"),
    _f("r_scale", "tuning", "float", "", 1.0, (0.01, 100.0), "log",
       "Factor on the filter's measurement densities r1, r2 (mistuning).", "R scale", "filter"),
    _f("p0_scale", "tuning", "float", "", 1.0, (0.01, 100.0), "log",
       "Factor on the filter's initial covariance P0.", "P0 scale", "filter"),
    _f("smooth", "view", "bool", "", False, None, "linear",
       "Also run the RTS smoother, which uses the data after each time as well: the dashboard draws "
       "its estimate and +-2 sigma band over the filter's, inscore run prints its RMSE, and the "
       "exports add x_s and P_s.",
       "smoother overlay (RTS)", "filter", flag="smooth"),
    # --- the run ---------------------------------------------------------------------------
    _f("duration", "scenario", "float", "s", 100.0, (1.0, 1000.0), "linear",
       "Length of the run.", "duration (s)", "run", step=1.0),
    _f("seed", "run", "int", "", 0, (0, 2**31 - 1), "linear",
       "Seed of the random numbers: the same seed gives the same run.", "seed", "run", flag="seed"),
    _f("discretization", "scenario", "str", "", "euler", None, "linear",
       "Forward Euler (the lab's Phi = I + hA, Qd = hQ) or exact (the exact step of an IMU that "
       "samples: each reading held over the step, biases exp(-h/T); truth and filter agree at every h).",
       "discretization", "run", ("euler", "exact")),
    # --- aiding ----------------------------------------------------------------------------
    _f("aiding", "view", "str", "", "lab", None, "linear",
       "An aiding grade (inscore.sensors): choosing one sets aid_interval, r1 and r2 for the "
       "current h; custom once one of them is moved.", "aiding grade", "aiding",
       ("custom", *AIDING_GRADES)),
    _f("aid_interval", "scenario", "float", "s", 0.1, (1e-4, 10.0), "log",
       "Time between aiding measurements, a whole multiple of h.", "aiding interval (s)", "aiding"),
    _f("r1", "scenario", "float", "m^2 s", 0.001, (1e-6, 100.0), "log",
       "PSD of the position-aiding noise v1; a measurement's variance is r1/aid_interval.",
       "r1 (m^2 s)", "aiding"),
    _f("r2", "scenario", "float", "rad^2 s", 4e-5, (1e-8, 0.1), "log",
       "PSD of the angle-aiding noise v2; a measurement's variance is r2/aid_interval.",
       "r2 (rad^2 s)", "aiding"),
    _f("outage", "view", "bool", "", False, None, "linear",
       "Switch the aiding off inside the outage window.", "outage", "aiding"),
    _f("outage_window", "view", "range", "s", (40.0, 60.0), (0.0, 1000.0), "linear",
       "Start and end of the outage: no aiding in [start, end).", "outage window (s)", "aiding",
       step=0.5),
    # --- the motion (Task 1) ---------------------------------------------------------------
    _f("profile", "scenario", "str", "", "lab", None, "linear",
       "The true motion: the lab's, a sine, a step, or standing still.",
       "motion profile", "profile", tuple(PROFILES)),
    _f("amplitude", "scenario", "float", "m/s^2", 0.5, (-5.0, 5.0), "linear",
       "Acceleration amplitude of the sine and step profiles.", "amplitude (m/s^2)", "profile",
       step=0.05),
    _f("rate_amplitude", "scenario", "float", "rad/s", 0.2, (-2.0, 2.0), "linear",
       "Angular-rate amplitude of the sine and step profiles.", "rate amplitude (rad/s)", "profile",
       step=0.01),
    _f("frequency", "scenario", "float", "Hz", _LAB_FREQ, (0.0, 5.0), "linear",
       "Frequency of the sine profile; the lab's 1 rad/s is 0.159 Hz.", "frequency (Hz)", "profile",
       step=0.005),
    _f("step_time", "scenario", "float", "s", 1.0, (0.0, 1000.0), "linear",
       "Time of the step profile's step.", "step time (s)", "profile", step=0.5),
)

#: Every user-settable parameter by name, in the order the lab is taught (see :data:`GROUPS`).
FIELDS: dict[str, Field] = {f.name: f for f in _TABLE}

#: Which profiles use a profile parameter (its control is hidden for the others).
PROFILE_USES = {"amplitude": ("sine", "step"), "rate_amplitude": ("sine", "step"),
                "frequency": ("sine",), "step_time": ("step",)}


def fields_in(group: str) -> tuple[Field, ...]:
    """The fields of one group (see :data:`GROUPS`), in table order."""
    if group not in GROUPS:
        raise ValueError(f"group = {group!r} is not one of {', '.join(GROUPS)}")
    return tuple(f for f in _TABLE if f.group == group)


def cli_flag(name: str) -> str:
    """The ``inscore run`` flag of a field, with its dashes (``"aid_interval"`` -> ``"--aid-interval"``)."""
    f = FIELDS[name]
    if f.flag is None:
        raise KeyError(f"{name} has no command-line flag")
    return f"--{f.flag}"


def quote_value(value: Any, limit: int = 40) -> str:
    """``value`` as a sentence quotes it: its ``repr``, at most ``limit`` characters of it; a
    longer one is cut and says so, with the length of the whole.

    >>> quote_value("abc")
    "'abc'"
    >>> quote_value("x" * 100, limit=5)
    "'xxxxx'... (the first 5 of 100 characters)"
    """
    if isinstance(value, str):  # the prefix's repr: a 100 kB string is never repr'd whole
        if len(value) <= limit:
            return repr(value)
        return f"{value[:limit]!r}... (the first {limit} of {len(value):,} characters)"
    try:
        r = repr(value)
    except Exception:  # a value whose repr fails is still a sentence
        r = f"<{type(value).__name__}>"
    if len(r) <= limit:
        return r
    return f"{r[:limit]}... (the first {limit} of {len(r):,} characters)"


_TRUE, _FALSE = ("1", "true", "True"), ("0", "false", "False")


def check_value(name: str, value: Any, choices: tuple[str, ...] | None = None, *, text: bool = False,
                title: str | None = None) -> Any:
    """``value`` for field ``name`` checked against the table: its kind, its bounds or choices.

    The one check of a field's value, for a value that comes typed from a file (a lab's TOML,
    :mod:`inscore.lab`) and, with ``text=True``, for what a browser or a link sends (the
    dashboard's ``app.page.controls.coerce``). A ``"float"`` field takes an int or a float (not a
    bool), finite and inside :attr:`Field.bounds`; an ``"int"`` field a whole number inside them;
    a ``"str"`` field one of its choices (or of ``choices``, which replaces them: the dashboard's
    ``mode`` adds "compare"); a ``"bool"`` field true or false; a ``"range"`` field a pair
    ``[start, end]`` with ``low <= start < end <= high``.

    Parameters
    ----------
    name : str
        The field's name in :data:`FIELDS`.
    value
        The value to check.
    choices : tuple of str, optional
        The values a ``"str"`` field allows, in place of the table's.
    text : bool
        Also take the texts a URL or a widget sends: a number as a string, ``"0"``/``"1"``/
        ``"true"``/``"false"`` (and 0/1) for a bool, any two numbers for a range.
    title : str, optional
        How the sentence names the field (default ``name``; the dashboard gives the control's label).

    Returns
    -------
    The value as the field's type (float, int, str, bool, or a tuple of two floats).

    Raises
    ------
    InscoreValueError
        One sentence naming the field, the value (:func:`quote_value`) and what is allowed
        (``param`` is ``name``).
    """
    f = FIELDS.get(name)
    if f is None:
        raise InscoreValueError(f"{quote_value(name)} is not a field of the parameter table "
                                "(inscore.fields.FIELDS).", name)
    title = name if title is None else title
    unit = f" {f.unit}" if f.unit else ""

    def refuse(rule: str, shown: str | None = None):
        raise InscoreValueError(f"{title} = {quote_value(value) if shown is None else shown} is not "
                                f"allowed: {rule}.", name)

    if f.kind == "bool":
        if isinstance(value, bool):
            return value
        if text and type(value) is not float and (value in _TRUE or value in _FALSE):
            return value in _TRUE  # a link may say ?smooth=1
        refuse("give true or false (on or off)")
    if f.kind == "str":
        allowed = f.choices if choices is None else tuple(choices)
        if not (isinstance(value, str) and value in allowed):
            refuse("choose one of " + ", ".join(repr(c) for c in allowed))
        return value
    lo, hi = f.bounds if f.bounds is not None else (-math.inf, math.inf)
    if f.kind == "range":
        pair = isinstance(value, list | tuple) and len(value) == 2
        if text and not pair and not isinstance(value, str):
            try:
                pair = len(value) == 2
            except TypeError:
                pair = False
        ok = pair and all(not isinstance(v, bool) and (isinstance(v, int | float) or text) for v in value)
        try:
            a, b = (float(v) for v in value) if ok else (math.nan, math.nan)
        except (TypeError, ValueError, OverflowError):
            ok = False
        if not ok:
            refuse(f"give [start, end] in{unit}")
        if not (math.isfinite(a) and math.isfinite(b) and lo <= a < b <= hi):
            refuse(f"it needs {lo:g} <= start < end <= {hi:g}{unit}", f"({a:g}, {b:g}){unit}")
        return (a, b)
    number = isinstance(value, int | float) or (text and isinstance(value, str))
    if isinstance(value, bool) or not number:
        refuse(f"give a number {f.describe_range()}")
    try:
        v = float(value)
    except (ValueError, OverflowError):
        refuse(f"give a number {f.describe_range()}")
    if f.kind == "int":
        whole = f"give a whole number from {lo:,} to {hi:,}"
        if not (math.isfinite(v) and v == int(v)):
            refuse(whole)
        if not lo <= int(v) <= hi:
            refuse(whole, f"{int(v):,}{unit}")
        return int(v)
    if not math.isfinite(v):
        refuse(f"give a finite number {f.describe_range()}")
    if not lo <= v <= hi:
        refuse(f"give a number {f.describe_range()}", f"{v:g}{unit}")
    return v
