"""The six mathematics tabs in chromium: every tab fills (math typeset by the bundled MathJax,
figures drawn), no console error, and no request leaves the server (offline page)."""

from __future__ import annotations

import sys
import urllib.parse
from pathlib import Path

import pytest
from support.server import ServerProcess

pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parents[2]
APP = Path(__file__).with_name("math_views_app.py")
TABS = ("Model", "One step", "Gain and covariance", "Innovations", "Consistency", "Smoother")


@pytest.fixture(scope="module")
def math_url():
    panel = Path(sys.executable).with_name("panel")
    with ServerProcess("--liveness", command=(str(panel), "serve", str(APP)), metrics=False,
                       env={"PYTHONPATH": str(ROOT)}, startup_timeout=90) as s:
        yield f"http://localhost:{s.port}/{APP.stem}"


@pytest.mark.parametrize("viewport", [(1440, 900), (390, 844)], ids=["desktop", "phone"])
def test_every_math_tab_fills_offline(browser, math_url, artifacts, viewport):
    pg = browser.new_page(viewport={"width": viewport[0], "height": viewport[1]})
    pg.set_default_timeout(30000)
    errors, hosts = [], set()
    pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.on("request", lambda r: hosts.add(urllib.parse.urlsplit(r.url).hostname)
          if urllib.parse.urlsplit(r.url).scheme not in ("data", "blob") else None)
    pg.goto(math_url, timeout=120000)
    pg.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0", timeout=60000)
    try:
        for i, name in enumerate(TABS):
            pg.locator(".bk-tab", has_text=name).first.click()
            if name in ("Model", "One step"):
                # MathJax has typeset the matrices (its output elements are in the page)
                pg.locator("mjx-container").first.wait_for(state="attached", timeout=30000)
                assert pg.locator("mjx-container").count() >= 5
            else:
                pg.locator("canvas >> visible=true").first.wait_for(state="visible", timeout=30000)
            pg.wait_for_timeout(800)
            pg.screenshot(path=str(artifacts / f"math_{i}_{name.replace(' ', '_')}_{viewport[0]}.png"),
                          full_page=False)
        assert not errors, errors
        assert hosts <= {"localhost", "127.0.0.1"}, hosts
    finally:
        pg.close()
