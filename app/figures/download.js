// Every figure of the page, downloadable: as a PNG or SVG image and the data it draws as CSV.
//
// A figure's toolbar has one "Download" action (app/figures/download.py); it calls
// window.inscoreFigures.menu(tool), which opens a small menu of three buttons beside the figure
// (keyboard: the first button takes the focus, Up/Down move, Escape closes and gives the focus
// back). The images are BokehJS's own export of the plot's view, as its SaveTool makes them:
// `PlotView.export("png" | "svg")` paints the plot into a new canvas layer (for "svg" one
// whose context writes SVG); `CanvasLayer.to_blob()` gives the file. The CSV holds the columns
// of every visible glyph renderer's ColumnDataSource as the browser has them: what is drawn,
// after the server's downsampling for the screen (the file's header says so).
//
// The Lab tab's report (app/views/lab.js) takes its figures through `image(id, type)`.
// BokehJS API used (public in its typings): Bokeh.index.roots, View.children(), PlotView.export,
// CanvasLayer.canvas / .ctx.get_serialized_svg / .to_blob, and the models' properties.
(function () {
  "use strict";
  if (window.inscoreFigures) return;

  function* views() {
    const seen = new Set();
    function* walk(v) {
      if (!v || seen.has(v)) return;
      seen.add(v);
      yield v;
      if (typeof v.children === "function") for (const c of v.children()) yield* walk(c);
    }
    if (window.Bokeh && Bokeh.index) for (const r of Bokeh.index.roots) yield* walk(r);
  }

  function isPlot(v) {
    return v && v.model && typeof v.export === "function" && Array.isArray(v.model.renderers) &&
      v.model.x_range !== undefined;
  }

  // The plot view drawn now (connected, of non-zero size) of a Plot model, of the plot whose
  // toolbar holds `tool`, or of the model with id `id`.
  function plotView(match) {
    let found = null;
    for (const v of views()) {
      if (!isPlot(v) || !match(v.model)) continue;
      found = v;
      if (v.el && v.el.isConnected && v.el.getBoundingClientRect().width > 0) return v;
    }
    return found;
  }
  const ofTool = (tool) => plotView((m) => m.toolbar && m.toolbar.tools.includes(tool));
  const ofId = (id) => plotView((m) => m.id === id);

  function titleOf(m) {
    const t = m.title;
    return (t && typeof t.text === "string") ? t.text : (typeof t === "string" ? t : "");
  }

  // A file name for the figure: its model name (fig_est_x -> est_x) or its title, in safe letters.
  function baseName(m) {
    const raw = (m.name || "").replace(/^fig_/, "") || titleOf(m) || "figure";
    const slug = raw.toLowerCase().replace(/[^a-z0-9]+/g, "-").replace(/^-+|-+$/g, "").slice(0, 60);
    return "inscore-" + (slug || "figure");
  }

  function save(blob, name) {
    const a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = name;
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(a.href), 30000);
  }

  // The image of plot view `v`: a PNG data URL ("png") or the SVG document's text ("svg").
  async function imageOf(v, type, hidpi) {
    const layer = v.export(type, !!hidpi);
    if (type === "svg") return layer.ctx.get_serialized_svg(true);
    return layer.canvas.toDataURL("image/png");
  }

  // --------------------------------------------------------------------- CSV
  function fieldOf(glyph, name) {
    const spec = glyph[name];
    return spec && typeof spec === "object" && typeof spec.field === "string" ? spec.field : null;
  }

  function legendLabels(m) {
    const out = new Map();
    const panels = [m.above, m.below, m.left, m.right, m.center].flat().filter(Boolean);
    for (const p of panels) {
      if (!Array.isArray(p.items)) continue;
      for (const it of p.items) {
        const lab = it.label;
        const text = typeof lab === "string" ? lab : (lab && (lab.value ?? lab.field));
        if (text == null) continue;
        for (const r of it.renderers || []) if (!out.has(r.id)) out.set(r.id, String(text));
      }
    }
    return out;
  }

  function axisLabel(axes) {
    for (const a of axes || []) if (a && typeof a.axis_label === "string" && a.axis_label) return a.axis_label;
    return "";
  }

  function num(v, digits) {
    if (typeof v !== "number") return v == null ? "" : String(v);
    return Number.isFinite(v) ? String(Number(v.toPrecision(digits))) : "";
  }

  function cell(s) {
    s = String(s);
    return /[",\n\r]/.test(s) ? '"' + s.replace(/"/g, '""') + '"' : s;
  }

  // The CSV columns and the glyph fields that fill them (Line, Scatter: x, y; VArea: x, y1, y2;
  // VStrip: x0, x1; a heatmap's Rect: x, y and the colour's field as the value). Text glyphs
  // (labels of what another glyph draws) are left out.
  const ROLES = [["x", ["x", "x0"]], ["y", ["y"]], ["lower", ["y1"]], ["upper", ["y2"]], ["x_end", ["x1"]],
                 ["value", ["fill_color"]]];

  function csvOf(v) {
    const m = v.model;
    const labels = legendLabels(m);
    const xl = axisLabel(m.below) || axisLabel(m.above) || "x";
    const yl = axisLabel(m.left) || axisLabel(m.right) || "y";
    const clean = (s) => String(s).replace(/[\r\n]+/g, " ");
    const lines = [
      `# inscore: the data drawn in the figure "${clean(titleOf(m))}" (x: ${clean(xl)}; y: ${clean(yl)}).`,
      "# As drawn on screen: a long run is downsampled for the screen (each line by min-max bins, each band",
      "# by its per-bin envelope), so this is not every sample. The whole run: the sidebar's Download CSV,",
      "# or `inscore run`. One row per point; empty cells are gaps (an outage) or columns the series lacks.",
      "series," + ROLES.map((r) => r[0]).join(","),
    ];
    const skipped = [];
    for (const r of m.renderers) {
      if (!r.visible || !r.glyph || !r.data_source || !r.data_source.data || r.glyph.type === "Text") continue;
      const label = labels.get(r.id) || r.name || r.glyph.type || "series";
      const d = r.data_source.data;
      const cols = ROLES.map(([, names]) => {
        for (const n of names) {
          const f = fieldOf(r.glyph, n);
          if (f !== null && d[f] !== undefined) return d[f];
        }
        return null;
      });
      if (cols.every((c) => c === null)) { skipped.push(label); continue; }
      const n = Math.max(...cols.filter((c) => c !== null).map((c) => c.length));
      const digits = cols.map((c) => (c instanceof Float32Array ? 7 : 15));
      for (let i = 0; i < n; i++) {
        lines.push([cell(label), ...cols.map((c, j) => (c === null ? "" : num(c[i], digits[j])))].join(","));
      }
    }
    if (skipped.length) lines.splice(4, 0, "# not exported (no x/y columns): " + skipped.map(clean).join(", "));
    return lines.join("\n") + "\n";
  }

  async function download(v, kind) {
    const name = baseName(v.model);
    if (kind === "csv") {
      save(new Blob([csvOf(v)], { type: "text/csv" }), name + ".csv");
    } else {
      const blob = await v.export(kind, kind === "png").to_blob();
      save(blob, `${name}.${kind}`);
    }
  }

  // --------------------------------------------------------------------- the menu
  let open = null;  // {box, back, onKey, onDown}

  function deepActive() {
    let a = document.activeElement;
    while (a && a.shadowRoot && a.shadowRoot.activeElement) a = a.shadowRoot.activeElement;
    return a;
  }

  function close(restore) {
    if (!open) return;
    const { box, back, onKey, onDown } = open;
    open = null;
    document.removeEventListener("keydown", onKey, true);
    document.removeEventListener("pointerdown", onDown, true);
    box.remove();
    if (restore && back && back.isConnected && typeof back.focus === "function") back.focus();
  }

  const ITEMS = [["png", "Image (PNG)"], ["svg", "Image (SVG)"], ["csv", "Data drawn (CSV)"]];

  function menu(tool) {
    close(false);
    const v = ofTool(tool);
    if (!v) return;
    const back = deepActive();
    // Opened by Enter, the same key press would also click the first item (the focus moves to it
    // before the browser's default action): the items act only after that key or pointer is up.
    let armed = false;
    const arm = () => { armed = true; };
    document.addEventListener("keyup", arm, { capture: true, once: true });
    document.addEventListener("pointerup", arm, { capture: true, once: true });
    setTimeout(arm, 600);
    const box = document.createElement("div");
    const title = titleOf(v.model) || "figure";
    box.setAttribute("role", "menu");
    box.setAttribute("aria-label", `Download ${title}`);
    box.className = "inscore-download-menu";
    Object.assign(box.style, {
      position: "fixed", zIndex: "10000", background: "#fff", border: "1px solid #767676",
      borderRadius: "4px", boxShadow: "0 2px 8px rgba(0,0,0,0.25)", padding: "4px", display: "flex",
      flexDirection: "column", gap: "2px", font: "13px sans-serif", color: "#1a1a1a",
    });
    const buttons = ITEMS.map(([kind, text]) => {
      const b = document.createElement("button");
      b.type = "button";
      b.setAttribute("role", "menuitem");
      b.dataset.kind = kind;
      b.textContent = text;
      Object.assign(b.style, { font: "inherit", textAlign: "left", minHeight: "32px", padding: "4px 12px",
        background: "#f6f8fa", color: "#1a1a1a", border: "1px solid #d0d0d0", borderRadius: "3px",
        cursor: "pointer" });
      b.addEventListener("focus", () => { b.style.outline = "2px solid #b35900"; });
      b.addEventListener("blur", () => { b.style.outline = ""; });
      b.addEventListener("click", () => { if (armed) { close(true); void download(v, kind); } });
      box.append(b);
      return b;
    });
    document.body.append(box);
    const r = v.el.getBoundingClientRect();
    const w = box.offsetWidth, h = box.offsetHeight;
    box.style.left = `${Math.max(4, Math.min(r.right - w - 8, innerWidth - w - 4))}px`;
    box.style.top = `${Math.max(4, Math.min(r.top + 8, innerHeight - h - 4))}px`;
    const onKey = (e) => {
      const i = buttons.indexOf(deepActive());
      if (e.key === "Escape" || e.key === "Tab") { e.preventDefault(); close(true); }
      else if (e.key === "ArrowDown") { e.preventDefault(); buttons[(i + 1) % buttons.length].focus(); }
      else if (e.key === "ArrowUp") { e.preventDefault(); buttons[(i + buttons.length - 1) % buttons.length].focus(); }
    };
    const onDown = (e) => { if (!e.composedPath().includes(box)) close(false); };
    document.addEventListener("keydown", onKey, true);
    document.addEventListener("pointerdown", onDown, true);
    open = { box, back, onKey, onDown };
    buttons[0].focus();
  }

  window.inscoreFigures = {
    menu,
    /** The plot view of the Plot model with id `id` (null when it is not drawn). */
    view: ofId,
    /** The image of the plot with model id `id`: a PNG data URL or the SVG text (null: not drawn);
     *  `hidpi`: at the screen's pixel ratio (else one pixel per CSS pixel: a smaller file). */
    image: async (id, type, hidpi = false) => { const v = ofId(id); return v ? imageOf(v, type, hidpi) : null; },
    /** The CSV of the data plot `id` draws (null: not drawn). */
    csv: (id) => { const v = ofId(id); return v ? csvOf(v) : null; },
    /** Download plot `id` as "png", "svg" or "csv". */
    download: async (id, kind) => { const v = ofId(id); if (v) await download(v, kind); },
  };
})();
