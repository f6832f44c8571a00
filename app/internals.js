// BokehJS internals the page patches (see app/internals.py, ``BOKEHJS_PATCHES``), loaded in the
// page's <head> after bokeh.min.js and before any document is drawn. Checked against BokehJS
// 3.9.2. Each patch keeps Bokeh's behaviour and skips work whose result is already on the page.
// If an internal is gone the patch is not made and console.error names it (the browser tests
// fail on any console error); window.inscorePatched lists the patches made.
(function () {
  window.inscorePatched = [];
  const missing = (what) => console.error(`inscore: BokehJS internal ${what} is gone; ` +
                                          "update app/internals.js for this Bokeh version");
  let dom, legend, legend_css;
  try {
    dom = Bokeh.require("core/dom");
    legend = Bokeh.require("models/annotations/legend");
    legend_css = Bokeh.require("styles/legend.css");
  } catch (e) {
    missing(`module (${e})`);
    return;
  }
  // 1. core/dom InlineStyleSheet._update(css) sets the <style> element's textContent, which makes
  //    the browser drop and re-parse the sheet and recompute the styles of its shadow root even
  //    when the text is the same. Every annotation calls it at every paint (update_position), and
  //    every visual then reads a CSS variable (getComputedStyle), so each figure's paint forced a
  //    style recalculation per annotation: ~27 ms of a lab slider move's ~100 ms repaint.
  const Sheet = dom.InlineStyleSheet;
  if (Sheet && typeof Sheet.prototype._update === "function") {
    const update = Sheet.prototype._update;
    Sheet.prototype._update = function (css) {
      if (this.el.textContent !== css) update.call(this, css);
    };
    window.inscorePatched.push("InlineStyleSheet._update");
  } else missing("core/dom InlineStyleSheet._update");
  // 2. LegendView listens to every model its items reach (recursively: renderers, their data
  //    sources) and rebuilds all its entries' DOM at each change, so every new column of data made
  //    each legend new glyph canvases and a forced layout (~18 ms a lab move). A change that leaves
  //    the entries as they are (the same items and labels: _should_rerender_items is false) now only
  //    updates what such a change can alter: an item hidden (``visible``) or its renderers hidden
  //    (click_policy "hide"). A render() of the legend (any change of the Legend model itself)
  //    still rebuilds, and paint() still rebuilds when the labels changed, as Bokeh does.
  const View = legend.LegendView;
  const proto = View && View.prototype;
  const has = (name) => proto && name in proto;
  if (has("_render_items") && has("render") && has("_should_rerender_items") && has("_toggle_inactive")
      && typeof legend_css.hidden === "string") {
    const render_items = proto._render_items, render = proto.render;
    proto.render = function () {
      this.inscoreFull = true;
      try { return render.apply(this, arguments); } finally { this.inscoreFull = false; }
    };
    proto._render_items = function () {
      if (!this.inscoreFull && this.entries != null && this.entries.length > 0 && !this._should_rerender_items) {
        for (const entry of this.entries) {
          entry.el.classList.toggle(legend_css.hidden, !entry.item.visible);
          this._toggle_inactive(entry);
        }
        return;
      }
      render_items.call(this);
    };
    window.inscorePatched.push("LegendView._render_items");
  } else missing("models/annotations/legend LegendView._render_items / _should_rerender_items");
})();
