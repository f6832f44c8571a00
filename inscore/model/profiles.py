r"""True acceleration and angular-rate profiles (the lab's Task 1 and a few more).

Every profile is a function ``f(t, scenario) -> (a, omega)`` of the sample times
``t`` (s), returning the true specific acceleration ``a`` (m/s^2) and the true
angular rate ``omega`` (rad/s), both shaped like ``t``.

============  ==================================================================
``"lab"``      The report's: :math:`a = 0.5 \sin t` (set to 0 after t = 50 s),
               :math:`\omega = 0.2 \cos t`.
``"sine"``     :math:`a = A \sin(2\pi f t)`, :math:`\omega = A_\omega \cos(2\pi f t)`
               with ``amplitude`` A, ``rate_amplitude`` A_omega, ``frequency`` f.
``"step"``     :math:`a = A`, :math:`\omega = A_\omega` from t = ``step_time`` on, 0 before.
``"still"``    :math:`a = \omega = 0` (a vehicle at rest: only the sensor errors move).
============  ==================================================================
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["PROFILES", "profile_values"]


def _lab(t, s):
    a = np.where(t <= 50.0, 0.5 * np.sin(t), 0.0)
    return a, 0.2 * np.cos(t)


def _sine(t, s):
    wt = 2.0 * np.pi * s.frequency * t
    return s.amplitude * np.sin(wt), s.rate_amplitude * np.cos(wt)


def _step(t, s):
    on = (t >= s.step_time).astype(float)
    return s.amplitude * on, s.rate_amplitude * on


def _still(t, s):
    z = np.zeros_like(t)
    return z, z.copy()


#: name -> ``f(t, scenario) -> (a, omega)``; the keys are the allowed ``Scenario.profile`` values.
PROFILES: dict[str, Callable] = {"lab": _lab, "sine": _sine, "step": _step, "still": _still}


def profile_values(t: np.ndarray, scenario) -> tuple[np.ndarray, np.ndarray]:
    """True ``(a, omega)`` of ``scenario.profile`` at the times ``t`` (s)."""
    return PROFILES[scenario.profile](np.asarray(t, dtype=float), scenario)
