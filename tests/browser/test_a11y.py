"""Accessibility (WCAG 2.1 AA) of the served dashboard, checked by axe-core in chromium.

The dashboard's own check runs where its tabs are opened anyway: the laptop case of
``test_viewports.py::test_every_tab_fits_the_screen_and_is_filled`` runs axe-core on every tab
at 1440x900 (serious and critical violations fail it, and every figure needs its text
alternative), and ``test_smooth_overlay_browser.py`` on the overlay's tabs on a laptop and a
phone. This module checks the two tools those tests rely on: the guard that keeps the page
offline (:class:`offline.Offline`) and axe-core itself (:func:`offline.axe_problems`).
"""

from __future__ import annotations

import pytest
from offline import Offline, axe_problems, axe_source

pytestmark = pytest.mark.browser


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


class _Bare:
    """A page with no dashboard, for :func:`axe_problems` (which reads ``.pg``)."""

    def __init__(self, pg):
        self.pg = pg


def test_axe_reports_the_faults_the_dashboard_had_and_passes_their_fixes(browser):
    """The three rule breaches axe found on the first dashboard (a slider without a name, a
    button without text, an input without a label) and an unlabelled figure fail the check;
    the same elements with names pass it."""
    net = Offline(browser)
    try:
        pg = net.new_page()
        bad = ('<main><h1>t</h1><div role="slider" tabindex="0" aria-valuenow="1"></div>'
               '<button></button><input type="range"><div role="figure"></div></main>')
        good = ('<main><h1>t</h1><div role="slider" tabindex="0" aria-valuenow="1" aria-label="T1"></div>'
                '<button>Run</button><label>h <input type="range"></label>'
                '<div role="figure" aria-label="Position: the true x as a solid black line, 0 to 5 m"></div>'
                '</main>')
        found = {}
        for name, html in (("bad", bad), ("good", good)):
            pg.set_content(f'<!doctype html><html lang="en"><head><title>t</title></head>'
                           f'<body>{html}</body></html>')
            pg.add_script_tag(content=axe_source())
            found[name] = axe_problems(_Bare(pg), name, [{"name": "fig_x"}])
        text = " ".join(found["bad"])
        for rule in ("aria-input-field-name", "button-name", "label", "text alternative"):
            assert rule in text, (rule, found["bad"])
        assert found["good"] == []
        assert net.blocked == []
    finally:
        net.close()
