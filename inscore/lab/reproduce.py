"""The "reproduce in Python" snippet: ``inscore`` calls that recreate a run's numbers.

:func:`reproduce_snippet` writes a short script -- ``inscore.Scenario(...)`` with only the
fields that differ from the defaults, ``inscore.Tuning(...)`` likewise, ``inscore.simulate``,
``inscore.run_filter`` (or all three modes for "compare") and ``inscore.summarize`` -- that a
student pastes into Python or a notebook. Every number is written with :func:`repr`, which
round-trips a float exactly, so the script's ``est.x_hat`` is the run's to the last bit
(``tests/test_lab.py`` executes it and compares).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from ..kalman.modes import MODES
from ..model.errors import InscoreValueError
from ..model.scenario import Scenario
from ..model.tuning import Tuning

__all__ = ["reproduce_snippet"]


def _literal(v: Any) -> str:
    """A Python literal of a field value that evaluates to the same value (floats exactly)."""
    if isinstance(v, float):
        if math.isinf(v) or math.isnan(v):  # pragma: no cover (the dataclasses refuse them)
            return f"float({str(v)!r})"
        return repr(v)
    if isinstance(v, tuple):
        inner = ", ".join(_literal(x) for x in v)
        return f"({inner},)" if len(v) == 1 else f"({inner})"
    return repr(v)


def _changed(obj: Any, default: Any) -> list[tuple[str, Any]]:
    return [(f.name, getattr(obj, f.name)) for f in dataclasses.fields(obj)
            if not f.name.startswith("_") and getattr(obj, f.name) != getattr(default, f.name)]


def _call(name: str, pairs: list[tuple[str, Any]], indent: str = "    ") -> str:
    if not pairs:
        return f"inscore.{name}()"
    one = f"inscore.{name}(" + ", ".join(f"{k}={_literal(v)}" for k, v in pairs) + ")"
    if len(one) <= 88:
        return one
    return f"inscore.{name}(\n" + "".join(f"{indent}{k}={_literal(v)},\n" for k, v in pairs) + ")"


def reproduce_snippet(scenario: Scenario, tuning: Tuning | None = None, mode: str = "direct",
                      seed: int = 0, smooth: bool = False) -> str:
    """Python code of ``inscore`` calls that recreates a run's numbers.

    Parameters
    ----------
    scenario : Scenario
        The run's scenario (the dashboard's run has it as ``run.scenario``).
    tuning : Tuning, optional
        The filter's tuning (default matched).
    mode : str
        A filter mode, or "compare" (all three filters on the same data; ``est`` is the direct one).
    seed : int
        The run's seed.
    smooth : bool
        Also run the RTS smoother (the dashboard's smoother overlay): ``smoothed`` and its RMSE.

    Returns
    -------
    str
        A script that defines ``scenario``, ``tuning``, ``sim`` and ``est`` (and ``ests`` for
        "compare", ``smoothed`` with ``smooth``) and prints the summary.
    """
    if not isinstance(scenario, Scenario):
        raise InscoreValueError(f"scenario = {scenario!r} is not allowed: give an inscore.Scenario.",
                                "scenario")
    tuning = Tuning() if tuning is None else tuning
    if mode not in (*MODES, "compare"):
        raise InscoreValueError(f"mode = {mode!r} is not allowed: choose one of "
                                f"{', '.join(map(repr, (*MODES, 'compare')))}.", "mode")
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise InscoreValueError(f"seed = {seed!r} is not allowed: give a whole number.", "seed")
    lines = [
        "# Recreates this run's numbers with the inscore engine (pip install the project, then run",
        "# this in Python or a notebook). Fields left out are the lab's defaults.",
        "import inscore",
        "",
        f"scenario = {_call('Scenario', _changed(scenario, Scenario()))}",
        f"tuning = {_call('Tuning', _changed(tuning, Tuning()))}",
        f"sim = inscore.simulate(scenario, seed={seed!r})",
    ]
    if mode == "compare":
        lines += [
            "ests = {mode: inscore.run_filter(sim, mode=mode, tuning=tuning) for mode in inscore.MODES}",
            'est = ests["direct"]',
            "print(inscore.summarize(est, sim))",
            "for mode in inscore.MODES[1:]:",
            '    print(mode, "largest |direct - indirect|:", abs(est.x_hat - ests[mode].x_hat).max())',
        ]
    else:
        lines += [
            f"est = inscore.run_filter(sim, mode={mode!r}, tuning=tuning)",
            "print(inscore.summarize(est, sim))",
        ]
    if smooth:
        lines += [
            "smoothed = inscore.smooth(est)",
            'print("smoothed RMSE:", inscore.rmse(sim.x_true, smoothed.x_s))',
        ]
    return "\n".join(lines) + "\n"
