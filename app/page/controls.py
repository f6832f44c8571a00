"""The sidebar: every control of the lab, generated from :data:`inscore.fields.FIELDS`.

:class:`Sidebar` is one ``pn.custom.JSComponent`` (its browser side is ``controls.js``) that
renders native, labelled HTML inputs -- ``<input type=range>`` for numbers (log or linear, as
the field's ``scale`` says), radio groups, a ``<select>``, a checkbox, a number box -- with the
value and unit beside each label and the field's side text and help as the input's
description. One model instead of a Bokeh widget and label models per control (some fifty
per page) makes a new page cheaper to build (``benchmarks/dashboard_build.py`` prints the
figures). The browser debounces (a slider sends on release, or after 150 ms still while
dragging).

The component's parameters hold whatever the browser sends (typed only as loosely as the
Bokeh wire needs): the dashboard validates every value with :func:`coerce`, which names the
control and its range in one sentence, and sets a refused value back.

Order (top-down, as the lab is taught): IMU (sensor grade, q1..q4, T1, T2) and h; the filter
(mode, tuning, Q/R/P0 scale); the run (duration, seed, discretization); aiding (aiding grade,
interval, r1, r2, outage); the motion profile. The grade selects are :mod:`app.page.grades`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import panel as pn
import param

from inscore import snap_aid_interval, step_count
from inscore.fields import FIELDS, GROUPS, MODE_CHOICES, PROFILE_USES, Field, check_value

__all__ = ["DASHBOARD_MODES", "GROUP_TITLES", "WIDGET_NAMES", "Sidebar", "choices", "coerce", "control_spec",
           "control_state", "from_field", "side_labels", "wire_values"]

#: The dashboard's modes: the three filters, and "compare" (all three on the same data).
DASHBOARD_MODES = (*MODE_CHOICES, "compare")

#: Section titles of the sidebar, in the order of :data:`inscore.fields.GROUPS`.
GROUP_TITLES = {"imu": "IMU noise and biases", "filter": "Filter", "run": "Run", "aiding": "Aiding",
                "profile": "Motion profile"}

#: The controls' visible titles (the fields' labels) and the sidebar's buttons: stable names.
WIDGET_NAMES = tuple(f.label for f in FIELDS.values()) + ("Lab values", "Download CSV", "Download NPZ")


def choices(name: str) -> tuple:
    """The values a choice field allows in the dashboard (``mode`` adds "compare")."""
    return DASHBOARD_MODES if name == "mode" else FIELDS[name].choices


def from_field(f: Field) -> param.Parameter:
    """The ``param`` parameter of a dashboard field: its bounds are the control's range."""
    doc = f"{f.help} ({f.unit})" if f.unit else f.help
    if f.kind == "float":
        return param.Number(f.default, bounds=f.bounds, doc=doc, label=f.label)
    if f.kind == "int":
        return param.Integer(f.default, bounds=f.bounds, doc=doc, label=f.label)
    if f.kind == "bool":
        return param.Boolean(f.default, doc=doc, label=f.label)
    if f.kind == "range":
        return param.Range(tuple(f.default), bounds=f.bounds, doc=doc, label=f.label)
    return param.Selector(default=f.default, objects=list(choices(f.name)), doc=doc, label=f.label)


def _wire(f: Field) -> param.Parameter:
    """The component's parameter for ``f``: numbers are numbers on the wire (Bokeh refuses a
    string); everything else is accepted as sent and checked by :func:`coerce`."""
    if f.kind in ("float", "int"):
        return param.Number(f.default, allow_None=True)
    return param.Parameter(list(f.default) if f.kind == "range" else f.default)


def wire_values(values: dict[str, Any]) -> dict[str, Any]:
    """The controls' values for field ``values``: a range as a list, as JSON has it."""
    return {n: list(v) if isinstance(v, tuple) else v for n, v in values.items() if n in FIELDS}


def _control(f: Field) -> dict:
    lo, hi = f.bounds if f.bounds is not None else (None, None)
    if f.kind == "float" and f.scale == "log":
        step = 0.01  # in log10
    elif f.kind in ("float", "range"):
        step = f.step if f.step is not None else (hi - lo) / 200
    else:
        step = 1
    return {"name": f.name, "kind": f.kind, "label": f.label, "unit": f.unit, "lo": lo, "hi": hi,
            "scale": f.scale, "slider_step": step, "help": f.help, "choices": list(choices(f.name))}


def control_spec(names: list[str] | tuple[str, ...] | None = None) -> list[dict]:
    """The sidebar's sections and controls, from the parameter table (sent once per page);
    ``names``: those fields only, in that order, as one section (a lab step's controls)."""
    if names is not None:
        return [{"name": "step", "title": "", "fields": [_control(FIELDS[n]) for n in names],
                 "open_narrow": True}]
    return [{"name": g, "title": GROUP_TITLES[g], "open_narrow": g == "imu",
             "fields": [_control(f) for f in FIELDS.values() if f.group == g]} for g in GROUPS]


_CSS = """
:host { display: block; font-size: 13px; color: #1a1a1a; }
.ic { margin: 0; padding: 0 6px 6px 6px; }
.ic-reset { width: 100%; min-height: 32px; margin: 6px 0; font: inherit; font-weight: 600; color: #fff;
  background: #0b5cad; border: 1px solid #0b5cad; border-radius: 4px; cursor: pointer; }
.ic-all > summary { font-weight: 700; min-height: 36px; display: flex; align-items: center; padding: 2px 8px;
  cursor: pointer; border-bottom: 1px solid #ccc; }
@media (min-width: 901px) { .ic-all > summary { display: none; } }
.ic-group { border-top: 1px solid #ccc; padding: 2px 0 4px 0; }
.ic-compact .ic-group { border-top: 0; }
.ic-group > summary { font-weight: 600; padding: 4px 0; cursor: pointer; }
.ic-row { padding: 3px 2px 4px 2px; }
.ic-head { display: flex; justify-content: space-between; align-items: baseline; gap: 8px; }
.ic-head label, legend { color: #1a1a1a; }
.ic-value { font-variant-numeric: tabular-nums; color: #1a1a1a; }
input[type=range] { width: 100%; min-height: 24px; margin: 2px 0; accent-color: #0b5cad; }
input[type=number], select { font: inherit; min-height: 28px; max-width: 60%; }
input:focus-visible, select:focus-visible, button:focus-visible, summary:focus-visible {
  outline: 2px solid #b35900; outline-offset: 1px; }
fieldset { border: 0; margin: 0; padding: 0; min-width: 0; }
legend { padding: 0; }
.ic-pair legend { margin-bottom: 2px; }
.ic-radio { display: flex; flex-wrap: wrap; gap: 2px 12px; align-items: center; }
.ic-radio legend { flex-basis: 100%; }
.ic-opt { display: inline-flex; align-items: center; min-height: 28px; cursor: pointer; }
.ic-check { display: flex; align-items: center; gap: 6px; min-height: 28px; }
.ic-side { font-size: 11.5px; color: #4a4a4a; min-height: 1.3em; }
.ic-sheet { font-size: 12px; color: #1a1a1a; font-variant-numeric: tabular-nums; }
.ic-sheet:empty { display: none; }
.ic-sr { position: absolute; width: 1px; height: 1px; overflow: hidden; clip: rect(0 0 0 0);
  white-space: nowrap; }
input:disabled, select:disabled { opacity: 0.55; }
"""


def _sidebar_params() -> dict[str, Any]:
    params: dict[str, Any] = {f.name: _wire(f) for f in FIELDS.values()}
    params.update(
        spec=param.List(default=[], doc="Sections and controls (control_spec()), sent once."),
        compact=param.Boolean(default=False, constant=True, doc=(
            "A lab step's few controls: no 'Lab values' button, no sections (control_spec(names)). "
            "Else the sidebar, one closed section on a narrow screen until opened.")),
        state=param.Dict(default={}, doc=(
            "What follows the values, sent as one property (one patch, one redraw in the page): "
            "side (each control's side text), datasheet (q1..q4 in datasheet units), "
            "disabled_fields, hidden_fields (profile parameters not "
            "used) and limits (ranges narrower than the bounds: step time, outage window).")),
    )
    return params


_Base = type(pn.custom.JSComponent)("_SidebarBase", (pn.custom.JSComponent,), {
    **_sidebar_params(), "__module__": __name__, "_esm": Path(__file__).with_name("controls.js"),
    "_stylesheets": [_CSS]})


class Sidebar(_Base):
    """The sidebar's controls as one component; ``on_reset`` is called for "Lab values".

    Test hook: :meth:`send` sets a control as the browser does.
    """

    def __init__(self, on_reset=None, **params):
        params.setdefault("spec", control_spec())
        params.setdefault("sizing_mode", "stretch_width")
        super().__init__(**params)
        self._on_reset = on_reset

    def _handle_msg(self, data: Any) -> None:
        """A message from the browser: ``{"action": "reset"}`` (the "Lab values" button)."""
        if isinstance(data, dict) and data.get("action") == "reset" and self._on_reset is not None:
            self._on_reset()

    def show_values(self, values: dict[str, Any]) -> None:
        """Put ``values`` (field name -> the session's value) on the controls, as the wire holds
        them (a range as a list)."""
        self.param.update(wire_values(values))

    def send(self, name: str, value: Any) -> None:
        """Set control ``name`` to ``value`` as a change from the browser would (test hook)."""
        self.param.update({name: value})

    def press_reset(self) -> None:
        """Press "Lab values" as the browser does (test hook)."""
        self._handle_msg({"action": "reset"})


# ---------------------------------------------------------------------------- validation
def coerce(name: str, value: Any) -> Any:
    """``value`` for dashboard field ``name`` checked against its bounds or choices.

    Returns the value in the parameter's type; raises :class:`inscore.InscoreValueError` with one
    sentence naming the control (its label), the value and the allowed range otherwise. It is
    :func:`inscore.fields.check_value` taking the texts a browser or a link sends, with the
    dashboard's choices (:func:`choices`).
    """
    f = FIELDS[name]
    return check_value(name, value, choices(name) if f.kind == "str" else None, text=True, title=f.label)


# ---------------------------------------------------------------------------- side texts
def _every(k: int) -> str:
    if k == 1:
        return "every"
    suffix = "th" if 10 <= k % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(k % 10, "th")
    return f"every {k}{suffix}"


def side_labels(v: dict[str, Any], max_steps: int) -> dict[str, str]:
    """The small text under each numeric control: what its value means (a rate, a sigma)."""
    h = float(v["h"])
    aid = snap_aid_interval(h, float(v["aid_interval"]))
    sq = math.sqrt
    mistuned = v["tuning"] == "mistuned"
    f = float(v["frequency"])
    return {
        "h": f"{1 / h:.4g} IMU samples per second",
        "duration": f"{step_count(v['duration'], h):,} steps (limit {max_steps:,})",
        "aid_interval": f"{aid:.3g} s: aiding at {_every(round(aid / h))} IMU sample",
        "T1": "Euler needs h < 2 T1",
        "T2": "Euler needs h < 2 T2",
        "q1": f"accelerometer noise sigma sqrt(q1/h) = {sq(v['q1'] / h):.3g} m/s^2",
        "q2": f"bias b1 sigma sqrt(q2 T1/2) = {sq(v['q2'] * v['T1'] / 2):.3g} m/s^2",
        "q3": f"gyro noise sigma sqrt(q3/h) = {sq(v['q3'] / h):.3g} rad/s",
        "q4": f"bias b2 sigma sqrt(q4 T2/2) = {sq(v['q4'] * v['T2'] / 2):.3g} rad/s",
        "r1": f"position aiding sigma sqrt(r1/h_aid) = {sq(v['r1'] / aid):.3g} m",
        "r2": f"angle aiding sigma sqrt(r2/h_aid) = {sq(v['r2'] / aid):.3g} rad",
        "q_scale": f"filter Q = {v['q_scale']:.3g} x true Q" if mistuned else "matched: filter Q = true Q",
        "r_scale": f"filter R = {v['r_scale']:.3g} x true R" if mistuned else "matched: filter R = true R",
        "p0_scale": f"filter P0 = {v['p0_scale']:.3g} x true P0",
        "frequency": (f"period {1 / f:.3g} s, 2 pi f = {2 * math.pi * f:.3g} rad/s" if f > 0
                      else "f = 0: a constant a = 0, omega = rate amplitude"),
    }


def control_state(v: dict[str, Any]) -> dict[str, Any]:
    """Which controls are disabled or hidden, and the ranges that follow the run's length
    (with the side texts, the sidebar's ``state``)."""
    off = [] if v["tuning"] == "mistuned" else ["q_scale", "r_scale"]
    if not v["outage"]:
        off.append("outage_window")
    hidden = [n for n, profiles in PROFILE_USES.items() if v["profile"] not in profiles]
    d = float(v["duration"])
    limits = {"step_time": [0.0, max(d, float(v["step_time"]))], "outage_window": [0.0, d]}
    return {"disabled_fields": off, "hidden_fields": hidden, "limits": limits}
