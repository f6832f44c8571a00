"""The sensor and aiding grade selects of the sidebar: a grade name <-> the controls' values.

``sensor`` (q1..q4, T1, T2) and ``aiding`` (aid_interval, r1, r2) are fields of the parameter
table (:data:`inscore.fields.FIELDS`) whose value is a grade name of :mod:`inscore.sensors` or
``"custom"``. :func:`with_grades` is the one rule, applied to every change before it is set
(from the page, the URL, :meth:`app.page.dashboard.Dashboard.load`), so a grade and its values
arrive in one update and the engine runs once:

* a grade chosen in a change brings its values (:meth:`~inscore.sensors.SensorGrade.fields`,
  :meth:`~inscore.sensors.AidingGrade.fields` at the change's ``h``); a value given in the
  same change wins (a link's explicit ``q1`` over its ``sensor``);
* a change that moves one of a grade's values shows the grade those values are (within the
  6 digits a link keeps) and ``"custom"`` when they are none.

:func:`grade_texts` gives the selects' side texts and :func:`datasheet_texts` q1..q4 in the
datasheet units of :meth:`inscore.sensors.DatasheetFigures.side_texts`, computed on the server
with the run's values and sent with the other side texts (no extra round trip).
"""

from __future__ import annotations

import math
from typing import Any

from inscore.sensors import AIDING_GRADES, SENSOR_GRADES, datasheet_figures

__all__ = ["GRADE_FIELDS", "datasheet_texts", "grade_texts", "matching_grade", "with_grades"]

#: Each select and the fields its grades set.
GRADE_FIELDS = {"sensor": ("q1", "q2", "q3", "q4", "T1", "T2"), "aiding": ("aid_interval", "r1", "r2")}

_REL = 1e-5  # a link keeps 6 significant digits (app.page.urlstate)


def _values_of(select: str, name: str, h: float) -> dict[str, float]:
    if select == "sensor":
        return SENSOR_GRADES[name].fields()
    return AIDING_GRADES[name].fields(h=h)


def _is(select: str, name: str, values: dict[str, Any]) -> bool:
    own = _values_of(select, name, float(values["h"]))
    return all(math.isclose(float(values[k]), v, rel_tol=_REL) for k, v in own.items())


def matching_grade(select: str, values: dict[str, Any]) -> str:
    """The grade of ``select`` (``"sensor"`` or ``"aiding"``) whose values ``values`` holds:
    the one ``values[select]`` names if it still matches, else the first that does, else
    ``"custom"``."""
    names = list(SENSOR_GRADES if select == "sensor" else AIDING_GRADES)
    current = values.get(select)
    if current in names:
        names.remove(current)
        names.insert(0, current)
    return next((n for n in names if _is(select, n, values)), "custom")


def with_grades(current: dict[str, Any], changes: dict[str, Any]) -> dict[str, Any]:
    """``changes`` to the dashboard's ``current`` values with the grade rule applied (module
    docstring): a chosen grade's values added, and each select set to what the values are.

    Parameters
    ----------
    current : dict
        The values now (every field of :data:`~inscore.fields.FIELDS`).
    changes : dict
        Field name -> new value, already validated.

    Returns
    -------
    dict
        The changes to set in one update (``changes`` plus grade values and select names).
    """
    out = dict(changes)
    h = float(out.get("h", current["h"]))
    for select, names in GRADE_FIELDS.items():
        chosen = out.get(select)
        if chosen is not None and chosen != "custom":
            for k, v in _values_of(select, chosen, h).items():
                out.setdefault(k, v)
        if any(k in out for k in names):
            merged = {**current, **out}
            out[select] = matching_grade(select, merged)
    return out


def grade_texts(values: dict[str, Any]) -> dict[str, str]:
    """The selects' side texts: what the chosen grade is (its one-line label)."""
    out = {}
    for select, table in (("sensor", SENSOR_GRADES), ("aiding", AIDING_GRADES)):
        name = values[select]
        out[select] = table[name].label if name in table else "your own values, not a grade's"
    return out


def datasheet_texts(values: dict[str, Any]) -> dict[str, str]:
    """q1..q4 in datasheet units (VRW, ARW, bias sigma), as
    :meth:`inscore.sensors.DatasheetFigures.side_texts` gives them for ``values``."""
    v = values
    return datasheet_figures(v["q1"], v["q2"], v["q3"], v["q4"], v["T1"], v["T2"]).side_texts()
