"""Take the documentation's screenshots from a real served dashboard.

    .venv/bin/python scripts/screenshots.py            # every tab, into docs/_static/
    .venv/bin/python scripts/screenshots.py estimates  # only the tabs whose file name is given

It starts ``inscore dashboard`` on a free loopback port (one process, no prepared pages; the
tests' :class:`support.server.ServerProcess`), opens the page in Debian's chromium through
Playwright, and writes ``docs/_static/dashboard.png`` (the page as it opens, the README's
picture) and one ``docs/_static/tabs/<name>.png`` per tab of :data:`app.views.registry.TABS`
(the student's guide), then stops the server by its PID. Run it again after a change of the
page's look and commit the PNGs.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from support.server import ONE_PROCESS, ServerProcess  # noqa: E402

from app.views.registry import TABS  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
STATIC = ROOT / "docs" / "_static"
VIEWPORT = {"width": 1400, "height": 900}
#: JavaScript: true once the first tab's estimate has points (the page has made its first run).
ESTIMATES_DRAWN_JS = """() => [...Bokeh.documents[0]._all_models.values()].some(
  m => m.name === 'src_est_x' && m.data.t.length > 0)"""
#: Seconds a tab is given to compute and draw after its header is clicked.
SETTLE_S = 4.0


def tab_file(title: str) -> str:
    """The file name of a tab's screenshot: its title's first word(s), lower case, e.g.
    ``"Estimates (Fig. 6-9)"`` -> ``estimates``, ``"One step"`` -> ``one-step``."""
    words = re.sub(r"\(.*?\)", "", title).strip().lower()
    return re.sub(r"[^a-z0-9]+", "-", words).strip("-")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("only", nargs="*", help="tab file names to take (default: all)")
    ns = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    (STATIC / "tabs").mkdir(parents=True, exist_ok=True)
    with ServerProcess(*ONE_PROCESS, metrics=False, startup_timeout=120) as server, \
            sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport=VIEWPORT)
        page.set_default_timeout(30000)
        page.goto(server.url)
        page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0", timeout=60000)
        page.wait_for_function(ESTIMATES_DRAWN_JS, timeout=60000)
        time.sleep(SETTLE_S)
        if not ns.only or "dashboard" in ns.only:
            page.screenshot(path=str(STATIC / "dashboard.png"))
            print("wrote", (STATIC / "dashboard.png").relative_to(ROOT))
        for cls in TABS:
            name = tab_file(cls.title)
            if ns.only and name not in ns.only:
                continue
            page.get_by_text(cls.title, exact=True).click()
            time.sleep(SETTLE_S)
            path = STATIC / "tabs" / f"{name}.png"
            page.screenshot(path=str(path))
            print("wrote", path.relative_to(ROOT))
        browser.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
