// BokehJS internals the page patches (see app/server/internals/bokehjs.py, ``BOKEHJS_NAMES``), loaded in the
// page's <head> after bokeh.min.js and before any document is drawn. Checked against BokehJS
// 3.9.2 and 3.10.2. Each patch keeps Bokeh's behaviour and skips work whose result is already on
// the page. Only the patches named in window.inscoreApply are made (the server leaves out those
// not verified on the installed Bokeh). If an internal is gone the patch is not made and
// console.error names it (the browser tests fail on any console error); window.inscorePatched
// lists the patches made.
(function () {
  window.inscorePatched = [];
  const apply = new Set(window.inscoreApply || []);
  // Each patch below: if (apply.has(NAME)) if (its internals are there) {...} else missing(...);
  // the else belongs to the inner if.
  const missing = (what) => console.error(`inscore: BokehJS internal ${what} is gone; ` +
                                          "update app/server/internals/bokehjs.js for this Bokeh version");
  let dom, plot, layout_dom, visual, widget;
  try {
    dom = Bokeh.require("core/dom");
    widget = Bokeh.require("models/widgets/widget");
    visual = Bokeh.require("core/visuals/visual");
    plot = Bokeh.require("models/plots/plot_canvas");
    layout_dom = Bokeh.require("models/layouts/layout_dom");
  } catch (e) {
    missing(`module (${e})`);
    return;
  }
  // 1. core/dom InlineStyleSheet._update(css) sets the <style> element's textContent, which makes
  //    the browser drop and re-parse the sheet and recompute the styles of its shadow root even
  //    when the text is the same. Every annotation calls it at every paint (update_position), and
  //    every visual then reads a CSS variable (getComputedStyle), so each figure's paint forces a
  //    style recalculation per annotation, a large part of a slider move's repaint.
  const Sheet = dom.InlineStyleSheet;
  if (apply.has("stylesheet")) if (Sheet && typeof Sheet.prototype._update === "function") {
    const update = Sheet.prototype._update;
    Sheet.prototype._update = function (css) {
      if (this.el.textContent !== css) update.call(this, css);
    };
    window.inscorePatched.push("InlineStyleSheet._update");
  } else missing("core/dom InlineStyleSheet._update");
  // 2. A plot lays out the whole page when only its inside changed. LayoutDOMView.compute_layout
  //    and invalidate_layout go up to the root and measure and lay out every view of the page:
  //    PlotView calls them when its renderers or side panels change (the smoother overlay or an
  //    outage box switched on: renderers added to every figure of the tab; a legend or an axis
  //    that grew: at paint, _invalidate_layout_if_needed). A plot whose box the page's CSS fixes
  //    (a set height, and a set width or stretch_width, as every figure here) cannot change the
  //    page by what is inside it, so it lays out only itself, as the root does for the whole
  //    page (measure_layout, update_bbox, _compute_layout, after_layout). The first layout of a
  //    page, and plots of any other sizing, go through Bokeh's own path. (Without it, most of the
  //    first switch-on of the overlay goes to five relayouts of the whole page.)
  const PlotView = plot.PlotView, LayoutDOMView = layout_dom.LayoutDOMView;
  const pv = PlotView && PlotView.prototype, lv = LayoutDOMView && LayoutDOMView.prototype;
  const parts = ["measure_layout", "update_bbox", "_compute_layout", "after_layout", "update_layout",
                 "invalidate_layout", "compute_layout"];
  if (apply.has("layout")) if (pv && lv && typeof pv._invalidate_layout_if_needed === "function"
      && parts.every((name) => typeof pv[name] === "function")) {
    const fixed_box = (view) => {
      const {height, width, sizing_mode} = view.model;
      return view.parent instanceof LayoutDOMView && view.root._layout_computed && height != null
        && (sizing_mode === "stretch_width" || ((sizing_mode == null || sizing_mode === "fixed") && width != null));
    };
    const own_layout = function () {
      this.measure_layout();
      this.update_bbox();
      this._compute_layout();
      this.after_layout();
      this._layout_computed = true;
    };
    const invalidate = pv.invalidate_layout, if_needed = pv._invalidate_layout_if_needed;
    pv.invalidate_layout = function () {
      if (!fixed_box(this)) return invalidate.call(this);
      this.update_layout();
      own_layout.call(this);
    };
    pv._invalidate_layout_if_needed = function () {
      if (!fixed_box(this)) return if_needed.call(this);
      this.compute_layout = own_layout;  // for this call only: the plot's own, not the page's
      try { return if_needed.call(this); } finally { delete this.compute_layout; }
    };
    window.inscorePatched.push("PlotView.invalidate_layout");
  } else missing("models/plots/plot_canvas PlotView._invalidate_layout_if_needed / LayoutDOMView layout steps");
  // 3. Every visual (a line's, a fill's, a text's colour, alpha, width, font...) reads the CSS
  //    variable --bk-<prefix><name> (getComputedStyle(el).getPropertyValue) each time it is drawn
  //    or measured, so that a stylesheet could set it; "" means not set, and the model's value is
  //    used. No stylesheet of these pages sets one (Bokeh, Panel and app/ define no --bk- variable:
  //    tests/test_internals.py), and each read forces a style recalculation whenever the page's
  //    styles changed since the last: a large part of a tab switch's CPU while its figures are
  //    laid out and drawn, and part of every repaint. The patch answers "" at once: the model's
  //    value is used, as Bokeh does then.
  const Visuals = visual.VisualProperties;
  if (apply.has("css_values")) if (Visuals && typeof Visuals.prototype._get_css_value === "function") {
    Visuals.prototype._get_css_value = function () { return ""; };
    window.inscorePatched.push("VisualProperties._get_css_value");
  } else missing("core/visuals/visual VisualProperties._get_css_value");
  // 4. A Div (or another widget) whose text holds TeX converts every $$...$$ of it to SVG again
  //    each time the text changes (MathJax's tex2svg, which also builds a new TeX parser with all
  //    its packages each call: costly for every equation), though a slider move changes only some
  //    equations of a tab: a T1 move on the Model tab would re-typeset every equation of its four
  //    Divs before the browser could paint. The SVG markup of each equation is kept (the 400 last
  //    used, by TeX and display mode) and put in again for the same TeX; an equation not seen
  //    before goes to MathJax as in Bokeh's process_tex, whose loop this is. (The matrices of
  //    numbers are HTML grids, app.views.common.equation: what a move sends again is the symbols'
  //    TeX, unchanged, and this patch keeps it from MathJax.)
  const Widget = widget.WidgetView, wp = Widget && Widget.prototype;
  if (apply.has("tex")) if (wp && typeof wp.process_tex === "function") {
    const process_tex = wp.process_tex, kept = new Map(), KEEP = 400;
    const svg = (mj, math, display) => {
      const key = (display ? "D" : "I") + math;
      let html = kept.get(key);
      if (html === undefined) {
        html = mj.tex2svg(math, {display}).outerHTML;
        if (kept.size >= KEEP) kept.delete(kept.keys().next().value);  // the least recently used
      } else kept.delete(key);
      kept.set(key, html);
      return html;
    };
    wp.process_tex = function (text) {
      const mj = this.provider.MathJax;
      if (mj == null || typeof mj.find_tex !== "function" || typeof mj.tex2svg !== "function")
        return process_tex.call(this, text);
      const out = [];
      let last = 0;
      for (const part of mj.find_tex(text)) {
        out.push(text.slice(last, part.start.n), svg(mj, part.math, part.display));
        last = part.end.n;
      }
      if (last < text.length) out.push(text.slice(last));
      return out.join("");
    };
    wp.process_tex.inscoreOriginal = process_tex;
    window.inscorePatched.push("WidgetView.process_tex");
  } else missing("models/widgets/widget WidgetView.process_tex");
})();
