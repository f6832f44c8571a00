// The dashboard's sidebar: every control of the lab as a native, labelled HTML input.
//
// One component instead of ~70 Bokeh widget and label models. Values travel as the
// parameters' own numbers (a log slider moves on log10 but sends the value itself).
// A range input sends on release ("change": mouse up, touch end, each key press) or
// after 150 ms without movement while dragging; the server validates every value and
// sets a refused one back.
const IDLE_MS = 150;

function fmt(v) {
  if (typeof v !== "number" || !isFinite(v)) return String(v);
  const a = Math.abs(v);
  if (a !== 0 && (a < 1e-3 || a >= 1e5)) return v.toExponential(2).replace("e+", "e");
  return String(Number(v.toPrecision(3)));
}

function el(tag, attrs, text) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  return e;
}

export function render({ model }) {
  // compact: a lab step's few controls (no "Lab values", no sections); else the sidebar, which
  // on a narrow screen is one closed section ("All controls") until opened: the page's
  // figures come first on a phone, the controls open on demand.
  const compact = !!model.compact;
  const form = el("form", { class: compact ? "ic ic-compact" : "ic",
    "aria-label": compact ? "This step's controls" : "Parameters of the lab" });
  form.addEventListener("submit", (e) => e.preventDefault());
  const wide = window.matchMedia("(min-width: 901px)");
  const narrow = !wide.matches;
  let root = form;
  if (!compact) {
    const drawer = el("details", { class: "ic-all" });
    drawer.append(el("summary", { class: "ic-all-summary" }, "All controls"));
    drawer.open = !narrow;
    const keepOpen = () => { if (wide.matches) drawer.open = true; };
    if (wide.addEventListener) wide.addEventListener("change", keepOpen);
    drawer.append(form);
    root = drawer;
    const reset = el("button", { type: "button", class: "ic-reset" }, "Lab values");
    reset.addEventListener("click", () => model.send_msg({ action: "reset" }));
    form.append(reset);
  }
  const rows = {};

  function send(name, value) {
    const r = rows[name];
    if (r.sent !== undefined && JSON.stringify(r.sent) === JSON.stringify(value)) return;
    r.sent = value;
    model[name] = value;
  }

  function slider(f, box, id, label, initial, onValue) {
    // a range input; log fields move on log10 of the value
    const log = f.scale === "log";
    const input = el("input", { type: "range", id, step: String(f.slider_step) });
    const toPos = (v) => (log ? Math.log10(v) : v);
    const toVal = (p) => (log ? Number(Math.pow(10, p).toPrecision(4)) : Number(p));
    const out = el("output", { for: id, class: "ic-value" });
    const setRange = (lo, hi) => {
      input.min = String(toPos(lo));
      input.max = String(toPos(hi));
    };
    const show = (v) => {
      out.textContent = fmt(v);
      input.setAttribute("aria-valuetext", `${fmt(v)}${f.unit ? " " + f.unit : ""}`);
    };
    setRange(f.lo, f.hi);
    let timer = null;
    let dragging = false;
    input.addEventListener("pointerdown", () => { dragging = true; });
    input.addEventListener("input", () => {
      const v = toVal(input.value);
      show(v);
      clearTimeout(timer);
      timer = setTimeout(() => onValue(v), IDLE_MS);
    });
    input.addEventListener("change", () => {
      dragging = false;
      clearTimeout(timer);
      onValue(toVal(input.value));
    });
    const head = el("div", { class: "ic-head" });
    head.append(el("label", { for: id }, label), out);
    box.append(head, input);
    const set = (v) => {
      if (dragging) return;
      if (typeof v === "number" && isFinite(v) && (!log || v > 0)) input.value = String(toPos(v));
      show(v);
    };
    set(initial);
    return { input, set, setRange, inputs: [input] };
  }

  function control(f, box) {
    const id = `ic-${f.name}`;
    const r = { f, box, inputs: [] };
    if (f.kind === "float" && f.lo !== null) {
      const s = slider(f, box, id, f.label, model[f.name], (v) => send(f.name, v));
      Object.assign(r, s);
    } else if (f.kind === "range") {
      const fs = el("fieldset", { class: "ic-pair" });
      fs.append(el("legend", {}, f.label));
      box.append(fs);
      const v0 = model[f.name] || [f.lo, f.hi];
      const pair = [Number(v0[0]), Number(v0[1])];
      const parts = ["start", "end"].map((which, i) => slider(f, fs, `${id}-${which}`,
        `${which} (${f.unit})`, pair[i], (v) => {
          const cur = (r.sent || model[f.name] || pair).map(Number);
          cur[i] = v;
          send(f.name, cur);
        }));
      r.inputs = parts.flatMap((p) => p.inputs);
      r.set = (v) => { if (v) { parts[0].set(Number(v[0])); parts[1].set(Number(v[1])); } };
      r.setRange = (lo, hi) => parts.forEach((p) => p.setRange(lo, hi));
    } else if (f.kind === "int") {
      const head = el("div", { class: "ic-head" });
      const input = el("input", { type: "number", id, min: String(f.lo), max: String(f.hi), step: "1",
        inputmode: "numeric" });
      head.append(el("label", { for: id }, f.label), input);
      box.append(head);
      input.addEventListener("change", () => send(f.name, input.value === "" ? NaN : Number(input.value)));
      r.inputs = [input];
      r.set = (v) => { input.value = String(v); };
    } else if (f.kind === "bool") {
      const head = el("div", { class: "ic-check" });
      const input = el("input", { type: "checkbox", id });
      head.append(input, el("label", { for: id }, f.label));
      box.append(head);
      input.addEventListener("change", () => send(f.name, input.checked));
      r.inputs = [input];
      r.set = (v) => { input.checked = !!v; };
    } else if (f.choices.length <= 3) {
      const fs = el("fieldset", { class: "ic-radio" });
      fs.append(el("legend", {}, f.label));
      const inputs = f.choices.map((c) => {
        const rid = `${id}-${c}`;
        const input = el("input", { type: "radio", id: rid, name: id, value: c });
        input.addEventListener("change", () => { if (input.checked) send(f.name, c); });
        const lab = el("label", { for: rid, class: "ic-opt" });
        lab.append(input, document.createTextNode(" " + c));
        fs.append(lab);
        return input;
      });
      box.append(fs);
      r.inputs = inputs;
      r.set = (v) => inputs.forEach((i) => { i.checked = i.value === v; });
    } else {
      const head = el("div", { class: "ic-head" });
      const select = el("select", { id });
      for (const c of f.choices) select.append(el("option", { value: c }, c));
      head.append(el("label", { for: id }, f.label), select);
      box.append(head);
      select.addEventListener("change", () => send(f.name, select.value));
      r.inputs = [select];
      r.set = (v) => { select.value = v; };
    }
    const help = el("span", { id: `${id}-help`, class: "ic-sr" }, f.help);
    const side = el("div", { id: `${id}-side`, class: "ic-side", "aria-live": "off" });
    // the value in datasheet units (q1..q4: VRW, ARW, bias sigma), from the server's state
    const sheet = el("div", { id: `${id}-sheet`, class: "ic-sheet", "aria-live": "off" });
    box.append(help, sheet, side);
    for (const i of r.inputs) i.setAttribute("aria-describedby", `${id}-sheet ${id}-side ${id}-help`);
    box.title = f.help;
    r.side = side;
    r.sheet = sheet;
    if (r.set && f.kind !== "float" && f.kind !== "range") r.set(model[f.name]);
    return r;
  }

  for (const group of model.spec) {
    const det = el(compact ? "div" : "details", { class: "ic-group" });
    if (!compact) {
      det.open = !narrow || group.open_narrow;
      det.append(el("summary", {}, group.title));
    }
    for (const f of group.fields) {
      const box = el("div", { class: "ic-row", "data-name": f.name });
      det.append(box);
      rows[f.name] = control(f, box);
      model.on(f.name, () => {
        rows[f.name].sent = undefined;
        rows[f.name].set(model[f.name]);
      });
    }
    form.append(det);
  }

  // Apply the server's state (side texts, disabled, hidden, ranges), touching only what
  // changed: a row whose text or range changes must not relayout the page for nothing.
  const applied = {};
  function restyle() {
    const st = model.state || {};
    const side = st.side || {};
    const sheet = st.datasheet || {};
    const off = new Set(st.disabled_fields || []);
    const hidden = new Set(st.hidden_fields || []);
    const limits = st.limits || {};
    for (const [name, r] of Object.entries(rows)) {
      const now = { side: side[name] || "", sheet: sheet[name] || "", off: off.has(name),
                    hidden: hidden.has(name),
                    lim: JSON.stringify(limits[name] || null) };
      const was = applied[name] || {};
      if (now.side !== was.side) r.side.textContent = now.side;
      if (now.sheet !== was.sheet) r.sheet.textContent = now.sheet;
      if (now.hidden !== was.hidden) r.box.hidden = now.hidden;
      if (now.off !== was.off) for (const i of r.inputs) i.disabled = now.off;
      if (now.lim !== was.lim && limits[name] && r.setRange) {
        r.setRange(limits[name][0], limits[name][1]);
        r.set(model[name]);
      }
      applied[name] = now;
    }
  }
  model.on("state", restyle);
  restyle();
  return root;
}
