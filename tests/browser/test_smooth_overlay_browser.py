"""The RTS smoother overlay in a real browser: opened from a link (``?smooth=1``), drawn in
the Estimates, Errors and INS drift tabs, switched off from its checkbox, readable on a laptop
and a phone, accessible (axe-core), with nothing fetched from outside the server."""

from __future__ import annotations

import pytest
from offline import FAILING, FIGURE_LABELS_JS, RUN_AXE_JS, Offline, axe_source, open_tab

pytestmark = pytest.mark.browser

#: Tab title -> the sources of its overlay (a few of them).
OVERLAY_TABS = {"Estimates (Fig. 6-9)": ("smooth_x", "smband_x", "smooth_b1"),
                "Errors and consistency": ("smerr_x", "smeband_b2"),
                "INS drift and outages": ("smerr_x", "smeband_x", "smerr_theta", "smeband_theta")}
CHECKBOX = "smoother overlay (RTS)"

#: JavaScript: {source name: [renderer visible, points]} of every renderer drawing an overlay source.
_OVERLAY_JS = """() => { const out = {};
  for (const doc of Bokeh.documents) for (const m of doc._all_models.values())
    if (m.glyph !== undefined && m.data_source && /^src_sm/.test(m.data_source.name || ''))
      out[m.data_source.name.slice(4)] = [m.visible, m.data_source.get_length()];
  return out; }"""


#: JavaScript: {plot name: [plot box, frame box]} of every drawn plot, as laid out now, then (with
#: ``full``) after Bokeh lays out the whole page again from its roots.
_BOXES_JS = """(full) => {
  const PlotView = Bokeh.require("models/plots/plot_canvas").PlotView;
  if (full) for (const root of Bokeh.index.roots)
    if (typeof root.invalidate_layout === "function") root.invalidate_layout();
  const out = {};
  const walk = (view) => {
    if (view instanceof PlotView && view.el.isConnected) {
      const b = (x) => [x.x, x.y, x.width, x.height].map((v) => Math.round(v * 10) / 10);
      out[view.model.name] = [b(view.bbox), b(view.frame.bbox)];
    }
    for (const child of (typeof view.children === "function" ? view.children() : [])) walk(child);
  };
  for (const root of Bokeh.index.roots) walk(root);
  return out; }"""


def _wait_overlay(page, keys, visible=True, tries=75) -> dict:
    for _ in range(tries):
        got = page.pg.evaluate(_OVERLAY_JS)
        if all(k in got and got[k][0] is visible and (got[k][1] > 0 or not visible) for k in keys):
            return got
        page.pg.wait_for_timeout(200)
    raise AssertionError(f"overlay {keys} not {'shown' if visible else 'hidden'}: {got}")


@pytest.mark.parametrize("device", [(1440, 900, False), (390, 844, True)], ids=["laptop", "phone"])
def test_a_link_with_smooth_1_draws_the_overlay_in_every_tab_accessibly(browser, server_url, artifacts,
                                                                      device):
    w, h, mobile = device
    net = Offline(browser, viewport={"width": w, "height": h}, is_mobile=mobile, has_touch=mobile)
    try:
        page = net.open(server_url + "?smooth=1&outage=true&outage_window=40,60")
        page.pg.add_script_tag(content=axe_source())
        assert page.control(CHECKBOX).is_checked()
        bad = {}
        for title, keys in OVERLAY_TABS.items():
            plots = open_tab(page, title)
            assert plots and all(min(p["points"]) > 0 for p in plots if p["name"].startswith("fig_")), title
            _wait_overlay(page, keys)
            labels = page.pg.evaluate(FIGURE_LABELS_JS)
            assert any("long-dashed vermillion line: smoothed" in t for t in labels), (title, labels)
            slug = title.split()[0].lower()
            page.pg.screenshot(path=str(artifacts / f"smooth_overlay_{w}x{h}_{slug}.png"), full_page=True)
            bad[title] = [(v["id"], v["impact"], v["nodes"][:3]) for v in page.pg.evaluate(RUN_AXE_JS)
                          if v["impact"] in FAILING]
        assert page.pg.evaluate("() => document.documentElement.scrollWidth") <= w
        assert all(not b for b in bad.values()), f"serious/critical axe violations: {bad}"
        page.open_controls()  # a phone shows the sidebar closed
        if not page.control(CHECKBOX).is_visible():  # a phone folds the sections but the IMU's
            page.pg.locator("summary", has_text="Filter").click()
        page.control(CHECKBOX).uncheck()  # the one switch: off hides it, in place
        _wait_overlay(page, OVERLAY_TABS["INS drift and outages"], visible=False)
        page.pg.wait_for_function("() => location.search.includes('smooth=false')")
        assert not any("smoothed" in t for t in page.pg.evaluate(FIGURE_LABELS_JS))
        assert net.blocked == [] and page.errors == []
    finally:
        net.close()


def test_a_page_without_the_switch_has_no_overlay_models(browser, server_url):
    net = Offline(browser, viewport={"width": 1440, "height": 900})
    try:
        page = net.open(server_url)
        open_tab(page, "INS drift and outages")
        assert page.pg.evaluate(_OVERLAY_JS) == {}
        assert not page.control(CHECKBOX).is_checked()
        before = page.pg.evaluate(_BOXES_JS, False)
        page.control(CHECKBOX).check()
        _wait_overlay(page, OVERLAY_TABS["INS drift and outages"])
        page.pg.wait_for_function("() => location.search.includes('smooth=true')")
        # Each figure laid itself out (app/server/internals/bokehjs.js): as Bokeh's layout of the whole page
        # does, in the same box, its frame lower under a legend of more rows (once repainted).
        for _ in range(50):
            mine = page.pg.evaluate(_BOXES_JS, False)
            if all(name in mine and mine[name][1][1] > b[1][1] for name, b in before.items()):
                break
            page.pg.wait_for_timeout(200)
        full = page.pg.evaluate(_BOXES_JS, True)
        assert mine == full and set(mine) == {"fig_ins_x", "fig_ins_theta"}, (mine, full)
        for name, (box, frame) in mine.items():
            assert box == before[name][0] and frame[1] > before[name][1][1] and frame[3] > 50, name
        assert net.blocked == [] and page.errors == []
    finally:
        net.close()
