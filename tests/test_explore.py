"""The Explore tab, server-side: sweep on a thread, heatmaps, click-to-load, cancel, one at a time.

Small sweeps of 5 s scenarios.
"""

from __future__ import annotations

import socket
import threading
import time

import panel as pn
import pytest
from panel.io.state import set_curdoc
from support.loop import run_callback

import inscore
from app.server import scheduler
from app.views.explore import ExploreView
from inscore.sweep import run_sweep

SHORT = inscore.Scenario(duration=5.0)


def _view(**kw):
    loaded = []
    kw = {"x_count": 3, "y_count": 3, "runs": 3, **kw}
    v = ExploreView(on_load=lambda sc, tu: loaded.append((sc, tu)),
                    base=lambda: (SHORT, inscore.Tuning()), **kw)
    v.__panel__()
    return v, loaded


def test_layout_has_two_bokeh_heatmaps_and_controls():
    v, _ = _view()
    layout = v.__panel__()
    assert layout is v.__panel__()  # built once per session
    bokeh = [o for o in layout.select(pn.pane.Bokeh)]
    assert [b.object for b in bokeh] == [v.rmse_figure, v.consistency_figure]
    names = {w.label for w in layout.select(pn.widgets.Button)}
    assert names == {"Run sweep", "Cancel"}
    assert ExploreView(on_load=print) is not None  # the constructor the dashboard uses


def test_sweep_fills_heatmaps_with_the_engine_numbers_and_a_click_loads_the_point():
    v, loaded = _view()
    assert v.start()
    assert v.join(60) and not v.running
    assert v.status.startswith("Done: 9 points x 3 runs")
    d = v.cells
    assert len(d["i"]) == 9 and set(d["state"]) == {"ok"}
    plan = v.make_plan()
    ref = {r["q_scale"]: r for r in run_sweep(plan, workers=1).rows if r["r_scale"] == 1.0}
    xs, ys = plan.grids[0][1], plan.grids[1][1]
    assert xs == (0.01, 1.0, 100.0) and ys == (0.01, 1.0, 100.0)
    cell = 1 * 3 + 1  # i = 1 (q_scale = 1), j = 1 (r_scale = 1)
    assert (d["i"][cell], d["j"][cell]) == (1, 1)
    assert d["rmse"][cell] == ref[1.0]["rmse_x"] and d["cons"][cell] == ref[1.0]["nees_inside"]
    assert d["rmse_txt"][cell] == f"{ref[1.0]['rmse_x']:.3g}"
    # the matched point is the most consistent cell
    assert d["cons"][cell] == max(d["cons"])
    # the bar follows the points, the buttons the state
    assert v.progress.value == 9 and v.run_button.disabled is False and v.cancel_button.disabled
    # another state, another consistency measure: recoloured in place
    v.rmse_state = "b2"
    v.consistency = "NIS inside its 95% band"
    assert v.cells["rmse"][cell] == ref[1.0]["rmse_b2"]
    assert v.cells["cons"][cell] == ref[1.0]["nis_inside"]
    assert "b2" in v.rmse_figure.title.text
    # click a cell: on_load gets that point's Scenario and Tuning
    v.select(2 * 3 + 0)  # q_scale = 100, r_scale = 0.01
    sc, tu = loaded[-1]
    assert tu == inscore.Tuning(q_scale=100.0, r_scale=0.01) and sc == SHORT
    assert "Loaded q_scale = 100, r_scale = 0.01" in v.status


def test_scenario_axes_and_a_sweep_the_engine_refuses():
    v, loaded = _view(x_field="T1", y_field="aid_interval")
    assert (v.x_start, v.x_stop, v.x_log) == (0.05, 5.0, True)  # around the current T1 = 0.5 s
    v.x_start, v.x_stop, v.x_log = 0.2, 1.0, False
    v.y_start, v.y_stop, v.y_count, v.y_log = 0.01, 0.05, 2, False
    assert v.start() and v.join(60)
    v.select(3)  # i = 1 (T1 = 0.6), j = 1 (aid_interval = 0.05)
    sc, tu = loaded[-1]
    assert (sc.T1, sc.aid_interval, sc.duration) == (0.6, 0.05, 5.0) and tu == inscore.Tuning()
    # a point the engine refuses: a clear sentence, nothing started
    v.x_start, v.x_stop = 0.001, 0.01  # T1 = 0.001 s: Euler unstable at h = 0.01 s
    assert not v.start() and not v.running
    assert v.status.startswith("Not run: the sweep point 1 of") and "unstable" in v.status


@pytest.mark.parametrize("change, words", [
    ({"y_field": "q_scale"}, "choose two different parameters"),
    ({"x_start": 0.0}, "log range needs START and STOP > 0"),
    ({"x_start": 1.0, "x_stop": 1.0}, "copies of one value"),
    ({"runs": 500, "x_count": 15, "y_count": 15}, "over the Explore tab's limit"),
])
def test_bad_settings_say_why_and_run_nothing(change, words):
    v, _ = _view()
    if "runs" in change:
        v = ExploreView(on_load=print)  # the lab's 100 s scenario: 225 x 500 x 10001 steps
    v.param.update(**change)
    assert not v.start()
    assert v.status.startswith("Not run: ") and words in v.status
    assert "Traceback" not in v.status and v._thread is None


def test_one_sweep_per_session_and_cancel():
    v, _ = _view(runs=40, x_count=6, y_count=6)
    assert v.start()
    assert not v.start() and "already running" in v.status
    v.cancel()
    assert v.join(60) and not v.running
    assert v.status.startswith("Cancelled after") and v.done < 36
    assert v.start() and v.join(120)  # a new one may start afterwards
    assert v.done == 36 and v.status.startswith("Done")


def test_server_wide_limit():
    try:
        scheduler.configure(1)  # one thread for the server's compute (e.g. --num-threads 1)
        sem = scheduler.sweep_slots()
        assert sem.acquire(blocking=False)  # another session's sweep holds the only slot
        v, _ = _view()
        assert not v.start() and "running 1 sweeps already; try again" in v.status
        sem.release()
        assert v.start() and v.join(60)
    finally:
        scheduler.configure()


def test_thread_hands_updates_to_the_event_loop():
    """With a server session, the sweep thread only schedules callbacks; they change the models."""
    scheduled = []

    class FakeDoc:
        session_context = object()

        def add_next_tick_callback(self, cb):
            scheduled.append((threading.current_thread(), cb))

    v, _ = _view()
    with set_curdoc(FakeDoc()):
        assert v.start()
    assert v.join(60)
    from_worker = [t for t, _ in scheduled if t is not threading.main_thread()]
    assert from_worker and all(t.name.startswith("inscore-explore-") for t in from_worker)
    assert "ok" not in v.cells["state"] and v.running  # nothing drawn by the thread itself
    for _, cb in scheduled:  # what the event loop would do, in order
        run_callback(cb)
    assert set(v.cells["state"]) == {"ok"} and not v.running and v.status.startswith("Done")


def test_superseded_results_are_dropped_and_failures_shown(monkeypatch):
    v, loaded = _view()
    assert v.start() and v.join(60)
    v.apply_batch(v.token - 1, [(0, {"status": "ok"})], "stale")  # an old sweep's late batch
    assert v.status.startswith("Done")
    import inscore.sweep as sw

    real = sw.execute.run_monte_carlo

    def flaky(scenario, tuning=None, **kw):
        if tuning.q_scale == 100.0:
            raise FloatingPointError("overflow")
        return real(scenario, tuning=tuning, **kw)

    monkeypatch.setattr(sw.execute, "run_monte_carlo", flaky)
    assert v.start() and v.join(60)
    assert "3 failed" in v.status
    d = v.cells
    assert d["state"].count("failed") == 3 and "FloatingPointError: overflow" in d["error"]
    assert d["rmse_txt"][8] == "failed"

    def refuse(sc, tu):
        raise inscore.InscoreValueError("duration = 5 is too short for this view.", "duration")

    v.on_load = refuse
    v.select(0)
    assert v.status.startswith("Could not load q_scale = 0.01, r_scale = 0.01: duration")


# --------------------------------------------------------------------------- browser
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


CELL_JS = """() => {
  for (const root of Bokeh.index.roots) {
    const stack = [root];
    while (stack.length) {
      const v = stack.pop();
      if (v.frame && v.model.title && v.model.title.text.startsWith('RMSE'))
        return [v.frame.x_scale.compute(2), v.frame.y_scale.compute(0)];
      stack.push(...(v.child_views || []));
    }
  }
  return null; }"""


@pytest.mark.browser
def test_browser_run_and_click_a_cell(monkeypatch):
    """Served as `inscore dashboard` serves it: Panel's callbacks on the event loop (no thread
    pool of Panel's), the sweep on its own thread."""
    from playwright.sync_api import sync_playwright

    monkeypatch.setattr(pn.config, "nthreads", None)

    loaded = []
    port = _free_port()

    def app():
        return ExploreView(on_load=lambda sc, tu: loaded.append(tu), base=lambda: (SHORT, inscore.Tuning()),
                           x_count=3, y_count=3, runs=2).__panel__()

    server = pn.serve({"/": app}, port=port, address="127.0.0.1", threaded=True, show=False)
    failure = []

    def drive():
        """The browser, on its own thread: a session-wide Playwright elsewhere owns the main one."""
        try:
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=[
                    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                    "--disable-background-networking", "--disable-component-update", "--disable-sync"])
                try:
                    page = browser.new_page(viewport={"width": 1300, "height": 800})
                    page.goto(f"http://127.0.0.1:{port}/", timeout=30000)
                    page.get_by_role("button", name="Run sweep").click(timeout=30000)
                    page.wait_for_selector("text=Done: 9 points", timeout=60000)
                    # the screen position of cell (i=2, j=0) of the RMSE heatmap, from Bokeh's scales
                    pos = page.evaluate(CELL_JS)
                    assert pos is not None
                    box = page.locator("canvas").first.bounding_box()
                    page.mouse.click(box["x"] + pos[0], box["y"] + pos[1])
                    page.wait_for_selector("text=Loaded q_scale = 100, r_scale = 0.01", timeout=20000)
                finally:
                    browser.close()
        except BaseException as exc:  # re-raised on the test's thread
            failure.append(exc)

    try:
        t = threading.Thread(target=drive, name="explore-browser")
        t.start()
        t.join(180)
        assert not t.is_alive(), "the browser test did not finish in 180 s"
    finally:
        server.stop()
    if failure:
        raise failure[0]
    deadline = time.monotonic() + 5
    while not loaded and time.monotonic() < deadline:
        time.sleep(0.05)
    assert loaded == [inscore.Tuning(q_scale=100.0, r_scale=0.01)]
