"""Server-side tests of the dashboard (no browser): validation, runs, plots data, URL, downloads."""

from __future__ import annotations

import gc
import io
import math
import time
import weakref

import numpy as np
import panel as pn
import param
import pytest
from bokeh.document import Document
from panel.io.location import Location

import inscore
from app import dashboard as dmod
from app import plots
from app.dashboard import CONTROLS, WIDGET_NAMES, Dashboard, create_app
from app.layout import FIGURE_TABS


def release(d: Dashboard, name: str, value) -> None:
    """What the browser sends when a slider is released (``value`` then ``value_throttled``)."""
    w = d.widgets[name]
    with param.edit_constant(w):
        w.value_throttled = value


def show_tab_of(d: Dashboard, key: str) -> None:
    """Open the tab that draws source ``key`` (only the open tab's sources are kept current)."""
    if key not in d._tab_sources[d.tabs.active]:
        d.tabs.active = next(i for i, keys in enumerate(d._tab_sources) if key in keys)


def ydata(d: Dashboard, key: str = "est_x") -> np.ndarray:
    show_tab_of(d, key)
    return np.array(d.figs.sources[key].data["y"], copy=True)


@pytest.fixture
def dash():
    return Dashboard()


def test_create_app_gives_a_new_viewer_with_the_lab_run():
    a, b = create_app(), create_app()
    assert isinstance(a, pn.viewable.Viewer) and a is not b
    assert a.figs.sources["est_x"] is not b.figs.sources["est_x"]
    assert a.last.scenario == inscore.Scenario()
    assert a.error == "" and a.alert.visible is False


def test_every_plot_has_data_and_at_most_a_few_thousand_points(dash):
    # a new session makes and fills only the first tab's figures; another tab's figures are made
    # when it first opens, after its sources got the run on screen (never an empty plot)
    first_figs = {k for row in FIGURE_TABS[0].rows for k in row}
    assert set(dash.figs.figures) == first_figs
    assert all(len(dash.figs.sources[k].data["t"]) > 0 for k in dash._tab_sources[0])
    assert len(dash.figs.sources["a_m"].data["t"]) == 0  # a hidden tab's source: filled when opened
    release(dash, "T1", 0.2)
    assert set(dash.last.data) == set(dash._tab_sources[0])
    assert "table" not in dash.last._texts and dash.table.object == ""
    for i, keys in enumerate(dash._tab_sources):
        dash.tabs.active = i
        tab_figs = [k for row in FIGURE_TABS[i].rows for k in row]
        shown = [o.object for row in dash.tabs[i][1:] if isinstance(row, pn.Row) for o in row
                 if isinstance(o, pn.pane.Bokeh)]
        assert shown == [dash.figs.figures[k] for k in tab_figs]  # made once, in the tab
        n_items, n_figs = len(dash.tabs[i]), len(dash.figs.figures)
        dash.tabs.active = 0
        dash.tabs.active = i  # opened again: the same figures, not a second set
        assert (len(dash.tabs[i]), len(dash.figs.figures)) == (n_items, n_figs)
        for key in keys:
            n = len(dash.figs.sources[key].data["t"])
            if key.startswith(("cmp_", "diff_")):
                assert n == 0, key  # compare plots are only filled in compare mode
            else:
                assert 0 < n <= 2 * plots.BAND_BINS + plots.LINE_POINTS, key
            assert dash.figs.sources[key].data["t"].dtype == np.float32
    assert "<td>x</td>" in dash.table.object
    assert set(dash.last.data) == set(dash.figs.sources)
    dash.widgets["mode"].value = "compare"  # on the compare tab
    for key in dash._tab_sources[-1]:
        assert len(dash.figs.sources[key].data["t"]) > 0, key
    dash.tabs.active = 0
    for key in dash._tab_sources[0]:
        assert dash._shows[key] == dash.last.serial


def test_widget_titles_are_stable():
    d = Dashboard()
    titles = {w.label for w in d.widgets.values()} | {d.reset_button.label, d.csv_button.label,
                                                      d.npz_button.label}
    assert titles == set(WIDGET_NAMES)
    assert d.widgets["h"].label == "h (s)" and d.widgets["duration"].name == "duration (s)"


def test_bounds_are_the_widget_range(dash):
    for name in ("h", "T1", "q1", "r2", "q_scale"):
        lo, hi = dash.param[name].bounds
        w = dash.widgets[name]
        assert math.isclose(w.start, math.log10(lo)) and math.isclose(w.end, math.log10(hi))
    assert (dash.widgets["duration"].start, dash.widgets["duration"].end) == dash.param["duration"].bounds


@pytest.mark.parametrize("name, raw", [("h", -1.5), ("T1", 0.5), ("q1", -1.0), ("r1", -2.0),
                                        ("duration", 50.0), ("aid_interval", -0.7)])
def test_each_slider_changes_the_plotted_data(dash, name, raw):
    before = {k: ydata(dash, k) for k in ("est_x", "b1", "err_theta", "a_m")}
    release(dash, name, raw)
    assert dash.error == ""
    after = {k: ydata(dash, k) for k in before}
    assert any(before[k].shape != after[k].shape or not np.array_equal(before[k], after[k])
               for k in before), name


@pytest.mark.parametrize("name, value", [("profile", "sine"), ("seed", 7), ("discretization", "exact"),
                                         ("outage", True), ("tuning", "mistuned")])
def test_each_other_control_changes_the_run(dash, name, value):
    if name == "tuning":
        release(dash, "q_scale", 1.0)  # 10x Q, takes effect once mistuned
    key = "est_x" if name == "profile" else "err_x"  # a linear filter's error ignores the motion
    before = ydata(dash, key)
    dash.widgets[name].value = value
    assert getattr(dash, name) == value and dash.error == ""
    assert not np.array_equal(before, ydata(dash, key))


def test_invalid_combination_shows_the_engine_message_and_keeps_the_plots(dash):
    release(dash, "T2", -2.0)             # T2 = 0.01 s
    good = ydata(dash)
    drawn = dash.runs_drawn
    release(dash, "h", math.log10(0.05))  # Euler with h >= 2 T2: unstable
    assert dash.alert.visible and "unstable" in dash.alert.object and "T2" in dash.alert.object
    assert dash.runs_drawn == drawn and np.array_equal(good, ydata(dash))
    dash.widgets["discretization"].value = "exact"  # the next valid value recovers
    assert not dash.alert.visible and dash.runs_drawn == drawn + 1
    assert dash.last.scenario.h == pytest.approx(0.05)


@pytest.mark.parametrize("name, raw", [("duration", 1e9), ("duration", float("nan")), ("h", 1e9),
                                        ("h", float("inf")), ("T1", -50.0), ("outage_window", (70, 20)),
                                        ("duration", -3.0)])
def test_out_of_range_widget_values_are_refused_with_a_sentence(dash, name, raw):
    before = getattr(dash, name)
    good = ydata(dash)
    release(dash, name, raw)
    assert getattr(dash, name) == before
    assert dash.alert.visible and "not allowed" in dash.alert.object
    assert CONTROLS[name].title in dash.alert.object and "Traceback" not in dash.alert.object
    assert np.array_equal(good, ydata(dash))
    assert dash.widgets[name].value == dash._to_widget(name, before)  # widget put back
    release(dash, "T1", 0.0)  # the session keeps working
    assert not dash.alert.visible and dash.T1 == 1.0


def test_bad_values_on_non_slider_widgets_are_refused(dash):
    dash._commit_safe("seed", 2**40)
    assert dash.seed == 0 and "seed" in dash.error
    dash._commit_safe("profile", "orbit")
    assert dash.profile == "lab" and "motion profile" in dash.error
    dash._commit_safe("outage", "maybe")
    assert dash.outage is False and "outage" in dash.error


def test_run_size_is_limited_for_a_shared_server(dash):
    release(dash, "duration", 1000.0)
    release(dash, "h", -4.0)  # 1e7 steps
    assert dash.alert.visible and f"{dmod.DASHBOARD_MAX_STEPS:,}" in dash.alert.object
    assert dash.last.scenario.n_steps == 100_001


def test_compare_mode_shows_the_difference_and_explains_it(dash):
    dash.widgets["mode"].value = "compare"
    show_tab_of(dash, "diff_x")
    assert dash.last.max_diff < 1e-9
    assert "Largest difference" in dash.compare_info.object and "rounding" in dash.compare_info.object
    diff = np.concatenate([dash.figs.sources[f"diff_{s}"].data["y"] for s in inscore.STATE_NAMES])
    assert diff.size > 0 and np.max(np.abs(diff)) < 1e-9


def test_lab_values_resets_everything(dash):
    release(dash, "h", -3.0)
    dash.widgets["mode"].value = "compare"
    dash.widgets["seed"].value = 3
    dash.reset_button.clicks += 1
    assert (dash.h, dash.mode, dash.seed) == (0.01, "direct", 0)
    assert dash.last.scenario == inscore.Scenario()


def test_load_sets_every_parameter_from_a_scenario(dash):
    sc = inscore.Scenario(h=0.005, duration=30, aid_interval=0.05, T1=2.0, T2=1.0, q1=0.02,
                          profile="step", amplitude=1.2, rate_amplitude=-0.1, step_time=4.0,
                          outages=((5.0, 10.0), (20.0, 22.0)), discretization="exact")
    dash.load(sc, inscore.Tuning(q_scale=4.0, R=(0.002, 1e-4)))
    assert (dash.h, dash.duration, dash.T1, dash.profile, dash.discretization) == (0.005, 30, 2.0, "step",
                                                                                   "exact")
    assert (dash.amplitude, dash.rate_amplitude, dash.step_time) == (1.2, -0.1, 4.0)
    assert dash.outage and dash.outage_window == (5.0, 10.0) and dash.tuning == "mistuned"
    assert dash.last.scenario == sc and dash.last.tuning.q_scale == 4.0
    assert dash.last.tuning.R == (0.002, 1e-4)
    q = dmod.url_query(dash.values(), dash._base, dash._tuning_base)
    assert q["more_outages"] == "20-22" and q["R"] == "0.002,0.0001" and q["step_time"] == "4"
    assert dash.widgets["h"].value == pytest.approx(math.log10(0.005), abs=1e-3)


def test_the_discretization_note_quotes_euler_inflation(dash):
    infl = inscore.euler_variance_inflation(0.01, 0.2)
    assert f"+{100 * (infl - 1):.1f}%" in dash.note.object
    dash.widgets["discretization"].value = "exact"
    assert "no variance inflation" in dash.note.object


def test_summary_table_has_rmse_and_sigma_per_state(dash):
    show_tab_of(dash, "nees")
    for s in inscore.STATE_NAMES:
        assert f"<td>{s}</td>" in dash.table.object
    assert "NEES" in dash.table.object and "NIS" in dash.table.object


def test_url_query_round_trip_and_bad_link_values():
    d = Dashboard()
    d._location = Location(search="?h=0.005&duration=1e9&mode=compare&outage=true"
                                                  "&outage_window=10,20&seed=abc")
    errors = d._read_url()
    assert (d.h, d.mode, d.outage, d.outage_window) == (0.005, "compare", True, (10.0, 20.0))
    assert d.duration == 100.0 and len(errors) == 2
    assert any("duration" in e for e in errors) and any("seed" in e for e in errors)
    d._write_url()
    q = d._location.query_params
    assert float(q["h"]) == 0.005 and q["mode"] == "compare"
    release(d, "T1", 0.0)
    assert float(d._location.query_params["T1"]) == 1.0


def test_profile_controls_are_shown_where_they_matter_and_change_the_truth(dash):
    shown = lambda: {n for n in dmod.PROFILE_CONTROLS if dash.widgets[n].visible}  # noqa: E731
    assert shown() == set()  # the lab's profile has fixed numbers
    dash.widgets["profile"].value = "sine"
    assert shown() == {"amplitude", "rate_amplitude", "frequency"}
    assert "2 pi f = 1 rad/s" in dash.labels["frequency"].object  # the lab's 1 rad/s
    for name, value, key in (("amplitude", 2.0, "a"), ("rate_amplitude", -0.5, "omega"),
                             ("frequency", 0.5, "a")):
        before = ydata(dash, key)
        release(dash, name, value)
        assert getattr(dash.last.scenario, name) == value and dash.error == ""
        assert not np.array_equal(before, ydata(dash, key)), name
    dash.widgets["profile"].value = "step"
    assert shown() == {"amplitude", "rate_amplitude", "step_time"}
    before = ydata(dash, "a")
    release(dash, "step_time", 30.0)
    a = dash.last.sim.a
    assert a[dash.last.sim.t < 30].max() == 0 and a[dash.last.sim.t >= 30].min() == 2.0
    assert not np.array_equal(before, ydata(dash, "a"))
    release(dash, "amplitude", 9.0)  # validated like the rest
    assert dash.alert.visible and "amplitude (m/s^2) = 9 m/s^2 is not allowed" in dash.alert.object
    release(dash, "duration", 20.0)  # the step slider follows the run's length
    assert dash.widgets["step_time"].end == 30.0 and "no step" in dash.status.object
    release(dash, "step_time", 5.0)
    assert dash.widgets["step_time"].end == 20.0


def test_url_holds_profile_parameters_and_the_extras_of_load():
    d = Dashboard()
    d._location = Location(search="?profile=sine&amplitude=1.5&frequency=0.5&Q=0.02,0.16,0.0025,0.1"
                                  "&R=0.002,4e-5&outage=true&outage_window=10,20&more_outages=70-80&foo=bar")
    assert d._read_url() == []
    d._request()
    sc, tu = d.last.scenario, d.last.tuning
    assert (sc.profile, sc.amplitude, sc.frequency) == ("sine", 1.5, 0.5)
    assert tu.Q == (0.02, 0.16, 0.0025, 0.1) and tu.R == (0.002, 4e-5)
    assert sc.outages == ((10.0, 20.0), (70.0, 80.0))
    assert "its own (0.02, 0.16, 0.0025, 0.1)" in d.labels["q_scale"].object
    d._write_url()
    q = d._location.query_params
    assert q["Q"] == "0.02,0.16,0.0025,0.1" and q["more_outages"] == "70-80" and float(q["amplitude"]) == 1.5
    assert q["foo"] == "bar"  # not ours: kept
    d.reset()  # Lab values: the extras leave the URL; the lab frequency 1/(2 pi) is written in full
    q = d._location.query_params
    assert "Q" not in q and "more_outages" not in q and float(q["frequency"]) == inscore.Scenario().frequency
    assert d.last.scenario == inscore.Scenario() and d.last.tuning == inscore.Tuning()
    d._location = Location(search="?Q=1,2&R=a,b&more_outages=5-3&frequency=-1")
    errors = d._read_url()
    assert len(errors) == 4 and "Q = '1,2' is not allowed: give 4 numbers" in errors[1]
    assert any("more_outages" in e and "start < end" in e for e in errors)
    assert d._tuning_base.Q is None and d.frequency == inscore.Scenario().frequency


def test_downloads_give_the_engines_csv_and_npz(dash, tmp_path):
    csv = dash._csv_bytes().getvalue().decode()
    assert csv.splitlines()[0].startswith("t,x,v,b1,theta,b2")
    assert len(csv.splitlines()) == dash.last.scenario.n_steps + 1
    path = tmp_path / "run.npz"
    path.write_bytes(dash._npz_bytes().getvalue())
    d = inscore.load_npz(path)
    np.testing.assert_array_equal(d["x_hat"], dash.last.est.x_hat)
    assert isinstance(dash._npz_bytes(), io.BytesIO)


def test_an_old_run_is_freed_once_it_is_off_screen(dash):
    first = weakref.ref(dash.last)  # the first run fills every tab, then a change replaces it
    release(dash, "T1", 0.2)
    gc.collect()
    assert first() is None and dash.last.serial > 0


def test_two_sessions_are_isolated():
    a, b = Dashboard(), Dashboard()
    before = ydata(b)
    a.widgets["seed"].value = 9
    release(a, "h", -2.5)
    assert b.seed == 0 and b.h == 0.01 and np.array_equal(before, ydata(b))


def test_a_bare_value_change_commits_after_the_debounce(dash):
    dash.widgets["T1"].value = 0.3  # a drag held still / a websocket patch of value only
    assert dash.T1 == 0.5
    deadline = time.time() + 5
    while dash.T1 == 0.5 and time.time() < deadline:
        time.sleep(0.05)
    assert dash.T1 == pytest.approx(10 ** 0.3)


class FakeDoc(Document):
    """A document whose next-tick callbacks are collected, as on the server's event loop."""

    def __init__(self):
        super().__init__()
        self.pending = []

    def add_next_tick_callback(self, callback):
        self.pending.append(callback)


def test_runs_happen_off_the_caller_thread_and_overtaken_runs_are_not_drawn(dash):
    doc = FakeDoc()
    dash._doc = doc
    drawn = dash.runs_drawn
    for seed in range(1, 6):  # five quick changes
        dash.widgets["seed"].value = seed
    deadline = time.time() + 10
    while (dash._running or not doc.pending) and time.time() < deadline:
        time.sleep(0.01)
    for cb in doc.pending:
        cb()
    assert dash.runs_drawn == drawn + 1        # only the newest one is drawn
    assert dash.last.sim.seed == 5
    assert dash.runs_skipped >= 1


def test_downsampling_keeps_extremes_and_band_envelope():
    t = np.linspace(0, 100, 1_000_001)
    y = np.sin(t)
    y[123_456] = 50.0
    d = plots.line(t, y)
    assert d["t"].size <= plots.LINE_POINTS and d["y"].max() == 50.0
    assert np.array_equal(plots.line(t, y, uniform=False)["t"], d["t"])  # index-based == time-based
    y[5] = np.nan
    assert np.isfinite(plots.line(t, y)["y"]).all()
    y[5] = 0.0
    s = 0.1 + 0.05 * np.sin(37 * t) ** 2
    b = plots.band(t, y, s * s, factor=1.0)
    assert b["t"].size == 2 * plots.BAND_BINS and b["t"].dtype == np.float32
    assert b["hi"].max() == pytest.approx((y + s).max()) and b["lo"].min() == pytest.approx((y - s).min())
    # the drawn band contains the full-resolution one at every sample
    lo = np.interp(t, b["t"], b["lo"])
    hi = np.interp(t, b["t"], b["hi"])
    inside = (lo <= y - s + 1e-5) & (y + s - 1e-5 <= hi)
    assert inside[::1000].all()
    z = plots.band(t, None, s * s)  # an error band around zero
    assert np.allclose(z["hi"], -z["lo"]) and z["hi"].max() == pytest.approx(2 * s.max())
    short = plots.band(t[:50], y[:50], s[:50] ** 2)
    np.testing.assert_allclose(short["hi"], (y[:50] + 2 * s[:50]).astype(np.float32))


def test_a_tab_first_opened_after_an_outage_change_shows_the_outage_and_the_current_run(dash):
    dash.widgets["outage"].value = True  # drawn on the first tab, before the others' figures exist
    from bokeh.models import BoxAnnotation

    ins = next(i for i, t in enumerate(FIGURE_TABS) if "ins_x" in t.rows[0])
    assert "ins_x" not in dash.figs.figures
    dash.tabs.active = ins
    boxes = [m for m in dash.figs.figures["ins_x"].center if isinstance(m, BoxAnnotation)]
    assert [(b.visible, b.left, b.right) for b in boxes] == [(True, 40.0, 60.0)]
    for key in dash._tab_sources[ins]:
        assert dash._shows[key] == dash.last.serial and len(dash.figs.sources[key].data["t"]) > 0
