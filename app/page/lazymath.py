"""MathJax only for the tabs that typeset equations, loaded when the first of them opens.

Why not ``pn.extension("mathjax")``: the call puts the extension's name in
``panel_extension._loaded_extensions``, a list of the whole process, and Panel's
``bundle_resources`` (``panel/io/resources.py``, Panel 1.9) then keeps Bokeh's MathJax bundle
(``static/js/bokeh-mathjax.min.js``, larger than ``bokeh.min.js`` itself)
in the scripts of every page. Without the call, the bundle goes into a page only when one of the
document's *roots* is itself a Panel HTML model or a Bokeh model with TeX
(``_panel_use_mathjax`` / ``bokeh.embed.bundle._use_mathjax`` look at the roots, not their
children): never for the dashboard, whose root is a Row.

In the browser, BokehJS reaches the bundle through one provider (``models/text/providers``,
``default_provider``, a ``BundleProvider``): the first widget view calls its ``fetch()``, which
``require``\\s the bundle's module; without the bundle that fails quietly (``load_module``
returns null) and the provider's status is "failed".

:func:`load_when_opened` puts a ``CustomJS`` on the tabs' ``active``: when a tab of equations
first opens it loads the bundle from this server (its URL is the folder of the page's own
``bokeh.min.js``, with Bokeh's version tag, so the long cache headers apply), has the provider
fetch it again (status "loaded"; the ``Div`` views built from then on are typeset when drawn),
and draws again every view already drawn whose text holds TeX (the tab's content may have
arrived while the bundle was loading). The provider's status is never left "loading", which
would hold back a view's "finished" state (``WidgetView._after_layout``) and so the page's
``document_ready``.

Nothing comes from another host. If the bundle cannot be loaded the equations stay TeX text,
each with its text alternative beside it (:func:`app.views.common.equation`).
"""

from __future__ import annotations

import json

__all__ = ["LOAD_JS", "bundle_file", "load_when_opened"]

#: Browser side: the body of a ``CustomJS`` on ``Tabs.active``, formatted with the indices of the
#: tabs of equations (``MATH``) and the bundle's file name with its version tag (``FILE``).
LOAD_JS = """
const MATH = %s, FILE = %s;
if (!MATH.includes(cb_obj.active) || window.inscoreMathJax) return;
const provider = Bokeh.require("models/text/providers").default_provider;
const bokeh = Array.from(document.scripts).find((s) => /\\/bokeh(\\.min)?\\.js(\\?|$)/.test(s.src));
if (provider.status === "loaded" || bokeh == null) { window.inscoreMathJax = provider.status; return; }
window.inscoreMathJax = "loading";
const typeset = (view) => {  // draw again the views drawn without MathJax whose text holds TeX
  const text = view.model != null ? view.model.text : null;
  if (typeof text === "string" && typeof view.contains_tex_string === "function"
      && view.contains_tex_string(text)) view.rerender();
  if (typeof view.children === "function") for (const child of view.children()) typeset(child);
};
const script = document.createElement("script");
script.src = new URL(FILE, bokeh.src).href;  // beside bokeh.min.js, on this server
script.onload = async () => {
  provider.status = "not_started";
  await provider.fetch();
  window.inscoreMathJax = provider.status;
  if (provider.status === "loaded") for (const root of Bokeh.index.roots) typeset(root);
};
script.onerror = () => { window.inscoreMathJax = "failed"; };
document.head.appendChild(script);
"""


def bundle_file() -> str:
    """The file name of Bokeh's MathJax bundle with the version tag Bokeh's server gives its
    static files (``bokeh-mathjax.min.js?v=...``), relative to the folder of ``bokeh.min.js``."""
    from bokeh.server.views.static_handler import StaticHandler
    from bokeh.settings import settings

    return StaticHandler.append_version(f"js/bokeh-mathjax{'.min' if settings.minified() else ''}.js")[3:]


def load_when_opened(tabs, math_tabs: list[int]):
    """Load MathJax in the browser when one of ``tabs``' tabs ``math_tabs`` (indices) first opens.

    Parameters
    ----------
    tabs : panel.Tabs
        The dashboard's tabs. The page must not call ``pn.extension("mathjax")`` (that puts the
        bundle in every page; the callback then finds it loaded and does nothing).
    math_tabs : list of int
        The indices of the tabs whose content typesets ``$$...$$``.

    Returns
    -------
    panel.links.Callback or None
        The JavaScript callback (None when no tab needs MathJax).
    """
    if not math_tabs:
        return None
    code = LOAD_JS % (json.dumps(sorted(int(i) for i in math_tabs)), json.dumps(bundle_file()))
    return tabs.jscallback(active=code)
