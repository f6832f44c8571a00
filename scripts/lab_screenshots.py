"""Screenshots of the Lab tab: three steps of the shipped lab on a laptop and a phone.

    .venv/bin/python scripts/lab_screenshots.py                 # into artifacts/lab-screenshots/
    .venv/bin/python scripts/lab_screenshots.py --out DIR --url http://localhost:5006/

Serves the dashboard (``inscore dashboard``, one process, on a free port; stopped by its PID)
unless ``--url`` names one, opens Debian's chromium at 1440x900 and at 390x844 (a phone: touch,
mobile viewport), opens the Lab tab, and for steps 1, 4 and 6 presses "Set up this step", waits
for its figures and writes ``lab_<step>_<width>x<height>.png`` (what the screen shows first:
the top of the page on a laptop, the step list at the top on a phone, where the tab opens)
and ``..._full.png`` (the whole page). Prints the files written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
SIZES = ((1440, 900, False), (390, 844, True))
STEPS = (0, 3, 5)  # Task 1, Task 4, the outage


def shoot(url: str, out: Path) -> list[Path]:
    """Write the screenshots into ``out``; the files written."""
    from playwright.sync_api import sync_playwright

    import inscore.lab as L

    lab = L.default_lab()
    written = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        for w, h, mobile in SIZES:
            ctx = browser.new_context(viewport={"width": w, "height": h}, is_mobile=mobile, has_touch=mobile)
            pg = ctx.new_page()
            pg.set_default_timeout(30000)
            pg.goto(url)
            pg.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0")
            pg.get_by_text("Lab", exact=True).click()
            pg.locator(".lab-steps button").first.wait_for()
            for i in STEPS:
                step = lab.steps[i]
                pg.locator(".lab-steps button").nth(i).click()
                pg.get_by_role("button", name="Set up this step").click()
                pg.locator(".lab-run").filter(has_text="Your run: this step's setup.").wait_for()
                pg.wait_for_timeout(1500)  # the figures drawn
                if mobile:  # where the tab opens on a phone: its step list at the top
                    pg.locator(".lab-steps").evaluate("e => e.scrollIntoView({block: 'start'})")
                else:
                    pg.evaluate("() => window.scrollTo(0, 0)")
                first = out / f"lab_{step.id}_{w}x{h}.png"
                pg.screenshot(path=str(first))
                full = out / f"lab_{step.id}_{w}x{h}_full.png"
                pg.screenshot(path=str(full), full_page=True)
                written += [first, full]
            ctx.close()
        browser.close()
    return written


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "artifacts" / "lab-screenshots")
    ap.add_argument("--url", default="", help="a dashboard already served (default: serve one)")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    if a.url:
        files = shoot(a.url, a.out)
    else:
        from support.server import ONE_PROCESS, ServerProcess

        with ServerProcess(*ONE_PROCESS, metrics=False, prepared=None, startup_timeout=120) as s:
            files = shoot(f"http://localhost:{s.port}/", a.out)
    print("\n".join(str(f) for f in files))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
