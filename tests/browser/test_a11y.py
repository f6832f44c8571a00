"""Accessibility (WCAG 2.1 AA) of the served dashboard, checked by axe-core in chromium.

axe-core is the npm package ``scripts/install.sh --test`` puts in ``.venv/node``; the test reads
it from disk and injects it into the page, so nothing is fetched from the network (and the
page itself may reach nothing but the server: :class:`offline.Offline`).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import ROOT
from offline import DEEP_JS, Offline, open_tab, tab_titles

pytestmark = pytest.mark.browser

AXE = ROOT / ".venv" / "node" / "node_modules" / "axe-core" / "axe.min.js"
#: The impacts that fail the test (axe's scale: minor, moderate, serious, critical).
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


def test_no_serious_or_critical_axe_violation_on_any_tab_and_nothing_fetched_from_outside(
        browser, server_url):
    net = Offline(browser, viewport={"width": 1440, "height": 900})
    try:
        page = net.open(server_url)
        page.pg.add_script_tag(content=axe_source())
        assert page.pg.evaluate("() => typeof axe.run") == "function"
        titles = tab_titles(page)
        assert len(titles) >= 6, titles  # five figure tabs and Explore
        found: dict[str, list[dict]] = {}
        unlabelled = []
        for title in titles:
            plots = open_tab(page, title)
            found[title] = page.pg.evaluate(RUN_AXE_JS)
            labels = page.pg.evaluate(FIGURE_LABELS_JS)
            shown = [p["name"] for p in plots if p["name"].startswith("fig_")]
            if len(labels) != len(shown) or not all(len(text) > 40 for text in labels):
                unlabelled.append((title, shown, labels))
        bad = {}
        for title, violations in found.items():
            print(f"axe on tab {title!r}:")
            for v in violations:
                n = len(v["nodes"])
                print(f"  {v['impact']:9s} {v['id']}: {v['help']} ({n} nodes, e.g. {v['nodes'][:3]})")
            bad[title] = [(v["id"], v["impact"], len(v["nodes"]))
                          for v in violations if v["impact"] in FAILING]
        assert net.blocked == [], f"requests to other hosts: {net.blocked}"
        assert page.errors == []
        assert unlabelled == [], f"figures without a text alternative: {unlabelled}"
        assert all(not b for b in bad.values()), f"serious/critical axe violations per tab: {bad}"
    finally:
        net.close()


def test_the_guard_aborts_and_records_requests_to_other_hosts(browser):
    net = Offline(browser)
    try:
        pg = net.new_page()
        pg.set_content("<p>guard</p>")
        outcome = pg.evaluate("""async () => {
          let fetched = 'loaded';
          try { await fetch('http://198.51.100.7/x.js'); } catch (e) { fetched = 'aborted'; }
          const closed = await new Promise(ok => { const ws = new WebSocket('ws://198.51.100.7/ws');
            ws.onopen = () => ok('open'); ws.onclose = () => ok('closed'); });
          return [fetched, closed]; }""")
        assert outcome == ["aborted", "closed"]
        assert net.blocked == ["http://198.51.100.7/x.js", "ws://198.51.100.7/ws"]
    finally:
        net.close()
