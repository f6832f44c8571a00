"""Helpers of the accessibility and viewport tests: a browser context that lets a page reach
only the dashboard's server (127.0.0.1), what the page shows, read from the browser, and
axe-core (the accessibility engine).

Every request or websocket to another host is aborted and recorded in :attr:`Offline.blocked`;
a test asserts that list is empty: a class's page must fetch nothing from outside the server.

axe-core is the npm package ``scripts/install.sh --test`` puts in ``.venv/node``; a test reads
it from disk (:func:`axe_source`) and injects it into the page, so nothing is fetched from the
network.
"""

from __future__ import annotations

import time
from pathlib import Path
from urllib.parse import urlsplit

from conftest import ROOT, Page

__all__ = ["DEEP_JS", "FAILING", "FIGURE_LABELS_JS", "MATH_TABS", "PLOTS_JS", "RUN_AXE_JS", "Offline",
           "axe_problems", "axe_source", "is_local", "open_tab", "tab_titles", "typeset"]

#: Tabs of typeset equations rather than figures: filled once MathJax has typeset them.
MATH_TABS = ("Model", "One step")

#: Schemes that never leave the browser.
_INTERNAL = ("data", "blob", "about")

#: JavaScript: every element of the page, shadow roots included (``deep(document)``).
DEEP_JS = """
function* deep(root) {
  for (const el of root.querySelectorAll('*')) { yield el; if (el.shadowRoot) yield* deep(el.shadowRoot); }
}
"""

#: JavaScript: the plots drawn now (a view of non-zero size): model id, name, box, points per glyph
#: renderer.
PLOTS_JS = """() => { const out = [];
  const walk = (v) => {
    const m = v.model;
    if (m && Array.isArray(m.renderers) && m.x_range !== undefined) {
      const b = v.el.getBoundingClientRect();
      if (v.el.isConnected && b.width > 0 && b.height > 0)
        out.push({id: m.id, name: m.name || '', left: b.left, right: b.right, width: b.width,
                  height: b.height,
                  points: m.renderers.filter(r => r.data_source).map(r => r.data_source.get_length())});
    }
    if (typeof v.children === 'function') for (const c of v.children()) walk(c);
  };
  for (const r of Bokeh.index.roots) walk(r);
  return out; }"""

_TABS_JS = "() => {" + DEEP_JS + """
  const out = [];
  for (const el of deep(document)) if (el.classList.contains('bk-tab')) out.push(el.innerText.trim());
  return out; }"""
_ACTIVE_TAB_JS = "() => {" + DEEP_JS + """
  for (const el of deep(document)) if (el.classList.contains('bk-tab') && el.classList.contains('bk-active'))
    return el.innerText.trim();
  return null; }"""


def is_local(url: str) -> bool:
    """Whether ``url`` stays on this machine's loopback address (or inside the browser)."""
    parts = urlsplit(url)
    return parts.scheme in _INTERNAL or parts.hostname == "127.0.0.1"


class Offline:
    """A browser context (``context_options``: viewport, is_mobile, has_touch...) whose requests
    to any host but 127.0.0.1 are aborted and listed in :attr:`blocked`."""

    def __init__(self, browser, **context_options):
        self.blocked: list[str] = []
        self.ctx = browser.new_context(**context_options)
        self.ctx.route(lambda url: not is_local(url), self._abort)
        self.ctx.route_web_socket(lambda url: not is_local(url), self._close)

    def _abort(self, route) -> None:
        self.blocked.append(route.request.url)
        route.abort()

    def _close(self, ws) -> None:
        self.blocked.append(ws.url)
        ws.close()

    def new_page(self, viewport=None):
        """A page of this context (the context's viewport; ``viewport`` is ignored)."""
        return self.ctx.new_page()

    def open(self, server_url: str) -> Page:
        """The dashboard at ``server_url``, addressed as 127.0.0.1, once its first plots have data."""
        return Page(self, server_url.replace("//localhost:", "//127.0.0.1:"))

    def close(self) -> None:
        self.ctx.close()


def tab_titles(page: Page) -> list[str]:
    """The titles of the dashboard's tabs, in order, as shown (once the header row is laid out:
    the first figures can be drawn a moment before it; bounded, 10 s)."""
    titles: list[str] = []
    for _ in range(50):
        titles = page.pg.evaluate(_TABS_JS)
        if titles:
            break
        page.pg.wait_for_timeout(200)
    return titles


def open_tab(page: Page, title: str, timeout: float = 15.0) -> list[dict]:
    """Open tab ``title`` and wait until it is shown, or ``timeout`` s pass; the plots shown
    (see :data:`PLOTS_JS`).

    Shown: its plots (new plot models, told apart from the last tab's by model id, not by name:
    several tabs have unnamed plots) replace the last tab's, it draws something and every
    dashboard figure it shows (``fig_*``) has data; for a tab of equations (:data:`MATH_TABS`),
    the last tab's plots are gone and MathJax has typeset at least 3 equations of this tab
    (:func:`typeset`: the equations typeset before the click are marked and not counted)."""
    switching = page.pg.evaluate(_ACTIVE_TAB_JS) != title
    before = [p["id"] for p in page.pg.evaluate(PLOTS_JS)]
    page.pg.evaluate(_MARK_MATH_JS)
    page.tab(title)
    deadline = time.time() + timeout
    while True:
        page.pg.wait_for_timeout(200)
        plots = page.pg.evaluate(PLOTS_JS)
        new = not switching or [p["id"] for p in plots] != before
        if title in MATH_TABS:
            shown = not plots and typeset(page) >= 3
        else:
            filled = all(min(p["points"], default=0) > 0 for p in plots if p["name"].startswith("fig_"))
            shown = bool(plots) and new and filled
        if shown or time.time() > deadline:
            page.pg.wait_for_timeout(300)  # let the layout settle
            return page.pg.evaluate(PLOTS_JS)


#: JavaScript: the equations typeset since the marks of ``_MARK_MATH_JS``, 0 while MathJax is still
#: at work (its last step, shortly after it draws an equation, hides the drawing from screen
#: readers in favour of its speech text: ``aria-hidden`` on the svg).
_MATH_JS = ("() => {" + DEEP_JS + """ let n = 0, busy = false;
  for (const el of deep(document)) if (el.tagName === 'MJX-CONTAINER' && !el.dataset.seen) {
    n++; const svg = el.querySelector('svg'); if (svg && !svg.hasAttribute('aria-hidden')) busy = true; }
  return busy ? 0 : n; }""")
_MARK_MATH_JS = ("() => {" + DEEP_JS + """
  for (const el of deep(document)) if (el.tagName === 'MJX-CONTAINER') el.dataset.seen = '1'; }""")


def typeset(page: Page) -> int:
    """How many equations MathJax has typeset in the page since the last :func:`open_tab` began
    (0 while it is still at work on them)."""
    return page.pg.evaluate(_MATH_JS)


AXE = ROOT / ".venv" / "node" / "node_modules" / "axe-core" / "axe.min.js"
#: The impacts that fail a test (axe's scale: minor, moderate, serious, critical).
FAILING = ("serious", "critical")

#: JavaScript: axe-core's violations on the page (after :func:`axe_source` is injected).
RUN_AXE_JS = """async () => {
  const r = await axe.run(document, {resultTypes: ['violations']});
  return r.violations.map(v => ({id: v.id, impact: v.impact, help: v.help,
    nodes: v.nodes.map(n => n.target.flat().slice(-1)[0])}));
}"""

#: JavaScript: the aria-label of every element shown with role "figure" (a figure's text alternative).
FIGURE_LABELS_JS = "() => {" + DEEP_JS + """
  const out = [];
  for (const el of deep(document))
    if (el.getAttribute('role') === 'figure' && el.getBoundingClientRect().width > 0)
      out.push(el.getAttribute('aria-label') || '');
  return out; }"""


def axe_source() -> str:
    """The text of axe-core's browser build (installed by ``scripts/install.sh --test``)."""
    assert Path(AXE).is_file(), f"{AXE} is missing: `bash scripts/install.sh --test` installs it (npm)"
    return AXE.read_text()


def axe_problems(page: Page, title: str, plots: list[dict]) -> list[str]:
    """axe-core's serious and critical violations on the tab shown now (every violation is
    printed), and its figures without a text alternative (``role="figure"`` with an
    ``aria-label`` of more than 40 characters for each dashboard figure ``fig_*`` drawn).
    :func:`axe_source` must be injected into the page first."""
    violations = page.pg.evaluate(RUN_AXE_JS)
    print(f"axe on tab {title!r}:")
    out = []
    for v in violations:
        n = len(v["nodes"])
        print(f"  {v['impact']:9s} {v['id']}: {v['help']} ({n} nodes, e.g. {v['nodes'][:3]})")
        if v["impact"] in FAILING:
            out.append(f"{title}: axe {v['impact']} {v['id']} on {n} nodes, e.g. {v['nodes'][:3]}")
    labels = page.pg.evaluate(FIGURE_LABELS_JS)
    shown = [p["name"] for p in plots if p["name"].startswith("fig_")]
    if len(labels) != len(shown) or not all(len(text) > 40 for text in labels):
        out.append(f"{title}: figures without a text alternative: drawn {shown}, labels {labels}")
    return out
