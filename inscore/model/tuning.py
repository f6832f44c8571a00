"""What the filter believes about the noise and the initial state (:class:`Tuning`)."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from .scenario import Scenario
from .values import nonneg, positive, vector

__all__ = ["Tuning"]


@dataclass(frozen=True)
class Tuning:
    """What the filter believes about the noise and the initial state.

    By default it is *matched*: the filter uses the scenario's own ``q1..q4``,
    ``r1, r2``, ``x0`` and ``P0``. To show mistuning, give the filter its own
    values (``Q``, ``R``, ``P0``, ``x0``: diagonals, in the scenario's units) and/or
    scale factors, applied on top: ``Q_filter = q_scale * Q``, and likewise ``r_scale``
    and ``p0_scale``.
    """

    q_scale: float = 1.0
    """Factor on the filter's process densities q1..q4, > 0."""
    r_scale: float = 1.0
    """Factor on the filter's measurement densities r1, r2, > 0."""
    p0_scale: float = 1.0
    """Factor on the filter's initial covariance P0, > 0."""
    Q: tuple[float, float, float, float] | None = None
    """The filter's own (q1, q2, q3, q4); ``None``: the scenario's."""
    R: tuple[float, float] | None = None
    """The filter's own (r1, r2); ``None``: the scenario's."""
    P0: tuple[float, float, float, float, float] | None = None
    """The filter's own initial variances; ``None``: the scenario's ``P0_diag()``."""
    x0: tuple[float, float, float, float, float] | None = None
    """The filter's own prior mean; ``None``: the scenario's ``x0``."""

    def __post_init__(self) -> None:
        for name in ("q_scale", "r_scale", "p0_scale"):
            object.__setattr__(self, name, positive(name, getattr(self, name), ""))
        if self.Q is not None:
            q = vector("Q", self.Q, 4)
            for i, v in enumerate(q):
                nonneg(f"Q[{i}]", v, "")
            object.__setattr__(self, "Q", q)
        if self.R is not None:
            r = vector("R", self.R, 2, positive=True)
            object.__setattr__(self, "R", r)
        if self.P0 is not None:
            object.__setattr__(self, "P0", vector("P0", self.P0, 5, positive=True))
        if self.x0 is not None:
            object.__setattr__(self, "x0", vector("x0", self.x0, 5))

    @classmethod
    def matched(cls) -> Tuning:
        """The filter that knows the truth's statistics (the default)."""
        return cls()

    @property
    def is_matched(self) -> bool:
        """True when the filter uses exactly the scenario's statistics."""
        return self == Tuning()

    def resolve(self, scenario: Scenario) -> dict[str, np.ndarray]:
        """The filter's continuous ``q (4,)``, ``r (2,)`` and its ``x0 (5,)``, ``P0 (5,)``."""
        q = np.array(self.Q if self.Q is not None else
                     (scenario.q1, scenario.q2, scenario.q3, scenario.q4)) * self.q_scale
        r = np.array(self.R if self.R is not None else (scenario.r1, scenario.r2)) * self.r_scale
        p0 = np.array(self.P0 if self.P0 is not None else scenario.P0_diag()) * self.p0_scale
        x0 = np.array(self.x0 if self.x0 is not None else scenario.x0, dtype=float)
        return {"q": q, "r": r, "P0": p0, "x0": x0}

    def to_dict(self) -> dict[str, Any]:
        """The fields as plain JSON-able values."""
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in fields(self)}
