"""BokehJS: the page's patches of it (``bokehjs.js`` here, in every dashboard page) and the
names they use, found in the installed ``bokeh.js``. Part of :mod:`app.server.internals`."""

from __future__ import annotations

from .base import CHECKED_AGAINST, InternalsChanged, patch_enabled

__all__ = ["BOKEHJS_NAMES", "BOKEHJS_PATCHES", "bokehjs_patches", "check"]

#: The patches of ``bokehjs.js``, by the name the script and :data:`CHECKED_AGAINST` give them.
BOKEHJS_PATCHES = tuple(name for name in CHECKED_AGAINST if name.startswith("bokehjs."))


#: What ``app/server/internals/bokehjs.js`` uses of BokehJS, as written in the installed ``bokeh.js`` (and
#: ``bokeh-widgets.js``, for the widgets' TeX).
BOKEHJS_NAMES = ("/* core/dom.js */", "class InlineStyleSheet extends StyleSheet", "_update(css) {",
                 "/* models/plots/plot_canvas.js */", "class PlotView ", "_invalidate_layout_if_needed() {",
                 "/* models/layouts/layout_dom.js */", "class LayoutDOMView ", "_compute_layout() {",
                 "measure_layout() {", "update_bbox() {", "after_layout() {", "invalidate_layout() {",
                 "this._layout_computed = true;",
                 "/* core/visuals/visual.js */", "class VisualProperties {", "_get_css_value(name) {",
                 # (in bokeh-widgets.js)
                 "/* models/widgets/widget.js */", "class WidgetView ", "process_tex(text) {",
                 "const tex_parts = this.provider.MathJax.find_tex(text);",
                 "this.provider.MathJax.tex2svg(part.math, { display: part.display }).outerHTML")


def bokehjs_patches() -> str:
    """A ``<script>`` of ``app/server/internals/bokehjs.js``: the page's patches of BokehJS (a repaint
    that forces no style recalculation per annotation, a figure whose inside changed laid out
    alone instead of the whole page, visuals that do not ask the browser for CSS variables
    nothing sets, an equation's SVG kept for its TeX). It must come after ``bokeh.min.js`` and
    before a document is drawn (the page template's postamble).
    Only the patches that apply to the installed Bokeh (:func:`app.server.internals.base.patch_enabled`)
    are made: the script reads their names from ``window.inscoreApply``; none, no script."""
    import json
    from pathlib import Path

    names = [n.removeprefix("bokehjs.") for n in BOKEHJS_PATCHES if patch_enabled(n)]
    if not names:
        return ""
    return (f"<script>\nwindow.inscoreApply = {json.dumps(names)};\n"
            + Path(__file__).with_name("bokehjs.js").read_text() + "</script>")


def check() -> None:
    """Raise :class:`InternalsChanged` if a name of :data:`BOKEHJS_NAMES` is not in the installed
    ``bokeh.js`` or ``bokeh-widgets.js``."""
    from pathlib import Path

    import bokeh

    js = Path(bokeh.__file__).parent / "server" / "static" / "js"
    source = (js / "bokeh.js").read_text() + (js / "bokeh-widgets.js").read_text()
    for name in BOKEHJS_NAMES:
        if name not in source:
            raise InternalsChanged(f"bokeh.js / bokeh-widgets.js no longer has {name!r} "
                                   "(app/server/internals/bokehjs.js patches it)")
