"""What the Lab tab costs: a page that never opens it, its first opening, and a step's figures.

    .venv/bin/python benchmarks/lab.py                  # print the figures
    .venv/bin/python benchmarks/lab.py --write-results  # and rewrite its section of RESULTS.md

1. **A page that does not open the Lab** (in this process, no server): the CPU time
   (``time.process_time``) of a new :class:`app.page.dashboard.Dashboard` with its first run,
   with the Lab tab and without it, alternating, ``--pages`` of each; the difference of the
   medians is what the tab adds to every page (target <= 50 ms).
2. **The Lab's first opening** (same process): the CPU of opening the tab on such a page
   (its build, the first step's figures and their data).
3. **A step's figures** in Debian's chromium against ``inscore dashboard`` (one process, on a
   free port, stopped by its PID): a click on a step's button until every figure of that step
   is on screen with data, two animation frames later (painted): each step of the shipped lab in
   order, each after reading the one before for ``--read`` seconds (its figures were made ahead
   meanwhile), then ``--rounds`` rounds of every step again, then on a new page every second
   step after reading, and on three new pages the last step at once (its figures made on the
   click). Targets: p50 <= 150 ms, p95 <= 300 ms.
"""

from __future__ import annotations

import argparse
import datetime
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # support (tests/support)
sys.path.insert(0, str(ROOT))  # benchmarks.results (RESULTS.md's one writer)

import numpy as np  # noqa: E402
from machine import speed_line  # noqa: E402

SECTION = "The Lab tab (benchmarks/lab.py)"
TARGET_PAGE_MS, TARGET_P50_MS, TARGET_P95_MS = 50.0, 150.0, 300.0
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]

#: Click step button ``i`` of the Lab tab; resolve when ``n`` plots are on screen, not the set
#: shown before the click, each with data in a renderer, two animation frames later: ms.
STEP_JS = """async ([i, n]) => {
  function* deep(root) { for (const el of root.querySelectorAll('*')) { yield el;
    if (el.shadowRoot) yield* deep(el.shadowRoot); } }
  const doc = Bokeh.documents[0];
  const root = Object.values(Bokeh.index)[0];
  const shown = () => [...doc._all_models.values()].filter(m => m.renderers && m.toolbar).filter(m => {
    const v = root.owner.find_one(m);
    return v != null && v.el.isConnected && v.el.getBoundingClientRect().width > 0; });
  const key = (ms) => ms.map(m => m.id).sort().join(',');
  const before = key(shown());
  const button = [...deep(document)].filter(e => e.matches('.lab-steps button'))[i];
  const t0 = performance.now();
  button.click();
  return await new Promise((ok) => {
    const tick = () => {
      const now = shown();
      const full = now.every(m => m.renderers.some(r => r.data_source && r.data_source.get_length() > 0));
      if (now.length === n && key(now) !== before && full)
        requestAnimationFrame(() => requestAnimationFrame(() => ok(performance.now() - t0)));
      else if (performance.now() - t0 > 15000) ok(null);
      else requestAnimationFrame(tick);
    };
    tick();
  });
}"""


def page_cpu(pages: int) -> dict:
    """CPU ms of a new page with and without the Lab tab (medians), and of opening it."""
    from app.page.dashboard import Dashboard
    from app.views.lab import LabView
    from app.views.registry import TABS, make_tabs

    without = tuple(t for t in TABS if t is not LabView)
    Dashboard(), Dashboard(tabs=make_tabs(without))  # imports, caches, the numba kernels
    cost: dict[str, list[float]] = {"with": [], "without": [], "open": []}
    for _ in range(pages):
        for name, tabs in (("with", TABS), ("without", without)):
            t0 = time.process_time()
            d = Dashboard(tabs=make_tabs(tabs))
            cost[name].append(1e3 * (time.process_time() - t0))
        t0 = time.process_time()
        d = Dashboard()
        t1 = time.process_time()
        d.open_tab([v.title for v in d.views].index("Lab"))
        cost["open"].append(1e3 * (time.process_time() - t1))
        del t0
    return {k: statistics.median(v) for k, v in cost.items()}


def _open_lab(browser, url: str, settle_ms: int = 2000):
    pg = browser.new_page(viewport={"width": 1440, "height": 900})
    pg.set_default_timeout(30000)
    pg.goto(url)
    pg.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0")
    pg.get_by_text("Lab", exact=True).click()
    pg.locator(".lab-steps button").first.wait_for()
    pg.wait_for_timeout(settle_ms)
    return pg


def _visit(pg, steps, i: int, read_s: float, into: list[float]) -> None:
    pg.wait_for_timeout(1000 * read_s)  # the student reads the step shown before going on
    ms = pg.evaluate(STEP_JS, [i, len(steps[i].figures)])
    if ms is None:
        print(f"step {i + 1}: its figures did not appear within 15 s", flush=True)
    else:
        into.append(ms)


def step_latency(url: str, rounds: int, read_s: float) -> dict[str, list[float]]:
    """ms from a step's click to its figures painted: going on to the next step after reading
    the one shown for ``read_s`` (made ahead meanwhile), each step again (``rounds`` rounds, a
    click every 150 ms), a step jumped to (two on, after reading), the last step at once on a
    new page (nothing made ahead yet), and for comparison in the same run, a tab of figures
    opened again (Truth, Estimates: built before)."""
    from dashboard_latency import TAB_JS
    from playwright.sync_api import sync_playwright

    import inscore.lab as L

    steps = L.default_lab().steps
    out: dict[str, list[float]] = {"next": [], "again": [], "jump": [], "cold": [], "tabs": []}
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        pg = _open_lab(browser, url)
        for i in range(1, len(steps)):  # each step's first visit, in order
            _visit(pg, steps, i, read_s, out["next"])
        for _ in range(rounds):
            for i in [*range(len(steps) - 1), len(steps) - 1]:
                _visit(pg, steps, i, 0.15, out["again"])
        titles = pg.evaluate("() => [...Bokeh.documents[0]._all_models.values()].find(m => m.tabs "
                             "!== undefined && m.active !== undefined).tabs.map(t => t.title)")
        index = {t: i for i, t in enumerate(titles)}
        for title in ("Truth and sensors (Fig. 1-5)", "Estimates (Fig. 6-9)"):  # built: first visits
            pg.evaluate(TAB_JS, index[title])
        for _ in range(rounds * 3):
            for title in ("Truth and sensors (Fig. 1-5)", "Estimates (Fig. 6-9)"):
                pg.wait_for_timeout(150)
                r = pg.evaluate(TAB_JS, index[title])
                if r is not None:
                    out["tabs"].append(r[1])
        pg.close()
        pg = _open_lab(browser, url)  # a new page: jumps two steps on, after reading
        for i in range(2, len(steps), 2):
            _visit(pg, steps, i, read_s, out["jump"])
        pg.close()
        for _ in range(3):  # a new page each: the last step at once (nothing made ahead yet)
            pg = _open_lab(browser, url, settle_ms=0)
            _visit(pg, steps, len(steps) - 1, 0.0, out["cold"])
            pg.close()
        browser.close()
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pages", type=int, default=15, help="pages of each kind (default 15)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of every step again (default 3)")
    ap.add_argument("--read", type=float, default=2.0,
                    help="seconds a student reads a step before going on (default 2)")
    ap.add_argument("--write-results", action="store_true", help="rewrite its section of RESULTS.md")
    a = ap.parse_args(argv)
    machine = speed_line()
    print(machine, flush=True)
    cpu = page_cpu(a.pages)
    added = cpu["with"] - cpu["without"]
    lines = [f"- a new page with its first run, CPU median of {a.pages}: {cpu['with']:.0f} ms with the Lab "
             f"tab, {cpu['without']:.0f} ms without: the tab adds {added:+.1f} ms to a page that never "
             f"opens it (target <= {TARGET_PAGE_MS:g} ms)",
             f"- opening the Lab tab on such a page (its build, the first step's figures and data): "
             f"{cpu['open']:.0f} ms CPU (median)"]
    print("\n".join(lines), flush=True)
    from support.server import ONE_PROCESS, ServerProcess

    with ServerProcess(*ONE_PROCESS, metrics=False, prepared=None, startup_timeout=120) as s:
        got = step_latency(f"http://127.0.0.1:{s.port}/", a.rounds, a.read)
    for name, xs in ((f"going on to the next step's first visit after reading {a.read:g} s", got["next"]),
                     (f"each step again ({a.rounds} rounds)", got["again"]),
                     (f"a step jumped to, two on, after reading {a.read:g} s", got["jump"]),
                     ("the last step at once on opening the Lab (made on the click)", got["cold"]),
                     ("for comparison, a tab of figures opened again (Truth, Estimates)", got["tabs"])):
        if xs:
            lines.append(f"- a step's figures painted, {name} (n={len(xs)}): "
                         f"p50 {np.percentile(xs, 50):.0f} ms, p95 {np.percentile(xs, 95):.0f} ms, "
                         f"max {max(xs):.0f} ms "
                         f"(targets p50 <= {TARGET_P50_MS:g}, p95 <= {TARGET_P95_MS:g} ms)")
    print("\n".join(lines[2:]), flush=True)
    if a.write_results:
        from benchmarks.results import write_section

        write_section(SECTION, [f"- date: {datetime.date.today().isoformat()}", f"- {machine}",
                                "- chromium and the server (one process) on the same machine", *lines])
        print("wrote its section of benchmarks/RESULTS.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
