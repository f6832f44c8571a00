"""Planning a sweep: every point validated and seeded before any work starts.

Point ``p`` draws its runs from ``SeedSequence([seed, *blake2b(p)])``, where ``p`` is the
point's resolved scenario, tuning and mode (the fields that differ from their defaults), so
a point has the same numbers whatever the grid around it, the completion order, the number
of workers or the machine, and a sweep with more runs extends one with fewer.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..discretize import build_model
from ..model.errors import InscoreValueError
from ..model.scenario import Scenario
from ..model.tuning import Tuning
from .fields import FIELDS, MAX_POINTS, METRIC_COLUMNS, RUN_COLUMNS, FieldInfo, lookup_field
from .grid import coerce_value

__all__ = ["SweepPlan", "SweepPoint", "canonical_text", "describe", "plan_sweep", "point_entropy",
           "point_key"]


def canonical_text(v: Any) -> str:
    """A value as the text of a point key: ``repr(float)`` for numbers (exact), ``str`` otherwise."""
    return repr(float(v)) if isinstance(v, (float, int, np.floating, np.integer)) else str(v)


def describe(params: Mapping[str, Any]) -> str:
    """``"q_scale=0.1, mode=direct"``: a point's parameters for messages."""
    return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in params.items())


def point_entropy(seed: int, scenario: Scenario, tuning: Tuning, mode: str) -> tuple[int, ...]:
    """The point's seed words: ``seed`` and a hash of its non-default fields."""
    d0s, d0t = Scenario().to_dict(), Tuning().to_dict()
    spec = {"scenario": {k: v for k, v in scenario.to_dict().items() if v != d0s.get(k)},
            "tuning": {k: v for k, v in tuning.to_dict().items() if v != d0t.get(k)},
            "mode": mode}
    digest = hashlib.blake2b(json.dumps(spec, sort_keys=True).encode(), digest_size=16).digest()
    return (int(seed),) + tuple(int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4))


@dataclass(frozen=True, eq=False)
class SweepPoint:
    """One point of a sweep, validated: what :func:`evaluate_point` needs to run it."""

    index: int
    """Position in the grid (grids vary last-fastest, in the order given)."""
    params: dict[str, float | str]
    """The point's values of the swept and the fixed fields (the output's first columns)."""
    scenario: Scenario
    tuning: Tuning
    mode: str
    runs: int
    seed: int
    settle: float
    entropy: tuple[int, ...]
    """Seed words of the point's :class:`numpy.random.SeedSequence`."""

    @property
    def key(self) -> tuple[str, ...]:
        """Identity of the point in an output file (parameters, runs, seed, settle)."""
        return point_key(self.params, self.runs, self.seed, self.settle)

    @property
    def run_steps(self) -> int:
        """Filter steps this point runs in total (runs x IMU samples)."""
        return self.runs * self.scenario.n_steps


def point_key(params: Mapping[str, Any], runs, seed, settle) -> tuple[str, ...]:
    """The identity of a point in an output file: its parameters, ``runs``, ``seed``, ``settle``."""
    return tuple(f"{k}={canonical_text(v)}" for k, v in params.items()) + (
        f"runs={int(runs)}", f"seed={int(seed)}", f"settle={canonical_text(settle)}")


@dataclass(frozen=True, eq=False)
class SweepPlan:
    """A validated sweep: its points and the output's columns."""

    grids: tuple[tuple[str, tuple[float | str, ...]], ...]
    fixed: dict[str, float | str]
    points: tuple[SweepPoint, ...]
    warnings: tuple[str, ...]
    """The engine's warnings (e.g. Euler variance inflation), each once."""

    @property
    def param_names(self) -> tuple[str, ...]:
        """The parameter columns: the swept fields, then the fixed ones."""
        return tuple(n for n, _ in self.grids) + tuple(self.fixed)

    @property
    def columns(self) -> tuple[str, ...]:
        """Every column of the output, in order."""
        return self.param_names + RUN_COLUMNS + METRIC_COLUMNS

    @property
    def run_steps(self) -> int:
        """Filter steps of the whole sweep (sum over points of runs x samples)."""
        return sum(p.run_steps for p in self.points)


def plan_sweep(grids: Sequence[tuple[str, Sequence]] | Mapping[str, Sequence],
               fixed: Mapping[str, Any] | None = None, runs: int = 50, seed: int = 0,
               mode: str | None = None, settle: float = 1.0, scenario: Scenario | None = None,
               tuning: Tuning | None = None) -> SweepPlan:
    """Validate a sweep and list its points, before any work starts.

    ``grids``: ``(field, values)`` pairs (e.g. from :func:`parse_grid`) or a mapping;
    ``fixed``: fields set for every point (``--set``); ``mode``: the filter (a shorthand
    for ``fixed["mode"]``, default "direct"); ``scenario``, ``tuning``: the base the
    fields are applied to (defaults: the lab's). Every point's Scenario and Tuning is
    built and its discrete model made, so a point the engine refuses raises
    :class:`~inscore.InscoreValueError` naming the point and the reason.
    """
    items: list[tuple[Any, Any]] = (list(grids.items()) if isinstance(grids, Mapping)
                                    else [tuple(g) for g in grids])
    if not items:
        raise InscoreValueError("a sweep needs at least one --grid NAME=START:STOP:COUNT[:log|lin] "
                                "or NAME=a,b,c.", "grid")
    clean_grids: list[tuple[str, tuple]] = []
    for name, values in items:
        info = lookup_field(name, f"--grid {name}")
        if any(name == n for n, _ in clean_grids):
            raise InscoreValueError(f"--grid {name}: the field is swept twice; give one --grid per field.",
                                    name)
        values = tuple(values)
        if not values:
            raise InscoreValueError(f"--grid {name}: the range is empty; give at least one value.", name)
        vals = tuple(coerce_value(info, v, f"--grid {name}") for v in values)
        if len(set(vals)) != len(vals):
            raise InscoreValueError(f"--grid {name}: a value repeats; give each value once.", name)
        clean_grids.append((name, vals))
    fixed = dict(fixed or {})
    if mode is not None:
        if "mode" in fixed and fixed["mode"] != mode:
            raise InscoreValueError(f"mode is given twice ({fixed['mode']!r} and {mode!r}).", "mode")
        fixed["mode"] = mode
    if "mode" not in fixed and all(n != "mode" for n, _ in clean_grids):
        fixed["mode"] = "direct"
    clean_fixed: dict[str, float | str] = {}
    for name, v in fixed.items():
        info = lookup_field(name, f"--set {name}")
        if any(name == n for n, _ in clean_grids):
            raise InscoreValueError(f"--set {name}: the field is also swept by --grid; give one or the "
                                    f"other.", name)
        clean_fixed[name] = coerce_value(info, v, f"--set {name}")
    try:
        runs_i = int(runs)
    except (TypeError, ValueError):
        runs_i = 0
    if runs_i < 1 or runs_i != runs:
        raise InscoreValueError(f"--runs = {runs!r} is not allowed: it must be a whole number >= 1.",
                                "runs")
    try:
        seed_i = int(seed)
    except (TypeError, ValueError):
        seed_i = -1
    if seed_i < 0 or seed_i != seed:
        raise InscoreValueError(f"--seed = {seed!r} is not allowed: it must be a whole number >= 0.",
                                "seed")
    settle_f = float(coerce_value(FieldInfo("settle", "run", float, "s"), settle, "--settle"))
    if settle_f < 0:
        raise InscoreValueError(f"--settle = {settle!r} is not allowed: it must be >= 0 s.", "settle")
    n_points = math.prod(len(v) for _, v in clean_grids)
    if n_points > MAX_POINTS:
        raise InscoreValueError(f"the grid has {n_points:,} points, over the limit of {MAX_POINTS:,}: "
                                f"use fewer values per --grid.", "grid")

    base_s = Scenario() if scenario is None else scenario
    base_t = Tuning() if tuning is None else tuning
    names = [n for n, _ in clean_grids]
    points: list[SweepPoint] = []
    seen: list[str] = []
    for index, combo in enumerate(itertools.product(*[v for _, v in clean_grids])):
        params = dict(zip(names, combo, strict=True))
        params.update(clean_fixed)
        skw = {k: v for k, v in params.items() if FIELDS[k].target == "scenario"}
        tkw = {k: v for k, v in params.items() if FIELDS[k].target == "tuning"}
        pmode = str(params["mode"])
        try:
            sc = base_s.replace(**skw) if skw else base_s
            tu = dataclasses.replace(base_t, **tkw) if tkw else base_t
            build_model(sc, tu)
            if settle_f >= sc.duration:
                raise InscoreValueError(
                    f"settle = {settle_f:g} s is not allowed: it must be below duration = "
                    f"{sc.duration:g} s, or no time is left to average.", "settle")
        except InscoreValueError as exc:
            raise InscoreValueError(
                f"the sweep point {index + 1} of {n_points} ({describe(params)}) is refused by the "
                f"engine: {exc} Nothing was run.", exc.param) from None
        for msg in sc.notes():
            if msg not in seen:
                seen.append(msg)
        points.append(SweepPoint(index=index, params=params, scenario=sc, tuning=tu, mode=pmode,
                                 runs=runs_i, seed=seed_i, settle=settle_f,
                                 entropy=point_entropy(seed_i, sc, tu, pmode)))
    return SweepPlan(grids=tuple(clean_grids), fixed=clean_fixed, points=tuple(points),
                     warnings=tuple(seen))
