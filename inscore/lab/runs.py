"""A lab step's run without the dashboard: its field values, its scenario and tuning, and the run.

A step's ``scenario`` names only the fields it sets; :func:`step_values` gives every field, the
others at the lab's values (the defaults of :data:`inscore.fields.FIELDS`) -- what a step's
button sets the controls to. :func:`scenario_of` turns such values into the engine's
:class:`~inscore.Scenario` and :class:`~inscore.Tuning` as the dashboard does (the aiding
interval snapped to a whole multiple of ``h``, the outage window clipped to the run, the Q and
R scales only when the tuning is "mistuned"), and :func:`run_values` runs them: a
:class:`LabRun` is what :func:`inscore.lab.evaluate` and :func:`inscore.lab.check` take, as the
dashboard's own run is. The tests, ``inscore lab`` and the parser's check of a step's scenario
use it; the dashboard uses its own run (the same engine calls).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

from ..fields import FIELDS
from ..kalman.modes import MODES, run_filter
from ..kalman.smoother import smooth
from ..model.scenario import Scenario, snap_aid_interval
from ..model.tuning import Tuning
from ..sensors.grades import AIDING_GRADES, SENSOR_GRADES
from ..simulate import simulate

__all__ = ["LAB_MODES", "LabRun", "run_values", "scenario_of", "step_values"]

#: The modes a lab step may set: the three filters and "compare" (all three, the direct one shown).
LAB_MODES = (*MODES, "compare")

#: The Scenario fields the dashboard's values set (the others keep the Scenario's defaults).
_SCENARIO_FIELDS = tuple(f.name for f in FIELDS.values() if f.target == "scenario")


def _with_grade(values: dict[str, Any], layer: dict[str, Any]) -> dict[str, Any]:
    """``layer`` with the values of the sensor or aiding grade it chooses added (the values it
    gives itself win): the dashboard's rule (``app.page.grades.with_grades``)."""
    out = dict(layer)
    h = float(out.get("h", values["h"]))
    sensor, aiding = out.get("sensor"), out.get("aiding")
    if sensor in SENSOR_GRADES:
        for k, v in SENSOR_GRADES[sensor].fields().items():
            out.setdefault(k, v)
    if aiding in AIDING_GRADES:
        for k, v in AIDING_GRADES[aiding].fields(h=h).items():
            out.setdefault(k, v)
    return out


def step_values(scenario: dict[str, Any] | None = None,
                change: dict[str, Any] | None = None) -> dict[str, Any]:
    """Every field's value: the lab's defaults, then ``scenario``, then ``change`` (a prediction's).

    A ``sensor`` or ``aiding`` grade named in ``scenario`` or ``change`` brings its values
    (q1..q4, T1, T2; aid_interval, r1, r2 at that ``h``) unless the same table gives them, as a
    grade chosen in the dashboard does."""
    values = {name: (tuple(f.default) if f.kind == "range" else f.default) for name, f in FIELDS.items()}
    for layer in (scenario or {}, change or {}):
        values.update(_with_grade(values, layer))
    return values


def scenario_of(values: dict[str, Any]) -> tuple[Scenario, Tuning, str, int]:
    """``(scenario, tuning, mode, seed)`` of the field values ``values`` (missing fields at the
    lab's values), built as the dashboard builds its run: ``aid_interval`` snapped to a whole
    multiple of ``h``, the outage window (when ``outage`` is on) clipped to the run, ``q_scale``
    and ``r_scale`` used only when ``tuning`` is "mistuned", ``p0_scale`` always.

    Raises :class:`inscore.InscoreValueError` (the engine's sentence) for an invalid combination.
    """
    v = step_values(values)
    kw = {k: v[k] for k in _SCENARIO_FIELDS}
    kw["aid_interval"] = snap_aid_interval(float(v["h"]), float(v["aid_interval"]))
    outages: tuple = ()
    if v["outage"]:
        duration = float(v["duration"])
        s0, s1 = (min(float(x), duration) for x in v["outage_window"])
        if s1 > s0:
            outages = ((s0, s1),)
    kw["outages"] = outages
    sc = Scenario(**kw)
    mistuned = v["tuning"] == "mistuned"
    tuning = Tuning(q_scale=v["q_scale"] if mistuned else 1.0, r_scale=v["r_scale"] if mistuned else 1.0,
                    p0_scale=v["p0_scale"])
    return sc, tuning, str(v["mode"]), int(v["seed"])


@dataclass(eq=False)
class LabRun:
    """One run of a step: what :func:`inscore.lab.evaluate` reads (the dashboard's run has the
    same attributes). ``est`` is the direct filter's when ``mode`` is "compare"."""

    scenario: Scenario
    tuning: Tuning
    mode: str
    sim: Any
    est: Any
    values: dict = field(default_factory=dict)
    ests: dict = field(default_factory=dict, repr=False)

    def estimate(self, mode: str):
        """The :class:`inscore.Estimate` of ``mode`` on this run's data (run once, then kept)."""
        if mode not in self.ests:
            self.ests[mode] = self.est if mode == self.est.mode else run_filter(self.sim, mode, self.tuning)
        return self.ests[mode]

    @cached_property
    def smoothed(self):
        """The RTS smoother over :attr:`est` (:func:`inscore.smooth`), run on first read."""
        return smooth(self.est)


def run_values(values: dict[str, Any]) -> LabRun:
    """Simulate and filter the field values ``values`` (see :func:`scenario_of`)."""
    sc, tuning, mode, seed = scenario_of(values)
    sim = simulate(sc, seed=seed)
    est = run_filter(sim, "direct" if mode == "compare" else mode, tuning)
    return LabRun(scenario=sc, tuning=tuning, mode=mode, sim=sim, est=est, values=step_values(values))
