"""The dashboard in a real browser (Playwright + Debian's chromium), used as a student would."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.browser

TABS = ("Estimates (Fig. 6-9)", "Truth and sensors (Fig. 1-5)", "Errors and consistency",
        "INS drift and outages", "Compare filters")
COMPARE = ("cmp_", "diff_")


def test_loads_without_console_errors_every_plot_has_data_and_mode_switch(page, artifacts):
    seen = {}
    for i, name in enumerate(TABS):
        page.tab(name)
        page.pg.wait_for_timeout(400)
        s = page.sources()
        seen.update(s)
        for key, (n, _) in s.items():
            assert n > 0 or key.startswith(COMPARE), (name, key)
        page.pg.screenshot(path=str(artifacts / f"dashboard_tab{i}.png"), full_page=True)
    assert {"est_x", "a_m", "err_b2", "nees", "nis", "ins_x"} <= set(seen)
    # the mode switch: compare fills the difference plot and states its maximum
    before = page.sources()
    page.pg.get_by_role("combobox").first.select_option("compare")
    s = page.wait_sources(lambda s: s.get("diff_x", [0])[0] > 0 and s != before)
    assert all(s[k][0] > 0 for k in s if k.startswith(COMPARE))
    assert page.shows("Largest difference")
    page.pg.screenshot(path=str(artifacts / "dashboard_compare.png"), full_page=True)
    assert page.errors == []


def test_each_kind_of_control_changes_the_plotted_data(page):
    s = page.sources()
    page.press("duration (s)", "ArrowLeft")                # slider (keyboard = a release)
    s = page.wait_change("est_x", s)
    assert page.slider_title("duration (s)") == "duration (s): 99"
    page.pg.get_by_role("combobox").nth(1).select_option("sine")  # select
    s = page.wait_change("x", s)
    page.pg.locator("input[type=checkbox]").first.check()               # checkbox
    s = page.wait_change("band_x", s)
    page.pg.get_by_role("button", name="exact").click()   # radio buttons
    s = page.wait_change("est_b2", s)
    seed = page.pg.locator("input.bk-input").first         # number input
    seed.fill("5")
    seed.press("Enter")
    s = page.wait_change("est_x", s)
    page.pg.get_by_role("button", name="Lab values").click()  # button
    s = page.wait_change("x", s)
    assert page.slider_title("duration (s)") == "duration (s): 100"
    assert "seed=0" in page.pg.url and "profile=lab" in page.pg.url
    assert page.errors == []


def test_invalid_value_shows_the_alert_and_the_next_valid_one_recovers(page):
    s = page.sources()
    page.press("T2 (s)", "Home")  # T2 = 0.01 s
    s = page.wait_change("b2", s)
    page.press("h (s)", "End")    # h = 0.1 s >= 2 T2 with Euler: unstable
    assert page.shows("is unstable for h >= 2*T2") and page.shows("The plots show the last valid run.")
    assert page.sources() == s    # the last good plots stay
    page.pg.get_by_role("button", name="exact").click()
    page.wait_change("est_x", s)
    page.pg.locator(".alert-danger").first.wait_for(state="hidden", timeout=15000)
    assert page.errors == []


def test_url_parameters_restore_the_state_both_ways(open_page):
    p = open_page("?h=0.005&duration=50&mode=compare&seed=3&outage=true&outage_window=10,20"
              "&discretization=exact")
    s = p.wait_sources(lambda s: s.get("est_x", [0])[0] > 0)
    assert p.slider_title("h (s)") == "h (s): 0.005"
    assert p.slider_title("duration (s)") == "duration (s): 50"
    assert p.shows("10,001 steps, ") and p.shows("mode compare, seed 3.")
    p.press("duration (s)", "ArrowRight")
    p.wait_change("est_x", s)
    p.pg.wait_for_function("() => location.search.includes('duration=51')")
    assert "h=0.005" in p.pg.url and "mode=compare" in p.pg.url
    step = open_page("?profile=step&step_time=30&amplitude=1.5")  # profile parameters: shown for step
    assert step.slider_title("step time (s)") == "step time (s): 30"
    assert step.slider_title("amplitude (m/s^2)") == "amplitude (m/s^2): 1.50"
    assert step.pg.get_by_text("frequency (Hz):").count() == 0 or not step.pg.get_by_text(
        "frequency (Hz):").first.is_visible()
    bad = open_page("?duration=1e9&T1=abc&h=0.02")
    assert bad.shows("duration (s) = 1e+09 s is not allowed") and bad.shows("T1 (s) = 'abc' is not allowed")
    assert bad.slider_title("h (s)") == "h (s): 0.02"


def test_two_sessions_stay_isolated(open_page):
    a, b = open_page(), open_page()
    sb = b.sources()
    sa = a.sources()
    seed = a.pg.locator("input.bk-input").first
    seed.fill("11")
    seed.press("Enter")
    a.wait_change("est_x", sa)
    b.pg.wait_for_timeout(500)
    assert b.sources() == sb
    assert b.shows("seed 0.") and a.shows("seed 11.")
