"""The dashboard in a real browser (Playwright + Debian's chromium), used as a student would."""

from __future__ import annotations

import json

import pytest

pytestmark = pytest.mark.browser

TABS = ("Estimates (Fig. 6-9)", "Truth and sensors (Fig. 1-5)", "Errors and consistency",
        "INS drift and outages", "Compare filters")
LAB_CONTROLS = ("q1 (m^2/s^3)", "q2 (m^2/s^5)", "q3 (rad^2/s)", "q4 (rad^2/s^3)", "T1 (s)", "T2 (s)")
OVERFLOW_JS = "() => document.documentElement.scrollWidth - window.innerWidth"


def test_loads_without_console_errors_every_plot_has_data_and_mode_switch(page, artifacts):
    seen = {}
    for i, (name, key) in enumerate(zip(TABS, ("est_x", "a_m", "err_b2", "ins_x", "diff_x"), strict=True)):
        page.tab(name)
        # the tab's figures arrive with the run's data; compare too: it runs its filters itself
        s = page.wait_sources(lambda s, key=key: s.get(key, (0,))[0] > 0
                              and all(n > 0 for n, _ in s.values()), timeout=30)
        seen.update(s)
        page.pg.screenshot(path=str(artifacts / f"dashboard_tab{i}.png"), full_page=True)
    assert {"est_x", "a_m", "err_b2", "nees", "nis", "ins_x", "diff_x", "cmp_err_fb"} <= set(seen)
    assert page.shows("Largest difference")
    page.control("mode").select_option("compare")  # the mode switch: the status says so
    assert page.shows("mode compare, seed 0.")
    page.pg.screenshot(path=str(artifacts / "dashboard_compare.png"), full_page=True)
    assert page.errors == []


def test_each_kind_of_control_changes_the_plotted_data(page):
    s = page.sources()
    page.press("duration (s)", "ArrowLeft")                # slider (keyboard = a release)
    s = page.wait_change("est_x", s)
    assert page.value_text("duration (s)") == "99"
    page.control("motion profile").select_option("sine")  # select
    s = page.wait_change("x", s)
    page.control("outage").check()                        # checkbox
    s = page.wait_change("band_x", s)
    page.control("exact").check()                         # radio group
    s = page.wait_change("est_b2", s)
    seed = page.control("seed")                           # number input
    seed.fill("5")
    seed.press("Enter")
    s = page.wait_change("est_x", s)
    page.pg.get_by_role("button", name="Lab values").click()  # button
    s = page.wait_change("x", s)
    assert page.value_text("duration (s)") == "100"
    page.pg.wait_for_function("() => location.search.includes('seed=0')")
    assert "profile=lab" in page.pg.url
    assert page.errors == []


def test_every_control_has_a_name_and_the_keyboard_moves_a_log_slider(page):
    unnamed = page.pg.evaluate("""() => {
      const inputs = [];
      const walk = (r) => { for (const e of r.querySelectorAll('*')) {
        if (['INPUT', 'SELECT', 'BUTTON'].includes(e.tagName)) inputs.push(e);
        if (e.shadowRoot) walk(e.shadowRoot); } };
      walk(document);
      return inputs.filter(i => !(i.labels && i.labels.length) && !i.getAttribute('aria-label')
                           && !(i.textContent || '').trim()).map(i => i.outerHTML.slice(0, 80));
    }""")
    assert unnamed == []
    s = page.sources()
    page.press("T1 (s)", "ArrowRight")  # log10 steps of 0.01 from log10(0.01): 0.5 s -> 10^-0.29 s
    page.wait_change("est_b1", s)
    assert page.value_text("T1 (s)") == "0.513"
    assert page.control("T1 (s)").get_attribute("aria-valuetext") == "0.513 s"
    page.pg.wait_for_function("() => location.search.includes('T1=0.5129')")


def test_invalid_value_shows_the_alert_and_the_next_valid_one_recovers(page):
    s = page.sources()
    page.press("T2 (s)", "Home")  # T2 = 0.01 s
    s = page.wait_change("b2", s)
    page.press("h (s)", "End")    # h = 0.1 s >= 2 T2 with Euler: unstable
    assert page.shows("is unstable for h >= 2*T2") and page.shows("The plots show the last valid run.")
    assert page.sources() == s    # the last good plots stay
    page.control("exact").check()
    page.wait_change("est_x", s)
    page.pg.locator(".alert-danger").first.wait_for(state="hidden", timeout=15000)
    assert page.errors == []


def test_url_parameters_restore_the_state_both_ways(open_page):
    p = open_page("?h=0.005&duration=50&mode=compare&seed=3&outage=true&outage_window=10,20"
                  "&discretization=exact")
    s = p.wait_sources(lambda s: s.get("est_x", [0])[0] > 0)
    assert p.value_text("h (s)") == "0.005"
    assert p.value_text("duration (s)") == "50"
    assert p.shows("10,001 steps, ") and p.shows("mode compare, seed 3.")
    p.press("duration (s)", "ArrowRight")
    p.wait_change("est_x", s)
    p.pg.wait_for_function("() => location.search.includes('duration=51')")
    assert "h=0.005" in p.pg.url and "mode=compare" in p.pg.url
    step = open_page("?profile=step&step_time=30&amplitude=1.5")  # profile parameters: shown for step
    assert step.value_text("step time (s)") == "30"
    assert step.value_text("amplitude (m/s^2)") == "1.5"
    assert not step.control("frequency (Hz)").is_visible()
    bad = open_page("?duration=1e9&T1=abc&h=0.02")
    assert bad.shows("duration (s) = 1e+09 s is not allowed") and bad.shows("T1 (s) = 'abc' is not allowed")
    assert bad.value_text("h (s)") == "0.02"


def test_two_sessions_stay_isolated(open_page):
    a, b = open_page(), open_page()
    sb = b.sources()
    sa = a.sources()
    seed = a.control("seed")
    seed.fill("11")
    seed.press("Enter")
    a.wait_change("est_x", sa)
    b.pg.wait_for_timeout(500)
    assert b.sources() == sb
    assert b.shows("seed 0.") and a.shows("seed 11.")


@pytest.mark.parametrize("size", [(1440, 900), (768, 1024), (390, 844)], ids=lambda s: f"{s[0]}x{s[1]}")
def test_layout_fits_the_screen(open_page, artifacts, size):
    """Laptop: the lab's controls visible without scrolling. Tablet and phone: no horizontal
    scrolling, the controls one closed section above the figures (open: above them too), every
    figure full width, one per row."""
    w, h = size
    p = open_page(viewport=size)
    p.pg.wait_for_timeout(800)
    assert p.pg.evaluate(OVERFLOW_JS) <= 0
    figs = p.pg.locator(".bk-Plot, .bk-Figure").all()  # plots.py builds bokeh.models.Plot
    boxes = [f.bounding_box() for f in figs if f.is_visible()]
    assert len(boxes) == 5
    if w >= 1000:
        for label in LAB_CONTROLS:
            box = p.control(label).bounding_box()
            assert box is not None and 0 <= box["y"] and box["y"] + box["height"] <= h, label
    else:  # the controls are one closed section above the figures, opened on demand
        assert not p.control("q1 (m^2/s^3)").is_visible()
        drawer = p.pg.locator("summary.ic-all-summary").bounding_box()
        assert drawer is not None and all(drawer["y"] < b["y"] for b in boxes)
        p.open_controls()
        controls = p.control("q1 (m^2/s^3)").bounding_box()
        assert controls is not None and all(controls["y"] < b["y"] for b in boxes)
        assert all(b["width"] >= 0.9 * w for b in boxes)
        assert len({round(b["y"]) for b in boxes}) == 5  # one per row
    p.pg.screenshot(path=str(artifacts / f"dashboard_{w}x{h}.png"), full_page=True)
    assert p.errors == []


#: The legend of the figure with the ``src_est_x`` source: its entries' elements and state.
LEGEND_JS = """() => {
  const css = Bokeh.require("styles/legend.css");
  const find = (view) => {
    if (view.model.type === "Legend" && view.model.items.some(
        (it) => it.renderers.some((r) => r.data_source.name === "src_est_x"))) return view;
    for (const child of (typeof view.children === "function" ? view.children() : [])) {
      const found = find(child);
      if (found) return found;
    }
    return null;
  };
  let legend = null;
  for (const root of Bokeh.index.roots) if ((legend = find(root))) break;
  if (legend === null || legend.entries.length === 0) return null;  // views come after the data
  const box = legend.entries[2].el.getBoundingClientRect();
  return {labels: legend.entries.map((e) => e.label),
          inactive: legend.entries.map((e) => e.el.classList.contains(css.inactive)),
          visible: legend.entries.map((e) => e.item.renderers.every((r) => r.visible)),
          click: [box.x + box.width / 2, box.y + box.height / 2]};
}"""


def test_the_page_patches_of_bokehjs_keep_the_legends_working(page):
    """``app/server/internals/bokehjs.js``: every patch is made; a legend's click-to-hide works, and
    keeps working across new data (a repaint and a figure's own layout with the patches)."""
    assert page.pg.evaluate("() => window.inscorePatched") == ["InlineStyleSheet._update",
                                                               "PlotView.invalidate_layout",
                                                               "VisualProperties._get_css_value",
                                                               "WidgetView.process_tex"]
    before = page.pg.wait_for_function(f"() => ({LEGEND_JS})()").json_value()
    assert before["labels"] == ["estimate +-2 sigma", "true", "estimate"]
    assert before["inactive"] == [False] * 3 and before["visible"] == [True] * 3
    s = page.sources()
    page.press("T1 (s)", "ArrowRight")
    s = page.wait_change("est_x", s)
    after = page.pg.evaluate(LEGEND_JS)
    assert after["labels"] == before["labels"] and after["inactive"] == [False] * 3
    page.pg.mouse.click(*after["click"])  # hide "estimate"
    page.pg.wait_for_function(f"() => ({LEGEND_JS})().inactive[2]")
    hidden = page.pg.evaluate(LEGEND_JS)
    assert hidden["visible"] == [True, True, False] and hidden["inactive"] == [False, False, True]
    page.press("T1 (s)", "ArrowRight")
    s = page.wait_change("est_x", s)
    still = page.pg.evaluate(LEGEND_JS)
    assert still["inactive"] == [False, False, True] and still["visible"] == [True, True, False]
    page.pg.mouse.click(*still["click"])  # show it again
    page.pg.wait_for_function(f"() => !({LEGEND_JS})().inactive[2]")
    assert page.pg.evaluate(LEGEND_JS)["visible"] == [True] * 3
    assert page.errors == []


#: JavaScript: {source name: {column: [values]}} of every dashboard source in the page.
DATA_JS = """() => {
  const out = {};
  for (const m of Bokeh.documents[0]._all_models.values())
    if (m.name && m.name.startsWith('src_'))
      out[m.name.slice(4)] = Object.fromEntries(Object.entries(m.data).map(([k, v]) => [k, Array.from(v)]));
  return out;
}"""


def test_a_page_moved_there_shows_the_same_data_as_a_page_opened_there(open_page):
    """Only what changed is sent (``app.figures.plots.Figures.update``: unchanged sources are left
    alone, and of the others only the columns that differ go): after moves that change some
    series and leave others, every source equals that of a new page at the final URL."""
    import numpy as np

    a = open_page("?smooth=1")
    s = a.wait_sources(lambda s: s.get("smooth_x", [0])[0] > 0)
    a.press("T1 (s)", "ArrowRight")       # the x channel only: theta, b2 and their estimates stay
    s = a.wait_change("est_b1", s)
    assert s["est_theta"] == a.sources()["est_theta"]
    a.press("q3 (rad^2/s)", "ArrowLeft")  # the angle channel's estimates only
    s = a.wait_change("est_theta", s)
    a.press("duration (s)", "ArrowLeft")  # every series: new time axis
    s = a.wait_change("x", s)
    a.pg.wait_for_function("() => location.search.includes('duration=99')")
    moved = a.pg.evaluate(DATA_JS)
    b = open_page(a.pg.evaluate("() => location.search"))
    b.wait_sources(lambda s: s.get("smooth_x", [0])[0] > 0)
    fresh = b.pg.evaluate(DATA_JS)
    filled = {k for k, cols in fresh.items() if cols.get("t")}
    assert {"x", "est_x", "band_x", "smooth_x", "est_theta", "b2"} <= filled
    for k in filled:
        assert moved[k].keys() == fresh[k].keys(), k
        for c, v in fresh[k].items():
            np.testing.assert_array_equal(moved[k][c], v, err_msg=f"source {k}, column {c}")
    assert a.errors == [] and b.errors == []


#: JavaScript: for each view of a Div with TeX, [equations in its text, its markup from the page's
#: process_tex equals Bokeh's own (MathJax's per-conversion ids aside)]; and the tex2svg calls
#: counted since ``count`` was set up.
TEX_JS = """(count) => {
  const mj = Bokeh.require("models/text/providers").default_provider.MathJax;
  if (count === "start") {
    const tex2svg = mj.tex2svg;
    window.inscoreTexCalls = 0;
    mj.tex2svg = function (...args) { window.inscoreTexCalls++; return tex2svg.apply(this, args); };
    return null;
  }
  const views = [];
  const walk = (v) => {
    if (v.model && v.model.type === "Div" && mj.find_tex(v.model.text).length > 0) views.push(v);
    if (typeof v.children === "function") for (const c of v.children()) walk(c);
  };
  for (const root of Bokeh.index.roots) walk(root);
  const text = views.map((v) => v.model.text).join("|");
  if (count === "text") return text;  // (without converting anything)
  const calls = window.inscoreTexCalls;
  const ids = (html) => html.replace(/MJX-\\d+-/g, "MJX-");
  const out = views.map((v) => [mj.find_tex(v.model.text).length,
    ids(v.process_tex(v.model.text)) === ids(v.process_tex.inscoreOriginal.call(v, v.model.text))]);
  return {views: out, calls, text};
}"""


#: What the page shows of its Divs (their rendered text).
SHOWN_JS = """() => { const out = [];
  const walk = (v) => { if (v.model && v.model.type === "Div") out.push(v.el.shadowRoot.textContent);
                        if (typeof v.children === "function") for (const c of v.children()) walk(c); };
  for (const root of Bokeh.index.roots) walk(root);
  return out.join("|"); }"""


def test_a_move_typesets_only_the_equations_it_changed(page):
    """A slider move re-typesets no matrix of numbers and only the TeX that changed.

    The matrices are HTML grids beside the typeset symbols (``app.views.common.equation``), and
    ``app/server/internals/bokehjs.js`` keeps each equation's SVG: a T1 move on the Model tab sends its
    Divs' text again and MathJax converts nothing (only numbers changed), a move of the One step
    tab's epoch converts only the symbols that name the epoch (``x̄(k)``: fewer than the tab
    holds). Every Div's markup stays what Bokeh's own process_tex makes of its text (a kept SVG
    never stands for another equation) and shows the new numbers."""
    from offline import open_tab

    open_tab(page, "Model")  # (once MathJax has typeset its equations)
    before, shown = page.pg.evaluate(TEX_JS, "check"), page.pg.evaluate(SHOWN_JS)
    page.pg.evaluate(TEX_JS, "start")
    page.press("T1 (s)", "ArrowRight")
    page.pg.wait_for_function(f"() => ({TEX_JS})('text') !== {json.dumps(before['text'])}")
    after = page.pg.evaluate(TEX_JS, "check")
    equations = sum(n for n, _ in after["views"])
    assert len(after["views"]) >= 4 and equations >= 15, after
    assert all(same for _, same in before["views"] + after["views"]), (before, after)
    assert after["calls"] == 0, f"{after['calls']} conversions for a move that changed only numbers"
    assert page.pg.evaluate(SHOWN_JS) != shown  # the grids show the new numbers

    open_tab(page, "One step")
    before = page.pg.evaluate(TEX_JS, "check")
    page.pg.evaluate(TEX_JS, "start")
    page.press("Aiding epoch j", "ArrowRight")
    page.pg.wait_for_function("() => window.inscoreTexCalls > 0")
    after = page.pg.evaluate(TEX_JS, "check")
    equations = sum(n for n, _ in after["views"])
    assert len(after["views"]) >= 5 and equations >= 10, after
    assert all(same for _, same in after["views"]), after
    assert 0 < after["calls"] < equations, f"{after['calls']} conversions for {equations} equations"
    assert page.errors == []
