"""What a run is made of: the scenario, the filter's tuning, the motion profiles, the checked
input values and the engine's one exception.

It owns the lab's physics as data (:class:`Scenario`, :class:`Tuning`, :data:`PROFILES`), the
checks every input value goes through, and the state names and units. It must not discretize,
simulate or filter (those are :mod:`inscore.discretize`, :mod:`inscore.simulate` and
:mod:`inscore.kalman`, which import it), and imports nothing of the engine outside itself.
"""

from .errors import InscoreValueError, InscoreWarning
from .profiles import PROFILES, profile_values
from .scenario import (
    DISCRETIZATIONS,
    MAX_STEPS,
    Scenario,
    bytes_per_step,
    euler_variance_inflation,
    snap_aid_interval,
    step_count,
)
from .tuning import Tuning
from .values import STATE_NAMES, STATE_UNITS, fail, finite, nonneg, positive, vector

__all__ = [
    "DISCRETIZATIONS",
    "MAX_STEPS",
    "PROFILES",
    "STATE_NAMES",
    "STATE_UNITS",
    "InscoreValueError",
    "InscoreWarning",
    "Scenario",
    "Tuning",
    "bytes_per_step",
    "euler_variance_inflation",
    "fail",
    "finite",
    "nonneg",
    "positive",
    "profile_values",
    "snap_aid_interval",
    "step_count",
    "vector",
]
