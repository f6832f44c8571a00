"""Server-side tests of the dashboard (no browser): validation, runs, plots data, URL, downloads."""

from __future__ import annotations

import gc
import os
import threading
import time
import weakref

import numpy as np
import panel as pn
import pytest
from bokeh.document import Document
from panel.io.location import Location
from support.loop import run_callback

import inscore
from app.figures import plots
from app.page import dashboard as dmod
from app.page.controls import Sidebar
from app.page.dashboard import WIDGET_NAMES, Dashboard, create_app
from app.server import scheduler
from app.views.figures import FigureView
from inscore.fields import FIELDS, PROFILE_USES

release = Dashboard.set  # what the page sends when a control is released (the browser debounces)


def figure_tabs(d: Dashboard) -> list[int]:
    return [i for i, v in enumerate(d.views) if isinstance(v, FigureView)]


def tab_sources(d: Dashboard, i: int) -> list[str]:
    return d.figs.sources_of(d.views[i].figure_keys()) if i in figure_tabs(d) else []


def show_tab_of(d: Dashboard, key: str) -> None:
    """Open the tab that draws source ``key`` (only the open tab's sources are kept current)."""
    if key not in tab_sources(d, d.tabs.active):
        d.open_tab(next(i for i in figure_tabs(d) if key in tab_sources(d, i)))


def ydata(d: Dashboard, key: str = "est_x") -> np.ndarray:
    show_tab_of(d, key)
    return np.array(d.figs.sources[key].data["y"], copy=True)


def at_url(search: str) -> Dashboard:
    """A dashboard that reads ``search`` as its page's URL (what a served session does)."""
    d = Dashboard()
    d.link.location = Location(search=search)
    return d


@pytest.fixture
def dash():
    return Dashboard()


def view(d: Dashboard, title: str):
    return next(v for v in d.views if v.title.startswith(title))


def test_create_app_gives_a_new_viewer_with_the_lab_run():
    a, b = create_app(), create_app()
    assert isinstance(a, pn.viewable.Viewer) and a is not b
    assert a.figs.sources["est_x"] is not b.figs.sources["est_x"]
    assert a.last.scenario == inscore.Scenario()
    assert a.error == "" and a.alert.visible is False


def test_every_plot_has_data_and_at_most_a_few_thousand_points(dash):
    # a new session makes and fills only the first tab's figures; another tab's figures are made
    # when it first opens, after its sources got the run on screen (never an empty plot)
    assert set(dash.figs.figures) == set(dash.views[0].figure_keys())
    assert all(len(dash.figs.sources[k].data["t"]) > 0 for k in tab_sources(dash, 0))
    assert len(dash.figs.sources["a_m"].data["t"]) == 0  # a hidden tab's source: filled when opened
    release(dash, "T1", 10 ** 0.2)
    assert set(dash.last.data) == set(tab_sources(dash, 0))
    assert "table" not in dash.last.texts and view(dash, "Errors").panes == {}
    for i in figure_tabs(dash):
        dash.open_tab(i)
        shown = [o.object for o in dash.tabs[i].select(pn.pane.Bokeh)]
        assert shown == [dash.figs.figures[k] for k in dash.views[i].figure_keys()]  # made once, in the tab
        n_items, n_figs = len(dash.tabs[i]), len(dash.figs.figures)
        dash.open_tab(0)
        dash.open_tab(i)  # opened again: the same figures, not a second set
        assert (len(dash.tabs[i]), len(dash.figs.figures)) == (n_items, n_figs)
        for key in tab_sources(dash, i):  # the compare tab runs its filters itself: filled too
            n = len(dash.figs.sources[key].data["t"])
            assert 0 < n <= 2 * plots.BAND_BINS + plots.LINE_POINTS, key
            assert dash.figs.sources[key].data["t"].dtype == np.float32
    assert "<td>x</td>" in view(dash, "Errors").panes["table"].object
    overlay = set(dash.figs.overlay_sources(dash.figs.figures))  # the smoother's: only when switched on
    assert set(dash.last.data) == set(dash.figs.sources) - overlay
    dash.open_tab(0)
    for key in tab_sources(dash, 0):
        assert dash.shows(key) == dash.last.serial


def test_control_titles_are_stable_and_come_from_the_fields():
    d = Dashboard()
    labels = [f["label"] for g in d.controls.spec for f in g["fields"]]
    assert labels == [f.label for f in FIELDS.values()]
    assert set(labels) | {"Lab values", "Download CSV", "Download NPZ"} == set(WIDGET_NAMES)
    assert {d.csv_button.label, d.npz_button.label} == {"Download CSV", "Download NPZ"}
    assert "h (s)" in labels and "duration (s)" in labels


def test_controls_run_top_down_as_the_lab_is_taught():
    order = [f["name"] for g in Dashboard().controls.spec for f in g["fields"]]
    assert order[:8] == ["sensor", "q1", "q2", "q3", "q4", "T1", "T2", "h"]
    assert order.index("mode") < order.index("tuning") < order.index("duration") < order.index("aid_interval")
    assert order.index("outage") < order.index("profile")


def test_bounds_are_the_control_range(dash):
    spec = {f["name"]: f for g in dash.controls.spec for f in g["fields"]}
    for name in ("h", "T1", "q1", "r2", "q_scale", "duration"):
        assert (spec[name]["lo"], spec[name]["hi"]) == dash.state.param[name].bounds == FIELDS[name].bounds
    assert spec["q1"]["scale"] == "log" and spec["duration"]["scale"] == "linear"


def test_the_sidebar_is_one_model_and_the_page_far_fewer_than_before():
    doc = Document()
    from panel.io.state import set_curdoc

    with set_curdoc(doc):
        d = Dashboard()
        d.__panel__().server_doc(doc)
    kinds = [type(m).__name__ for m in doc.models]
    assert kinds.count("Slider") == kinds.count("Select") == 0 and "Sidebar" in " ".join(kinds)
    figure_models = set().union(*(f.references() for f in d.figs.figures.values()))
    assert len(doc.models) - len(figure_models) < 60  # a model per control would be more


@pytest.mark.parametrize("name, value", [("h", 10 ** -1.5), ("T1", 10 ** 0.5), ("q1", 0.1), ("r1", 0.01),
                                          ("duration", 50.0), ("aid_interval", 0.2)])
def test_each_slider_changes_the_plotted_data(dash, name, value):
    before = {k: ydata(dash, k) for k in ("est_x", "b1", "err_theta", "a_m")}
    release(dash, name, value)
    assert dash.error == ""
    after = {k: ydata(dash, k) for k in before}
    assert any(before[k].shape != after[k].shape or not np.array_equal(before[k], after[k])
               for k in before), name


@pytest.mark.parametrize("name, value", [("profile", "sine"), ("seed", 7), ("discretization", "exact"),
                                         ("outage", True), ("tuning", "mistuned")])
def test_each_other_control_changes_the_run(dash, name, value):
    if name == "tuning":
        release(dash, "q_scale", 10.0)  # 10x Q, takes effect once mistuned
    key = "est_x" if name == "profile" else "err_x"  # a linear filter's error ignores the motion
    before = ydata(dash, key)
    release(dash, name, value)
    assert getattr(dash.state, name) == value and dash.error == ""
    assert not np.array_equal(before, ydata(dash, key))


def test_invalid_combination_shows_the_engine_message_and_keeps_the_plots(dash):
    release(dash, "T2", 0.01)
    good = ydata(dash)
    drawn = dash.runs_drawn
    release(dash, "h", 0.05)  # Euler with h >= 2 T2: unstable
    assert dash.alert.visible and "unstable" in dash.alert.object and "T2" in dash.alert.object
    assert dash.runs_drawn == drawn and np.array_equal(good, ydata(dash))
    release(dash, "discretization", "exact")  # the next valid value recovers
    assert not dash.alert.visible and dash.runs_drawn == drawn + 1
    assert dash.last.scenario.h == pytest.approx(0.05)


@pytest.mark.parametrize("name, raw", [("duration", 1e9), ("duration", float("nan")), ("h", 1e9),
                                        ("h", float("inf")), ("T1", 1e-50), ("outage_window", [70, 20]),
                                        ("duration", -3.0), ("seed", 2**40), ("seed", 2.5),
                                        ("profile", "orbit"), ("mode", 42), ("outage", "maybe")])
def test_out_of_range_values_are_refused_with_a_sentence_and_put_back(dash, name, raw):
    before = getattr(dash.state, name)
    good = ydata(dash)
    release(dash, name, raw)
    assert getattr(dash.state, name) == before
    assert dash.alert.visible and "not allowed" in dash.alert.object
    assert FIELDS[name].label in dash.alert.object and "Traceback" not in dash.alert.object
    assert np.array_equal(good, ydata(dash))
    shown = getattr(dash.controls, name)
    assert (tuple(shown) if isinstance(before, tuple) else shown) == before  # the control put back
    release(dash, "T1", 1.0)  # the session keeps working
    assert not dash.alert.visible and dash.state.T1 == 1.0


def test_run_size_is_limited_for_a_shared_server(dash):
    release(dash, "duration", 1000.0)
    release(dash, "h", 1e-4)  # 1e7 steps
    assert dash.alert.visible and f"{dmod.DASHBOARD_MAX_STEPS:,}" in dash.alert.object
    assert dash.last.scenario.n_steps == 100_001


def test_compare_mode_shows_the_difference_and_explains_it(dash):
    release(dash, "mode", "compare")
    show_tab_of(dash, "diff_x")
    assert dash.last.max_diff < 1e-9
    text = view(dash, "Compare").panes["compare"].object
    assert "Largest difference" in text and "rounding" in text
    diff = np.concatenate([dash.figs.sources[f"diff_{s}"].data["y"] for s in inscore.STATE_NAMES])
    assert diff.size > 0 and np.max(np.abs(diff)) < 1e-9


def test_the_compare_tab_runs_the_three_filters_itself(dash):
    release(dash, "mode", "indirect-feedback")  # not compare
    assert set(dash.last.ests) == {"indirect-feedback"}
    show_tab_of(dash, "cmp_err_ff")
    assert set(dash.last.ests) == set(inscore.MODES)
    for key in tab_sources(dash, dash.tabs.active):
        assert len(dash.figs.sources[key].data["t"]) > 0, key
    direct = inscore.run_filter(dash.last.sim, "direct", dash.last.tuning)
    err = direct.x_hat[:, 0] - dash.last.sim.x
    assert dash.figs.sources["cmp_err_direct"].data["y"].max() == pytest.approx(err.max(), rel=1e-5)
    assert "Largest difference" in view(dash, "Compare").panes["compare"].object
    release(dash, "seed", 4)  # a new run while the compare tab is open: it is redrawn
    assert dash.shows("diff_x") == dash.last.serial and dash.last.sim.seed == 4


def test_lab_values_resets_everything(dash):
    release(dash, "h", 1e-3)
    release(dash, "mode", "compare")
    release(dash, "seed", 3)
    dash.controls.press_reset()
    assert (dash.state.h, dash.state.mode, dash.state.seed) == (0.01, "direct", 0)
    assert (dash.controls.h, dash.controls.mode, dash.controls.seed) == (0.01, "direct", 0)
    assert dash.last.scenario == inscore.Scenario()


def test_load_sets_every_parameter_from_a_scenario(dash):
    sc = inscore.Scenario(h=0.005, duration=30, aid_interval=0.05, T1=2.0, T2=1.0, q1=0.02,
                          profile="step", amplitude=1.2, rate_amplitude=-0.1, step_time=4.0,
                          outages=((5.0, 10.0), (20.0, 22.0)), discretization="exact")
    dash.load(sc, inscore.Tuning(q_scale=4.0, R=(0.002, 1e-4)))
    s = dash.state
    assert (s.h, s.duration, s.T1, s.profile, s.discretization) == (0.005, 30, 2.0, "step", "exact")
    assert (s.amplitude, s.rate_amplitude, s.step_time) == (1.2, -0.1, 4.0)
    assert s.outage and s.outage_window == (5.0, 10.0) and s.tuning == "mistuned"
    assert dash.last.scenario == sc and dash.last.tuning.q_scale == 4.0
    assert dash.last.tuning.R == (0.002, 1e-4)
    q = dash.state.query()
    assert q["more_outages"] == "20-22" and q["R"] == "0.002,0.0001" and q["step_time"] == "4"
    assert dash.controls.h == 0.005


def test_explore_starts_from_the_current_view(dash):
    release(dash, "T1", 2.0)
    release(dash, "outage", True)
    release(dash, "tuning", "mistuned")
    release(dash, "q_scale", 4.0)
    dash.load(dash.last.scenario.replace(outages=((40.0, 60.0), (70.0, 80.0))), dash.last.tuning)
    i = [v.title for v in dash.views].index("Explore")
    dash.open_tab(i)
    explore = dash.views[i].view
    explore.param.update(x_field="r_scale", y_field="p0_scale", x_count=2, y_count=2, runs=1)
    point = explore.make_plan().points[0]
    assert point.scenario == dash.last.scenario  # T1, outages (both windows), everything
    assert point.scenario.T1 == 2.0 and point.scenario.outages == ((40.0, 60.0), (70.0, 80.0))
    assert point.tuning.q_scale == 4.0  # the tuning on screen; the swept fields replaced


def test_the_discretization_note_quotes_euler_inflation_and_the_scenario_notes(dash):
    infl = inscore.euler_variance_inflation(0.01, 0.2)
    assert f"+{100 * (infl - 1):.1f}%" in dash.note.object and "Note:" not in dash.note.object
    release(dash, "T2", 0.05)  # h/2T2 = 10 %: Scenario.notes() says so
    assert dash.last.scenario.notes() and "Note: Forward Euler" in dash.note.object
    release(dash, "discretization", "exact")
    assert "no variance inflation" in dash.note.object


def test_no_code_path_silences_warnings_process_wide():
    import inspect

    from app.page import controls, results, urlstate
    from app.views.explore import sweep as explore

    for mod in (dmod, results, controls, urlstate, explore, scheduler):
        src = inspect.getsource(mod)
        assert "catch_warnings" not in src and "simplefilter" not in src, mod.__name__


def test_summary_table_has_rmse_and_sigma_per_state(dash):
    show_tab_of(dash, "nees")
    table = view(dash, "Errors").panes["table"].object
    for s in inscore.STATE_NAMES:
        assert f"<td>{s}</td>" in table
    assert "NEES" in table and "NIS" in table


def test_url_query_round_trip_and_bad_link_values():
    d = at_url("?h=0.005&duration=1e9&mode=compare&outage=true&outage_window=10,20&seed=abc")
    errors = d.read_url()
    s = d.state
    assert (s.h, s.mode, s.outage, s.outage_window) == (0.005, "compare", True, (10.0, 20.0))
    assert d.state.duration == 100.0 and len(errors) == 2
    assert any("duration" in e for e in errors) and any("seed" in e for e in errors)
    d.write_url()
    q = d.link.location.query_params
    assert float(q["h"]) == 0.005 and q["mode"] == "compare"
    release(d, "T1", 1.0)
    assert float(d.link.location.query_params["T1"]) == 1.0


def test_every_field_is_a_url_key():
    q = Dashboard().state.query()
    assert set(FIELDS) <= set(q)
    # One page with every key. Every key is read: each one's value is taken, and a value it
    # refuses is named by its label (an unknown key is ignored).
    assert at_url("?" + "&".join(f"{name}={q[name]}" for name in FIELDS)).read_url() == []
    refused = at_url("?" + "&".join(f"{name}=bogus" for name in FIELDS)).read_url()
    assert len(refused) == len(FIELDS), refused
    for name, f in FIELDS.items():
        label = f.label.removesuffix(f" ({f.unit})") if f.unit else f.label
        assert any(m.startswith(f"{label} ") for m in refused), (name, refused)


def test_profile_controls_are_shown_where_they_matter_and_change_the_truth(dash):
    shown = lambda: {n for n in PROFILE_USES if n not in dash.controls.state['hidden_fields']}  # noqa: E731
    assert shown() == set()  # the lab's profile has fixed numbers
    release(dash, "profile", "sine")
    assert shown() == {"amplitude", "rate_amplitude", "frequency"}
    assert "2 pi f = 1 rad/s" in dash.controls.state["side"]["frequency"]  # the lab's 1 rad/s
    for name, value, key in (("amplitude", 2.0, "a"), ("rate_amplitude", -0.5, "omega"),
                             ("frequency", 0.5, "a")):
        before = ydata(dash, key)
        release(dash, name, value)
        assert getattr(dash.last.scenario, name) == value and dash.error == ""
        assert not np.array_equal(before, ydata(dash, key)), name
    release(dash, "profile", "step")
    assert shown() == {"amplitude", "rate_amplitude", "step_time"}
    before = ydata(dash, "a")
    release(dash, "step_time", 30.0)
    a = dash.last.sim.a
    assert a[dash.last.sim.t < 30].max() == 0 and a[dash.last.sim.t >= 30].min() == 2.0
    assert not np.array_equal(before, ydata(dash, "a"))
    release(dash, "amplitude", 9.0)  # validated like the rest
    assert dash.alert.visible and "amplitude (m/s^2) = 9 m/s^2 is not allowed" in dash.alert.object
    release(dash, "duration", 20.0)  # the step slider follows the run's length
    assert dash.controls.state["limits"]["step_time"] == [0.0, 30.0] and "no step" in dash.status.object
    release(dash, "step_time", 5.0)
    assert dash.controls.state["limits"]["step_time"] == [0.0, 20.0]
    assert {"q_scale", "outage_window"} <= set(dash.controls.state["disabled_fields"])
    release(dash, "tuning", "mistuned")
    assert "q_scale" not in dash.controls.state["disabled_fields"]


def test_url_holds_profile_parameters_and_the_extras_of_load():
    d = at_url("?profile=sine&amplitude=1.5&frequency=0.5&Q=0.02,0.16,0.0025,0.1"
               "&R=0.002,4e-5&outage=true&outage_window=10,20&more_outages=70-80&foo=bar")
    assert d.read_url() == []
    sc, tu = d.last.scenario, d.last.tuning
    assert (sc.profile, sc.amplitude, sc.frequency) == ("sine", 1.5, 0.5)
    assert tu.Q == (0.02, 0.16, 0.0025, 0.1) and tu.R == (0.002, 4e-5)
    assert sc.outages == ((10.0, 20.0), (70.0, 80.0))
    assert "its own (0.02, 0.16, 0.0025, 0.1)" in d.controls.state["side"]["q_scale"]
    d.write_url()
    q = d.link.location.query_params
    assert q["Q"] == "0.02,0.16,0.0025,0.1" and q["more_outages"] == "70-80" and float(q["amplitude"]) == 1.5
    assert q["foo"] == "bar"  # not ours: kept
    d.reset()  # Lab values: the extras leave the URL; the lab frequency 1/(2 pi) is written in full
    q = d.link.location.query_params
    assert "Q" not in q and "more_outages" not in q and float(q["frequency"]) == inscore.Scenario().frequency
    assert d.last.scenario == inscore.Scenario() and d.last.tuning == inscore.Tuning()
    d.link.location = Location(search="?Q=1,2&R=a,b&more_outages=5-3&frequency=-1")
    errors = d.read_url()
    assert len(errors) == 4 and "Q = '1,2' is not allowed: give 4 numbers" in errors[1]
    assert any("more_outages" in e and "start < end" in e for e in errors)
    assert "Q" not in d.state.query() and d.state.frequency == inscore.Scenario().frequency


def test_downloads_give_the_engines_csv_and_npz(dash, tmp_path):
    csv = dash.download("csv").getvalue().decode()
    assert csv.splitlines()[0].startswith("t,x,v,b1,theta,b2")
    assert len(csv.splitlines()) == dash.last.scenario.n_steps + 1
    path = tmp_path / "run.npz"
    path.write_bytes(dash.download("npz").getvalue())
    d = inscore.load_npz(path)
    np.testing.assert_array_equal(d["x_hat"], dash.last.est.x_hat)
    assert dash.npz_button.callback().getvalue() == path.read_bytes()  # what the button sends


def test_an_old_run_is_freed_once_it_is_off_screen(dash):
    first = weakref.ref(dash.last)  # the first run fills every tab, then a change replaces it
    release(dash, "T1", 10 ** 0.2)
    gc.collect()
    assert first() is None and dash.last.serial > 0


def test_two_sessions_are_isolated():
    a, b = Dashboard(), Dashboard()
    before = ydata(b)
    release(a, "seed", 9)
    release(a, "h", 10 ** -2.5)
    assert b.state.seed == 0 and b.state.h == 0.01 and np.array_equal(before, ydata(b))
    assert b.controls is not a.controls and b.controls.seed == 0


def test_a_value_from_the_page_commits_at_once_without_a_server_timer(dash):
    threads = threading.active_count()
    dash.controls.send("T1", 2.0)  # the browser debounces; the server commits what it gets
    assert dash.state.T1 == 2.0 and dash.last.scenario.T1 == 2.0
    assert threading.active_count() == threads  # no timer thread per drag
    assert isinstance(dash.controls, Sidebar)


class FakeDoc(Document):
    """A document whose next-tick callbacks are collected, as on the server's event loop."""

    def __init__(self):
        super().__init__()
        self.pending = []
        self.threads = []

    def add_next_tick_callback(self, callback):
        self.threads.append(threading.current_thread())
        self.pending.append(callback)


def test_runs_happen_off_the_caller_thread_and_overtaken_runs_are_not_drawn(dash):
    doc = FakeDoc()
    dash.runs.doc = doc
    drawn = dash.runs_drawn
    for seed in range(1, 6):  # five quick changes
        release(dash, "seed", seed)
    deadline = time.time() + 10
    while (dash.runs.running or not doc.pending) and time.time() < deadline:
        time.sleep(0.01)
    assert all(t is not threading.main_thread() for t in doc.threads)  # handed over by workers
    assert dash.runs_drawn == drawn  # nothing drawn off the document's thread
    for cb in doc.pending:
        run_callback(cb)
    assert dash.runs_drawn == drawn + 1        # only the newest one is drawn
    assert dash.last.sim.seed == 5
    assert dash.runs_skipped >= 1


def test_one_setting_sizes_the_run_pool_and_the_sweep_slots():
    cores = os.cpu_count() or 1
    assert scheduler.compute_threads() == cores  # --num-threads 0 (the default): every core
    assert scheduler.compute_threads(64) == cores and scheduler.compute_threads(0) == cores
    try:
        assert scheduler.configure(1) == 1 == scheduler.pool_size()  # e.g. --num-threads 1
        slots = scheduler.sweep_slots()
        assert slots.acquire(blocking=False) and not slots.acquire(blocking=False)  # one sweep at a time
        slots.release()
        d = Dashboard()
        release(d, "seed", 3)  # runs go through the resized pool
        assert d.last.sim.seed == 3
    finally:
        scheduler.configure()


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
    release(dash, "outage", True)  # drawn on the first tab, before the others' figures exist
    from bokeh.models import BoxAnnotation

    ins = [v.title for v in dash.views].index("INS drift and outages")
    assert "ins_x" not in dash.figs.figures
    dash.open_tab(ins)
    boxes = [m for m in dash.figs.figures["ins_x"].center if isinstance(m, BoxAnnotation)]
    assert [(b.visible, b.left, b.right) for b in boxes] == [(True, 40.0, 60.0)]
    for key in tab_sources(dash, ins):
        assert dash.shows(key) == dash.last.serial and len(dash.figs.sources[key].data["t"]) > 0


def test_a_new_tab_is_one_more_view_in_the_list():
    from app.views import TabView
    from app.views.registry import TABS, make_tabs

    class Hello(TabView):
        title = "Hello"
        text = "A tab written by someone else."

        def build(self, ctx):
            self.pane = pn.pane.HTML("")
            return self.pane

        def prepare(self, run):
            return f"{run.scenario.n_steps} steps"

        def show(self, payload):
            self.pane.object = payload

    hello = Hello()
    d = Dashboard(tabs=[*make_tabs(TABS), hello])
    assert [t.name for t in d.tabs] == [v.title for v in d.views] and d.tabs[-1].name == "Hello"
    d.open_tab("Hello")
    assert hello.pane.object == "10001 steps"
    release(d, "duration", 50.0)
    assert hello.pane.object == "5001 steps"  # the open tab follows every run


def test_every_registered_tab_builds_and_a_broken_one_fails_outside_a_server():
    """The registry lists classes (an import error fails the import of the dashboard); every
    tab builds its content when opened; a tab whose build raises raises here (a served page
    would log it and show one sentence instead)."""
    from app.views import TabView
    from app.views.registry import TABS, make_tabs

    assert all(isinstance(cls, type) and issubclass(cls, TabView) for cls in TABS)
    d = Dashboard()
    assert [type(v) for v in d.views] == list(TABS)
    for i in range(len(d.views)):
        d.open_tab(i)
        assert len(d.tabs[i]) == 2, d.views[i].title  # its text, then its content

    class Broken(TabView):
        title = "Broken"

        def build(self, ctx):
            raise RuntimeError("a bug in a tab")

    with pytest.raises(RuntimeError, match="a bug in a tab"):
        Dashboard(tabs=[Broken()])
    with pytest.raises(RuntimeError, match="a bug in a tab"):
        Dashboard(tabs=[*make_tabs(TABS[:1]), Broken()]).open_tab("Broken")


def test_errors_table_has_the_smoothed_rmse_column():
    import inscore
    from app.page.results import compute
    from inscore.fields import FIELDS

    r = compute({k: f.default for k, f in FIELDS.items()})
    html = r.table
    assert "smoothed RMSE (RTS)" in html
    sm = inscore.rmse(r.sim.x_true, inscore.smooth(r.est).x_s)
    assert f"{sm[0]:.3g}" in html


def test_a_change_in_another_thread_while_the_controls_sync_is_not_lost():
    """Under CPU contention Panel processes a session's next change in a second callback
    thread while the first is still putting the controls in line with the state. The second
    change must neither be lost nor taken for the first's own echo. Thread A moves q1, which
    sets the sensor grade to "custom" on the controls, and is held there; meanwhile T1 comes
    from the page."""
    d = Dashboard()
    in_sync, release = threading.Event(), threading.Event()

    def hold_the_sync(event):
        if event.new == "custom":
            in_sync.set()
            release.wait(10)

    d.controls.param.watch(hold_the_sync, ["sensor"])
    first = threading.Thread(target=d.set, args=("q1", 0.02))
    first.start()
    assert in_sync.wait(10)
    threading.Timer(0.5, release.set).start()  # the second change waits for the lock, not forever
    d.set("T1", 1.5)
    first.join(10)
    assert (d.state.q1, d.state.sensor, d.state.T1) == (0.02, "custom", 1.5)
    assert d.last.values["T1"] == 1.5  # ... and it ran
