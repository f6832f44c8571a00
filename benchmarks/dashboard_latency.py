"""Dashboard latency in a real browser: ``python benchmarks/dashboard_latency.py``.

Starts ``inscore dashboard`` on a free port, opens headless chromium, and for the lab
scenario and a 1e6-step scenario (duration 1000 s, h = 1 ms):

* page load to idle: from navigation until the first plot has data and has painted;
* 20 slider moves (T1, released: the sidebar component's ``T1`` set on its model, what the
  page's range input does on release): change-to-new-data (the ``ColumnDataSource`` of the
  position estimate receives new data in the browser) and change-to-painted (two animation
  frames later), p50 and p95. (A run sends only the sources that changed: a move of the angle
  channel alone -- q3, q4, T2 -- leaves the position estimate as it was, so T1 is the move timed.)

The sidebar skips Panel's change debounce (it sends once per release). Targets (2 cores, server and
browser sharing them): lab p50 <= 150 ms, p95 <= 300 ms; 1e6 steps p95 <= 500 ms; first
render <= 3 s. Options: ``--moves N`` (default 20); ``--tabs ROUNDS``: also the latency of opening
a tab of figures again (its content built on the first visit; Panel's dynamic tabs send it again);
``--repo DIR``: serve another checkout, for before/after in one session; ``--smooth``: the same
with the RTS smoother overlay on (``?smooth=1``: the smoother runs for every move and its series
are sent with the estimates'), and the latency of switching the overlay on (the first time: its
figure models are made; then shown again in place) and off, until the page has painted it;
``--each-tab``: the T1 move with each tab open in turn (Explore aside: a move draws nothing
there), done when the move's patch is applied (a tab of equations is typeset then), with the
targets of the mathematics and smoother views (the lab's p50 <= 150 ms, p95 <= 300 ms for the
tab open). ``--bokehjs``: only what each patch of ``app/server/internals/bokehjs.js`` buys, in one
run, one server and one browser: pages with every patch, with every patch again (the control)
and without each patch (the page's ``window.inscoreApply`` list filtered by an init script) take
turns for ``--rounds`` rounds (default 6); each page's main-thread CPU is timed in the lab's moves, each tab
opened the first time and again, the smoother overlay switched on, and moves on the Model tab.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import numpy as np
from machine import speed_line
from support.server import ServerProcess

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]

MOVE_JS = """async ([name, value]) => {
  const doc = Bokeh.documents[0];
  const models = [...doc._all_models.values()];
  const side = models.find(m => m.properties && m.properties.spec !== undefined && m.properties[name]);
  const src = models.find(m => m.name === 'src_est_x');
  return await new Promise((resolve) => {
    let t0 = 0;
    const onData = () => {
      const t1 = performance.now();
      src.properties.data.change.disconnect(onData);
      requestAnimationFrame(() => requestAnimationFrame(() => resolve([t1 - t0, performance.now() - t0])));
    };
    src.properties.data.change.connect(onData);
    t0 = performance.now();
    side[name] = value;
  });
}"""

READY_JS = """() => new Promise((resolve) => {
  const check = () => {
    const docs = (window.Bokeh && Bokeh.documents) || [];
    if (docs.length) {
      const src = [...docs[0]._all_models.values()].find(m => m.name === 'src_est_x');
      if (src && src.data.t && src.data.t.length > 0 && document.querySelectorAll) {
        requestAnimationFrame(() => requestAnimationFrame(() => resolve(performance.now())));
        return;
      }
    }
    setTimeout(check, 10);
  };
  check();
})"""


#: JavaScript (a statement): ``untilPainted(t0, done, limit)`` polls ``done()`` every ms and resolves
#: [ms from ``t0`` to done, ms to painted (two animation frames later)], or null after ``limit`` ms.
UNTIL_PAINTED_JS = """const untilPainted = (t0, done, limit) => new Promise((resolve) => {
  const poll = () => {
    if (performance.now() - t0 > limit) { resolve(null); return; }
    if (!done()) { setTimeout(poll, 1); return; }
    const t1 = performance.now();
    requestAnimationFrame(() => requestAnimationFrame(() => resolve([t1 - t0, performance.now() - t0])));
  };
  poll();
});"""


#: Set the sidebar's ``smooth``; resolve after the overlay's position source has data (or, off,
#: its renderer is hidden) and two animation frames: [ms to the change, ms to painted].
TOGGLE_JS = """async (on) => {
""" + UNTIL_PAINTED_JS + """
  const doc = Bokeh.documents[0];
  const side = [...doc._all_models.values()].find(m => m.properties && m.properties.spec !== undefined
                                                 && m.properties.smooth);
  const done = () => { for (const m of doc._all_models.values())
    if (m.glyph !== undefined && m.data_source && m.data_source.name === 'src_smooth_x')
      return on ? m.visible && m.data_source.get_length() > 0 : !m.visible;
    return false; };
  const t0 = performance.now();
  side.smooth = on;
  return await untilPainted(t0, done, Infinity);
}"""


def toggles(browser, url: str, times: int) -> None:
    """Print the latency of switching the smoother overlay on (first: models made) and off."""
    page = browser.new_page(viewport={"width": 1500, "height": 1000})
    page.goto(url)
    page.evaluate(READY_JS)
    page.wait_for_timeout(500)
    rows = []
    for i in range(times):
        on = page.evaluate(TOGGLE_JS, True)
        page.wait_for_timeout(200)
        off = page.evaluate(TOGGLE_JS, False)
        page.wait_for_timeout(200)
        rows.append((on[1], off[1]))
        if i == 0:
            print(f"smoother overlay, first switch on (models made): painted {on[1]:6.0f} ms", flush=True)
    rest = np.array(rows[1:]) if len(rows) > 1 else np.array(rows)
    print(f"smoother overlay, switched again: on p50 {np.percentile(rest[:, 0], 50):6.0f} ms "
          f"p95 {np.percentile(rest[:, 0], 95):6.0f} ms | off p50 {np.percentile(rest[:, 1], 50):6.0f} ms "
          f"p95 {np.percentile(rest[:, 1], 95):6.0f} ms", flush=True)
    page.close()


#: Open tab ``i`` (the Tabs model's ``active``); resolve when a dashboard figure (``fig_*``) that
#: had no view on the page before has one, with data in every renderer, two animation frames
#: later: [ms to the data, ms to painted]; null for a tab without such figures (equations, Explore).
TAB_JS = """async (i) => {
""" + UNTIL_PAINTED_JS + """
  const doc = Bokeh.documents[0];
  const root = Object.values(Bokeh.index)[0];
  const all = () => [...doc._all_models.values()];
  const tabs = all().find(m => m.tabs !== undefined && m.active !== undefined);
  const drawn = () => all().filter(m => m.name && m.name.startsWith('fig_') && m.renderers).filter(m => {
    const v = root.owner.find_one(m); return v != null && v.el.isConnected; });
  const before = new Set(drawn().map(m => m.id));
  const t0 = performance.now();
  tabs.active = i;
  const shown = () => {
    const figs = drawn().filter(m => !before.has(m.id));
    return figs.length > 0
      && figs.every(f => f.renderers.every(r => !r.data_source || r.data_source.get_length() > 0));
  };
  return await untilPainted(t0, shown, 15000);
}"""


def tab_switches(browser, url: str, rounds: int) -> tuple[float, float]:
    """Print the latency of opening each tab of figures again (its content built before: what a
    student waits for going back and forth), p50 and p95 over ``rounds`` rounds of every tab."""
    page = browser.new_page(viewport={"width": 1500, "height": 1000})
    page.goto(url)
    page.evaluate(READY_JS)
    n = page.evaluate("() => [...Bokeh.documents[0]._all_models.values()].find(m => m.tabs !== undefined "
                      "&& m.active !== undefined).tabs.length")
    order = [*range(1, n), 0]
    figures = [i for i in order if page.evaluate(TAB_JS, i) is not None]  # first visits: built
    rows = []
    for _ in range(rounds):
        for i in figures:
            page.wait_for_timeout(100)
            r = page.evaluate(TAB_JS, i)
            if r is not None:
                rows.append(r)
    page.close()
    paint = np.array([r[1] for r in rows])
    print(f"a tab of figures opened again ({len(figures)} tabs x {rounds}): painted p50 "
          f"{np.percentile(paint, 50):6.0f} ms p95 {np.percentile(paint, 95):6.0f} ms", flush=True)
    return float(np.percentile(paint, 50)), float(np.percentile(paint, 95))


#: Move slider ``name`` to ``value`` on whatever tab is open; resolve at the first patch applied that
#: changes a model other than the sidebar (its own echo), two animation frames later:
#: [ms to that patch applied, ms to painted]. (A tab of equations typesets while the patch is applied.)
PATCH_MOVE_JS = """async ([name, value]) => {
  const doc = Bokeh.documents[0];
  const side = [...doc._all_models.values()].find(m => m.properties && m.properties.spec !== undefined
                                                 && m.properties[name]);
  const apply = doc.apply_json_patch;
  let t0 = 0;
  const result = new Promise((resolve) => {
    doc.apply_json_patch = function (patch, buffers) {
      const out = apply.call(this, patch, buffers);
      const other = patch.events.some((e) => e.model == null || doc._all_models.get(e.model.id) !== side);
      if (other) {
        const t1 = performance.now();
        doc.apply_json_patch = apply;
        requestAnimationFrame(() => requestAnimationFrame(() => resolve([t1 - t0, performance.now() - t0])));
      }
      return out;
    };
  });
  t0 = performance.now();
  side[name] = value;
  return await result;
}"""

#: JavaScript (an expression): the dashboard's Tabs model.
TABS_MODEL = ("[...Bokeh.documents[0]._all_models.values()]"
              ".find(m => m.tabs !== undefined && m.active !== undefined)")
#: Tabs whose content a T1 move does not change (no run is drawn there).
STILL_TABS = ("Explore",)
#: The mathematics and smoother tabs, which keep the lab's change-to-painted targets when open.
NEW_VIEWS = ("Model", "One step", "Gain and covariance", "Innovations", "Consistency", "Smoother")


def each_tab(browser, url: str, moves: int) -> dict:
    """Print the T1 move's latency with each tab open (a new page per tab, the tab opened and
    drawn, one move unmeasured); ``{title: (painted p50, painted p95)}``."""
    page = browser.new_page(viewport={"width": 1500, "height": 1000})
    page.goto(url)
    page.evaluate(READY_JS)
    titles = page.evaluate(f"() => {TABS_MODEL}.tabs.map(t => t.title)")
    page.close()
    out = {}
    for i, title in enumerate(titles):
        if title in STILL_TABS:
            continue
        page = browser.new_page(viewport={"width": 1500, "height": 1000})
        page.goto(url)
        page.evaluate(READY_JS)
        page.evaluate(f"(i) => {{ {TABS_MODEL}.active = i; }}", i)
        page.wait_for_timeout(3000)  # its content built and drawn (MathJax loaded for equations)
        page.evaluate(PATCH_MOVE_JS, ["T1", 0.35])
        rows = []
        for v in np.linspace(0.3, 3.0, moves):
            page.wait_for_timeout(100)
            rows.append(page.evaluate(PATCH_MOVE_JS, ["T1", round(float(v), 4)]))
        page.close()
        r = np.array(rows)
        out[title] = (np.percentile(r[:, 1], 50), np.percentile(r[:, 1], 95))
        print(f"tab {title[:30]:<30} T1 move: patch applied p50 {np.percentile(r[:, 0], 50):6.0f} ms p95 "
              f"{np.percentile(r[:, 0], 95):6.0f} ms | change-to-painted p50 {out[title][0]:6.0f} ms "
              f"p95 {out[title][1]:6.0f} ms", flush=True)
    return out


def _task_clock(page):
    """A function answering the page's main-thread task time so far, in ms."""
    cdp = page.context.new_cdp_session(page)
    cdp.send("Performance.enable")
    return lambda: 1e3 * next(m["value"] for m in cdp.send("Performance.getMetrics")["metrics"]
                              if m["name"] == "TaskDuration")


def measure(browser, url: str, moves: int, label: str) -> dict:
    """Load time and the latencies of ``moves`` slider releases for one scenario."""
    page = browser.new_page(viewport={"width": 1500, "height": 1000})
    t0 = time.perf_counter()
    page.goto(url)
    page.evaluate(READY_JS)
    load = time.perf_counter() - t0
    page.wait_for_timeout(500)
    values = np.linspace(0.3, 3.0, moves)
    data, paint = [], []
    clock = _task_clock(page)  # the page's main-thread task time: its CPU
    task0 = clock()
    for v in values:
        d, p = page.evaluate(MOVE_JS, ["T1", round(float(v), 4)])
        data.append(d)
        paint.append(p)
        page.wait_for_timeout(100)
    cpu_ms = (clock() - task0) / max(1, moves)
    page.close()
    data, paint = np.array(data), np.array(paint)
    out = {"label": label, "load_s": load, "cpu_ms": cpu_ms,
           "data_p50": np.percentile(data, 50), "data_p95": np.percentile(data, 95),
           "paint_p50": np.percentile(paint, 50), "paint_p95": np.percentile(paint, 95)}
    print(f"{label:<34} page load to idle {load:6.2f} s | change-to-new-data p50 {out['data_p50']:6.0f} ms "
          f"p95 {out['data_p95']:6.0f} ms | change-to-painted p50 {out['paint_p50']:6.0f} ms "
          f"p95 {out['paint_p95']:6.0f} ms", flush=True)
    return out


#: A patch is kept when it buys this much (and more than the control differs by chance).
WORTH = 0.10
#: The control row: every patch again, on pages of its own (the run's noise).
CONTROL = "(none: every patch again)"

#: What each page of ``--bokehjs`` does, each timed as the page's main-thread CPU (CDP
#: ``TaskDuration``): the lab's T1 moves on the first tab (per move), each tab of figures opened
#: the first time (per tab: its views built and laid out), then again twice (per tab), the
#: smoother overlay switched on the first time (its renderers added to every figure of the tab),
#: and T1 moves with the Model tab open (per move: its equations sent again).
SCENES = ("T1 move", "tab opened first", "tab opened again", "overlay on", "T1 move, Model tab")


def _without(page, patch: str | None) -> None:
    """Leave ``patch`` (``bokehjs.<name>``) out of the list the page's script sets
    (``window.inscoreApply``): the same server and HTML, the patch not made."""
    if patch is None:
        return
    name = json.dumps(patch.removeprefix("bokehjs."))
    page.add_init_script(f"""{{
  let names;
  Object.defineProperty(window, "inscoreApply", {{configurable: true, get: () => names,
                        set: (v) => {{ names = v.filter((n) => n !== {name}); }}}});
}}""")


def _one_page(browser, base: str, patch: str | None, moves: int, figures: list | None) -> dict:
    """Open a dashboard page without ``patch`` (None: with every patch), do :data:`SCENES` with
    the tabs of figures ``figures`` (indices; None: find them, a warm-up) and answer each scene's
    CPU (ms, median per move or per tab), the T1 moves' painted p95 and the tabs."""
    page = browser.new_page(viewport={"width": 1500, "height": 1000})
    _without(page, patch)
    page.goto(base)
    page.evaluate(READY_JS)
    made = page.evaluate("() => window.inscorePatched.length")
    page.wait_for_timeout(500)
    clock = _task_clock(page)
    out: dict = {s: [] for s in SCENES}
    paint = []
    for v in np.linspace(0.3, 3.0, moves):
        t = clock()
        paint.append(page.evaluate(MOVE_JS, ["T1", round(float(v), 4)])[1])
        out["T1 move"].append(clock() - t)
        page.wait_for_timeout(100)
    titles = page.evaluate(f"() => {TABS_MODEL}.tabs.map(t => t.title)")
    if figures is None:  # (the warm-up page: find the tabs that show figures with data)
        figures = []
        for i in [*range(1, len(titles)), 0]:
            if page.evaluate(TAB_JS, i) is not None:
                figures.append(i)
    else:
        for i in figures:
            t = clock()
            if page.evaluate(TAB_JS, i) is None:
                raise RuntimeError(f"the tab {titles[i]!r} showed no figure with data in 15 s")
            out["tab opened first"].append(clock() - t)
            page.wait_for_timeout(100)
    for i in figures * 2:
        t = clock()
        page.evaluate(TAB_JS, i)
        out["tab opened again"].append(clock() - t)
        page.wait_for_timeout(100)
    t = clock()
    page.evaluate(TOGGLE_JS, True)
    out["overlay on"].append(clock() - t)
    page.evaluate(f"(i) => {{ {TABS_MODEL}.active = i; }}", titles.index("Model"))
    page.wait_for_timeout(3000)  # the Model tab built and typeset (MathJax loaded)
    page.evaluate(PATCH_MOVE_JS, ["T1", 0.35])
    for v in np.linspace(0.3, 3.0, max(3, moves // 2)):
        page.wait_for_timeout(100)
        t = clock()
        page.evaluate(PATCH_MOVE_JS, ["T1", round(float(v), 4)])
        out["T1 move, Model tab"].append(clock() - t)
    page.close()
    got = {s: float(np.median(v)) if v else float("nan") for s, v in out.items()}
    got["painted p95"] = float(np.percentile(paint, 95))
    got["patches made"] = made
    got["figures"] = figures
    return got


def bokehjs_table(ns) -> int:
    """Print, for every BokehJS patch, the page's main-thread CPU in each of :data:`SCENES` with
    and without it, and the T1 moves' change-to-painted p95. One server and one browser: pages
    with every patch, with every patch again (the control) and without each patch (:func:`_without`)
    take turns, ``--rounds`` rounds, and the
    figures are medians over the rounds. A patch is kept when it buys at least :data:`WORTH` of
    one scene's CPU and more than the control differs from every patch in any scene (a patch's
    share is its largest over the scenes, so the bar is the control's largest too)."""
    from playwright.sync_api import sync_playwright

    sys.path.insert(0, str(ROOT))
    from app.server.internals import BOKEHJS_PATCHES

    print(speed_line(), flush=True)
    variants = (None, CONTROL, *BOKEHJS_PATCHES)
    rows: dict = {v: [] for v in variants}
    with ServerProcess(repo=ns.repo, metrics=False, prepared=None, startup_timeout=120) as server, \
            sync_playwright() as p:
        base = f"http://localhost:{server.port}/"
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS)
        figures = _one_page(browser, base, None, 2, None)["figures"]  # (warm-up: caches, tabs)
        for r in range(ns.rounds):
            order = variants[r % len(variants):] + variants[:r % len(variants)]
            for v in order:
                got = _one_page(browser, base, v if v in BOKEHJS_PATCHES else None, ns.moves, figures)
                rows[v].append(got)
                print(f"round {r + 1}: {v or 'every patch'}: " + ", ".join(
                    f"{k} {got[k]:.0f} ms" for k in (*SCENES, "painted p95")), flush=True)
        browser.close()
    keys = (*SCENES, "painted p95")
    med = {v: {k: float(np.median([g[k] for g in rows[v]])) for k in keys} for v in variants}
    w = med[None]
    made = {v: {g["patches made"] for g in rows[v]} for v in variants}
    every = made[None]
    if len(every) != 1 or any(made[v] != {min(every) - 1} for v in BOKEHJS_PATCHES):
        raise RuntimeError(f"patches made per page: {made}; each page without one must make one fewer")
    noise = {k: abs(w[k] - med[CONTROL][k]) / max(w[k], med[CONTROL][k]) for k in SCENES}
    bar = max(WORTH, *noise.values())

    def buys(v):  # the scene where leaving the patch out costs most CPU, and that share
        return max(((med[v][k] - w[k]) / med[v][k], k) for k in SCENES)

    print(f"\nmedians of {ns.rounds} rounds; each cell: main-thread CPU with every patch / without "
          f"this one (ms); patches made on a page: {min(every)}, without one {min(every) - 1}")
    print("\n| BokehJS patch (with / without) | " + " | ".join(
        f"{k} (ms)" if k in SCENES else "T1 move painted p95 (ms)" for k in keys)
        + " | buys | verdict |\n|---|" + "---|" * (len(keys) + 2))
    for v in (CONTROL, *BOKEHJS_PATCHES):
        cells = " | ".join(f"{w[k]:.0f} / {med[v][k]:.0f}" for k in keys)
        if v == CONTROL:
            worst = max(SCENES, key=noise.get)
            print(f"| {v} | {cells} | {100 * noise[worst]:.0f} % ({worst}) | the noise of this run |")
            continue
        share, scene = buys(v)
        verdict = "keep" if share >= bar else f"drop (< {100 * bar:.0f} %)"
        print(f"| {v} | {cells} | {100 * share:.0f} % ({scene}) | {verdict} |")
    print(speed_line())
    return 0


def main(argv=None) -> int:
    """Run the benchmark and print the figures against the targets."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moves", type=int, default=20)
    ap.add_argument("--smooth", action="store_true", help="also with the smoother overlay on")
    ap.add_argument("--tabs", type=int, default=0, metavar="ROUNDS",
                    help="also open every tab of figures again ROUNDS times (tab switch latency)")
    ap.add_argument("--each-tab", action="store_true",
                    help="also the T1 move's latency with each tab open (the new views' targets)")
    ap.add_argument("--repo", type=Path, default=None,
                    help="serve another checkout (e.g. a git worktree of an older commit) for before/after")
    ap.add_argument("--bokehjs", action="store_true",
                    help="only what each BokehJS patch buys: pages with every patch, again (control), and "
                         "without each one take turns in one browser; main-thread CPU per scene")
    ap.add_argument("--rounds", type=int, default=6, help="--bokehjs: rounds of pages (default 6)")
    ns = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    if ns.bokehjs:
        return bokehjs_table(ns)

    print(speed_line(), flush=True)  # (the benchmarks' machine.py: compare figures of the same hour)
    with ServerProcess(repo=ns.repo, metrics=False, prepared=None, startup_timeout=60) as server, \
            sync_playwright() as p:
        base = f"http://localhost:{server.port}/"
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS)
        measure(browser, base, 2, "(warm-up)")
        lab = measure(browser, base, ns.moves, "lab (10,001 steps)")
        big = measure(browser, base + "?duration=1000&h=0.001", ns.moves, "1e6 steps (1,000,001)")
        sm = None
        if ns.smooth:
            sm = measure(browser, base + "?smooth=1", ns.moves, "lab, smoother overlay on")
            measure(browser, base + "?smooth=1&duration=1000&h=0.001", ns.moves, "1e6 steps, smoother on")
            toggles(browser, base, max(3, ns.moves // 2))
        if ns.tabs:
            tab_switches(browser, base, ns.tabs)
        tabs = each_tab(browser, base, ns.moves) if ns.each_tab else {}
        browser.close()
    ok = lambda c: "ok" if c else "MISSED"  # noqa: E731
    print(f"targets: lab p50 <= 150 ms: {lab['paint_p50']:.0f} ms {ok(lab['paint_p50'] <= 150)}; "
          f"lab p95 <= 300 ms: {lab['paint_p95']:.0f} ms {ok(lab['paint_p95'] <= 300)}; "
          f"1e6 p95 <= 500 ms: {big['paint_p95']:.0f} ms {ok(big['paint_p95'] <= 500)}; "
          f"first render <= 3 s: {lab['load_s']:.2f} s {ok(lab['load_s'] <= 3)} "
          f"(1e6: {big['load_s']:.2f} s)")
    if sm is not None:  # the overlay keeps the lab's targets
        print(f"targets, smoother overlay on: lab p50 <= 150 ms: {sm['paint_p50']:.0f} ms "
              f"{ok(sm['paint_p50'] <= 150)}; lab p95 <= 300 ms: {sm['paint_p95']:.0f} ms "
              f"{ok(sm['paint_p95'] <= 300)}")
    for title in NEW_VIEWS:
        if title in tabs:
            p50, p95 = tabs[title]
            print(f"targets, {title} tab open: p50 <= 150 ms: {p50:.0f} ms {ok(p50 <= 150)}; "
                  f"p95 <= 300 ms: {p95:.0f} ms {ok(p95 <= 300)}")
    return 0


if __name__ == "__main__":
    from results import main_writing_results  # benchmarks/results.py: --write-results

    section = ("What each BokehJS patch buys (benchmarks/dashboard_latency.py --bokehjs)"
               if "--bokehjs" in sys.argv else "Slider to screen latency (benchmarks/dashboard_latency.py)")
    sys.exit(main_writing_results(main, section))
