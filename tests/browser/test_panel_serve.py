"""``panel serve app/dashboard.py``, the first thing a HoloViz user types, serves the full
dashboard: the page opens in chromium, its first run is drawn (the Estimates tab's figures
have data) and a slider change draws a new run."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from conftest import Page
from support.server import ROOT, ServerProcess, free_port, http_get

pytestmark = pytest.mark.browser

PANEL = Path(sys.executable).with_name("panel")


def test_panel_serve_serves_the_full_dashboard(browser):
    port = free_port()
    command = [str(PANEL), "serve", str(ROOT / "app" / "dashboard.py"), "--liveness",
               "--allow-websocket-origin", f"127.0.0.1:{port}"]
    with ServerProcess(command=command, port=port, metrics=False, prepared=None,
                       startup_timeout=120) as server:
        url = f"http://127.0.0.1:{port}/dashboard"
        # Panel runs the script for each session: the first imports the dashboard (and the
        # engine's kernels), which on a loaded machine takes longer than a page load may.
        status, body = http_get(url, timeout=180)
        assert status == 200 and b"bokeh" in body.lower()
        page = Page(browser, url)  # waits for the first run's points
        try:
            before = page.sources()
            assert before["est_x"][0] > 1000, before  # the lab's run: 10,001 steps, downsampled
            assert page.shows("Estimates (Fig. 6-9)")
            page.press("T1 (s)", "ArrowRight")
            page.wait_change("est_b1", before)
            assert not [e for e in page.errors if "favicon" not in e], page.errors
        finally:
            page.close()
        assert server.alive()
