"""Small native, labelled inputs for the tabs' own controls (a cursor, a number of runs, a
sweep's bounds): one ``<label for>`` and one ``<input type=range|number>`` each.

Panel's sliders draw a handle without an accessible name and its number inputs add spinner
buttons without text (axe-core: ``aria-input-field-name``, ``button-name``). The browser's
own inputs are named by their label, work from the keyboard (Tab, arrows, Page Up/Down) and
by touch. A range input sends on release (``change``), a number box on Enter or leaving it.
"""

from __future__ import annotations

import param
from panel.custom import JSComponent

__all__ = ["CheckBox", "NumberBox", "RangeInput", "bind"]

_ESM = """
let serial = 0;
export function render({ model, el }) {
  const id = `inp-${++serial}-${Math.random().toString(36).slice(2, 8)}`;
  const box = document.createElement("div");
  box.className = "ni";
  const label = document.createElement("label");
  label.setAttribute("for", id);
  const input = document.createElement("input");
  input.id = id;
  input.type = model.kind;
  const out = document.createElement("output");
  out.setAttribute("for", id);
  function sync() {
    label.textContent = model.label;
    input.min = model.start; input.max = model.end;
    input.step = model.step === null || model.step === undefined ? "any" : model.step;
    if (model.kind === "checkbox") input.checked = !!model.value; else input.value = model.value;
    out.textContent = model.kind === "range" ? String(model.value) : "";
    input.disabled = model.disabled;
  }
  input.addEventListener("input", () => { if (model.kind === "range") out.textContent = input.value; });
  input.addEventListener("change", () => {
    if (model.kind === "checkbox") { model.value = input.checked ? 1 : 0; return; }
    const v = Number(input.value);
    if (input.value !== "" && isFinite(v)) model.value = v; else input.value = model.value;
  });
  for (const p of ["value", "start", "end", "step", "label", "disabled"]) model.on(p, sync);
  sync();
  if (model.kind === "checkbox") box.append(input, label); else box.append(label, input, out);
  return box;
}
"""

_CSS = """
.ni { display: flex; flex-wrap: wrap; align-items: center; gap: 4px 10px; font-size: 14px; color: #222; }
.ni label { flex: 1 1 100%; }
.ni input[type=range] { flex: 1 1 160px; min-width: 120px; }
.ni input[type=number] { width: 9em; font-size: 14px; padding: 3px 4px; }
.ni output { min-width: 3em; text-align: right; }
.ni input[type=checkbox] + label { flex: 1 1 auto; }
"""


class _Native(JSComponent):
    value = param.Number(0)
    start = param.Number(0)
    end = param.Number(1)
    step = param.Number(1)
    label = param.String("")
    kind = param.String("range")
    disabled = param.Boolean(False)

    _esm = _ESM
    _stylesheets = [_CSS]


class RangeInput(_Native):
    """A labelled native ``<input type=range>`` (``value`` changes on release)."""

    kind = param.String("range", constant=True)


class NumberBox(_Native):
    """A labelled native ``<input type=number>`` (no custom spinner buttons)."""

    kind = param.String("number", constant=True)
    step = param.Number(None, allow_None=True)


class CheckBox(_Native):
    """A native ``<input type=checkbox>`` with its ``<label for>`` (``value`` 0 or 1)."""

    kind = param.String("checkbox", constant=True)


def bind(obj: param.Parameterized, name: str, widget: _Native) -> _Native:
    """Keep ``widget.value`` and the parameter ``obj.name`` equal, both ways; the widget takes
    the parameter's label, bounds and value."""
    p = obj.param[name]
    if getattr(p, "bounds", None) is not None:
        lo, hi = p.bounds
        widget.param.update(**{k: v for k, v in (("start", lo), ("end", hi)) if v is not None})
    widget.param.update(label=widget.label or p.label or name, value=float(getattr(obj, name)))

    def to_obj(event):
        if getattr(obj, name) != event.new:
            try:
                setattr(obj, name, type(getattr(obj, name))(event.new))
            except (ValueError, TypeError):  # out of bounds: the widget shows the old value
                widget.value = getattr(obj, name)

    def to_widget(event):
        if widget.value != event.new:
            widget.value = float(event.new)

    widget.param.watch(to_obj, "value")
    obj.param.watch(to_widget, name)
    return widget
