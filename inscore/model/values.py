"""The filter's state names and units, and the checks every input value goes through.

Each check returns the value as a float (or a tuple of floats) or raises
:class:`~inscore.InscoreValueError` with one sentence naming the parameter, the value
and the allowed range. :class:`~inscore.Scenario` and :class:`~inscore.Tuning` use them.
"""

from __future__ import annotations

import math
from typing import Any

from .errors import InscoreValueError

__all__ = ["STATE_NAMES", "STATE_UNITS", "fail", "finite", "nonneg", "positive", "vector"]

#: The filter's states, in the order of every state vector and covariance: position, velocity,
#: accelerometer bias, angle, gyro bias.
STATE_NAMES = ("x", "v", "b1", "theta", "b2")
#: The SI unit of each state of :data:`STATE_NAMES`.
STATE_UNITS = ("m", "m/s", "m/s^2", "rad", "rad/s")


def fail(name: str, value: Any, allowed: str) -> None:
    """Raise :class:`~inscore.InscoreValueError`: ``name = value is not allowed: allowed.``"""
    raise InscoreValueError(f"{name} = {value!r} is not allowed: {allowed}.", name)


def finite(name: str, value: Any) -> float:
    """``value`` as a finite float, or :func:`fail` naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        fail(name, value, "it must be a number")
    if not math.isfinite(v):
        fail(name, value, "it must be a finite number (not NaN or infinity)")
    return v


def positive(name: str, value: Any, unit: str) -> float:
    """``value`` as a float > 0, or :func:`fail` naming ``name`` and ``unit``."""
    v = finite(name, value)
    if v <= 0.0:
        fail(name, value, f"it must be greater than 0 {unit}".rstrip())
    return v


def nonneg(name: str, value: Any, unit: str) -> float:
    """``value`` as a float >= 0 (a variance or density), or :func:`fail` naming ``name``."""
    v = finite(name, value)
    if v < 0.0:
        fail(name, value, f"a variance or density must be >= 0 {unit}".rstrip())
    return v


def vector(name: str, value: Any, n: int, positive: bool = False) -> tuple[float, ...]:
    """``value`` as a tuple of ``n`` finite floats (all > 0 with ``positive``), or :func:`fail`
    naming the entry; ``n = 5`` names the states in the message."""
    try:
        seq = tuple(value)
    except TypeError:
        fail(name, value, f"it must be a sequence of {n} numbers")
    if len(seq) != n:
        fail(name, value, f"it must have exactly {n} entries ({', '.join(STATE_NAMES[:n])})"
              if n == 5 else f"it must have exactly {n} entries")
    out = tuple(finite(f"{name}[{i}]", x) for i, x in enumerate(seq))
    if positive:
        for i, x in enumerate(out):
            if x <= 0.0:
                fail(f"{name}[{i}]", x, "a prior variance must be greater than 0")
    return out
