"""The dashboard's page: a sidebar of controls and the tabs (no logic here).

Wide screens: the sidebar (330 px) left of the tabs, the lab's controls (q1..q4, T1, T2)
at its top, visible without scrolling at 1440x900. Below 900 px the page is one column and a
tab's content comes first: the sidebar is one closed section, "All controls", above the tabs
(opened: its sections folded, IMU open), the page's introduction and each tab's "What am I
looking at?" fold into one line each (:func:`folded`), and each figure is full width.
"""

from __future__ import annotations

import functools
import html

import panel as pn

from ..figures.download import DOWNLOAD_SCRIPT
from ..server.internals import bokehjs_patches
from ..views.texts import INTRO
from .lazymath import load_when_opened

__all__ = ["FOLD_CSS", "PAGE_CSS", "PAGE_TEMPLATE", "SIDEBAR_CSS", "TABS_CSS", "folded", "make_layout",
           "tab_text", "tab_widget"]

#: The page: a row on wide screens, one column below 900 px (no horizontal scrolling).
PAGE_CSS = """
:host { flex-wrap: nowrap; }
@media (max-width: 900px) {
  :host { flex-direction: column !important; height: auto !important; min-height: 0 !important; }
}
"""
#: The sidebar: 330 px beside the tabs, full width above them below 900 px (where its controls
#: are one closed section, ``controls.js``).
SIDEBAR_CSS = """
:host { background: #fafafa; border-right: 1px solid #e0e0e0; flex: 0 0 330px; }
@media (max-width: 900px) {
  :host { width: 100% !important; flex: 0 0 auto !important; max-height: none !important;
          height: auto !important; border-right: 0; border-bottom: 1px solid #e0e0e0; }
}
"""
_MAIN_CSS = """
:host { min-width: 0; flex: 1 1 auto; }
@media (max-width: 900px) {
  :host { width: 100% !important; flex: 0 0 auto !important; height: auto !important; }
}
"""
#: The tab headers (Bokeh's ``Tabs``, its shadow root): they wrap into rows instead of Bokeh's
#: sideways-scrolling strip (13 headers are wider than a laptop's tab area, let alone a phone),
#: so every tab is in view. Below 900 px each header is a touch target at least 32 px high
#: (WCAG 2.5.8 asks 24 px). Focus (Tab) and click stay Bokeh's own.
TABS_CSS = """
:host(.bk-above) .bk-headers-wrapper { flex-wrap: wrap; overflow-x: visible; }
@media (max-width: 900px) {
  :host(.bk-above) .bk-headers-wrapper { row-gap: 4px; padding-top: 2px; }
  :host(.bk-above) .bk-tab { min-height: 32px; box-sizing: border-box; display: flex; align-items: center;
                             padding: 4px 10px; border-width: var(--block-start-border-width) 1px 1px 1px;
                             border-color: #d0d0d0; border-radius: var(--border-radius); margin-right: 4px; }
  :host(.bk-above) .bk-tab.bk-active { border-color: #0072b2; font-weight: 600; }  /* not by colour alone */
}
"""
_HEADER = ("<h1 style='margin:4px 0;font-size:1.35em'>inscore: INS + Kalman filter, live</h1>")


#: The page: Panel's own template (Panel puts "{% extends base %}" first) plus
#: - the viewport tag, without which a phone lays the page out 980 px wide and shrinks it;
#: - a script that hides MathJax's SVG output (``role="img"`` without a name) from screen
#:   readers: each equation's text alternative is the visually hidden text beside it
#:   (:func:`app.views.common.equation`). Bokeh renders into shadow roots, which a
#:   MutationObserver on the document does not see, hence the scan every 1.5 s, only once a
#:   tab of equations has loaded MathJax (:mod:`app.page.lazymath`): a scan of the whole page
#:   holds the browser's main thread, and a slider move that meets it waits;
#: - the tab headers' keys: Bokeh's headers take focus (Tab) but open only on a click, so Enter
#:   or Space opens the focused header and Left/Right move to the next one (WAI-ARIA tabs keys);
#: - after ``bokeh.min.js``, the page's BokehJS patches (:func:`app.server.internals.bokehjs_patches`),
#:   which make a slider move paint sooner (``benchmarks/dashboard_latency.py`` measures it).
#: - the figures' downloads (:data:`app.figures.download.DOWNLOAD_SCRIPT`: PNG, SVG, CSV).
PAGE_TEMPLATE = """{% block preamble %}{{ super() }}
<meta name="viewport" content="width=device-width, initial-scale=1">
<script>
(function () {
  function* deep(root) {
    for (const el of root.querySelectorAll("*")) {
      yield el;
      if (el.shadowRoot) yield* deep(el.shadowRoot);
    }
  }
  setInterval(function () {
    if (!window.inscoreMathJax) return;  // no equation drawn before a tab of them loads MathJax
    for (const el of deep(document)) {
      if (el.tagName !== "MJX-CONTAINER") continue;
      for (const svg of el.querySelectorAll("svg[role=img]:not([aria-hidden])"))
        svg.setAttribute("aria-hidden", "true");
    }
  }, 1500);
})();
const tabRows = new WeakSet();
document.addEventListener("keydown", function (e) {
  const el = e.composedPath()[0];  // inside the Tabs' shadow root
  if (!(el instanceof Element) || !el.classList.contains("bk-tab")) return;
  if (e.altKey || e.ctrlKey || e.metaKey) return;
  const row = el.parentElement, i = Array.prototype.indexOf.call(row.children, el);
  if (!tabRows.has(row)) {  // Panel's dynamic tabs have Bokeh draw the headers anew: keep the focus
    tabRows.add(row);
    new MutationObserver(function () {
      const to = row.children[row.inscoreFocus];
      if (to && document.activeElement === document.body && Date.now() - row.inscoreAt < 5000) to.focus();
    }).observe(row, {childList: true});
  }
  const j = {ArrowRight: i + 1, ArrowLeft: i - 1, Enter: i, " ": i}[e.key];
  if (j === undefined || !row.children[j]) return;
  row.inscoreFocus = j;
  row.inscoreAt = Date.now();
  if (j === i) el.click();
  else row.children[j].focus();
  e.preventDefault();
});
</script>
{% endblock %}
{% block postamble %}{{ super() }}
{% raw %}""" + bokehjs_patches() + DOWNLOAD_SCRIPT + """{% endraw %}
{% endblock %}"""


#: A folded text (:func:`folded`): in full on a wide screen; below 900 px one line, its label,
#: that opens it (a checkbox and its label: keyboard and screen reader as a checkbox), so a
#: phone shows the tab's figures first.
FOLD_CSS = """
:host { display: block; }
.fold-toggle, .fold-label { display: none; }
code { color: #1f4e79; }
p { margin: 4px 0; }
@media (max-width: 900px) {
  .fold-toggle { display: block; position: absolute; opacity: 0; width: 1px; height: 1px; margin: 0; }
  .fold-label { display: flex; align-items: center; min-height: 32px; font-weight: 600; cursor: pointer; }
  .fold-label::before { content: "\\25B8\\00a0"; }
  .fold-toggle:checked + .fold-label::before { content: "\\25BE\\00a0"; }
  .fold-toggle:not(:checked) ~ .fold-body { display: none; }
  .fold-toggle:focus-visible + .fold-label { outline: 2px solid #b35900; outline-offset: 1px; }
}
"""


@functools.lru_cache(maxsize=64)
def _folded_html(text: str, label: str) -> str:
    from markdown_it import MarkdownIt

    body = MarkdownIt("commonmark", {"html": False}).enable("table").render(text)
    return (f'<input type="checkbox" id="fold" class="fold-toggle">'
            f'<label for="fold" class="fold-label">{html.escape(label)}</label>'
            f'<div class="fold-body">{body}</div>')


def folded(text: str, label: str, **kw) -> pn.pane.HTML:
    """The app's own Markdown ``text`` in full on a wide screen and folded under ``label`` below
    900 px (:data:`FOLD_CSS`)."""
    return pn.pane.HTML(_folded_html(text, label), stylesheets=[FOLD_CSS, *kw.pop("stylesheets", [])],
                        **kw)


def tab_text(text: str) -> pn.pane.HTML:
    """A tab's "what am I looking at?" paragraph (folded on a phone: :func:`folded`)."""
    return folded(text, "What am I looking at?", sizing_mode="stretch_width", margin=(4, 10),
                  styles={"font-size": "13px", "background": "#f6f8fa", "border-radius": "4px",
                          "padding": "0 4px"})


def tab_widget(views) -> pn.Tabs:
    """The tab strip of ``views`` (:class:`app.views.TabView`): every tab a Column holding its
    text, to which the view's content is appended when the tab first opens
    (:class:`app.page.tabs.TabSet`). The headers wrap into rows (:data:`TABS_CSS`), none hidden
    to the side; the tabs of equations load MathJax when they first open."""
    tabs = pn.Tabs(*(pn.Column(tab_text(v.text), sizing_mode="stretch_width", name=v.title, margin=0)
                     for v in views), dynamic=True, sizing_mode="stretch_width", stylesheets=[TABS_CSS])
    load_when_opened(tabs, [i for i, v in enumerate(views) if getattr(v, "math", False)])
    return tabs


def make_layout(dash) -> pn.viewable.Viewable:
    """The page of one :class:`~app.page.dashboard.Dashboard`: its sidebar (controls, downloads)
    beside its messages and its tab strip (``dash.tabs``, :func:`tab_widget`)."""
    sidebar = pn.Column(
        dash.controls,
        pn.pane.HTML("<h2 style='font-size:13px;margin:8px 0 2px 0'>Download this run</h2>", margin=(0, 8)),
        pn.Row(dash.csv_button, dash.npz_button, sizing_mode="stretch_width", margin=0), dash.download_note,
        width=330, sizing_mode="stretch_height", scroll=True, stylesheets=[SIDEBAR_CSS],
    )
    header = pn.Column(
        pn.pane.HTML(_HEADER, margin=(4, 10)),
        folded(INTRO, "About this dashboard", sizing_mode="stretch_width", styles={"font-size": "13px"},
               margin=(0, 10)),
        dash.alert, dash.note, dash.status,
        sizing_mode="stretch_width", margin=0)
    main = pn.Column(header, dash.tabs, sizing_mode="stretch_width", stylesheets=[_MAIN_CSS], margin=0)
    return pn.Row(sidebar, main, sizing_mode="stretch_both", stylesheets=[PAGE_CSS])
