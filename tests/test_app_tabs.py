"""A tab's own refreshes are latest-wins like the main run: an older payload is never drawn
over a newer one, whether the newer one comes from a second move of the tab's own control or
from a run that finished meanwhile. The timing is made with events: a tab's ``prepare`` waits
at a gate until the test opens it."""

from __future__ import annotations

import contextlib
import threading

import numpy as np
import panel as pn
from bokeh.document import Document
from support.loop import run_callback

from app.page.dashboard import Dashboard
from app.server import scheduler
from app.views import TabView
from app.views.registry import TABS, make_tabs

WAIT_S = 10.0


class LoopDoc(Document):
    """A session document whose next-tick callbacks run at once, one at a time, in the order
    they are added (as the server's event loop runs them)."""

    def __init__(self):
        super().__init__()
        self._lock = threading.RLock()

    def add_next_tick_callback(self, callback):
        with self._lock:
            run_callback(callback)


class Gated(TabView):
    """A tab with one local setting ``n``; its payload is ``(n, run serial)``. ``prepare`` waits
    at ``gates[(n, serial)]`` when there is one; ``show`` records the payload and sets the
    ``drawn`` events whose predicate it meets."""

    title = "Gated"

    def __init__(self):
        self.n = 0
        self.gates: dict[tuple[int, int], threading.Event] = {}
        self.started: dict[tuple[int, int], threading.Event] = {}
        self.shown: list[tuple[int, int]] = []
        self.waiters: list[tuple[object, threading.Event]] = []

    def build(self, ctx):
        self.ctx = ctx
        return pn.pane.HTML("")

    def gate(self, n: int, serial: int) -> threading.Event:
        """Hold ``prepare`` for ``(n, serial)`` until the returned event is set."""
        self.started[(n, serial)] = threading.Event()
        self.gates[(n, serial)] = threading.Event()
        return self.gates[(n, serial)]

    def drawn(self, pred) -> threading.Event:
        """An event set once a payload meeting ``pred`` is shown."""
        ev = threading.Event()
        self.waiters.append((pred, ev))
        return ev

    def prepare(self, run):
        key = (self.n, run.serial)
        if key in self.gates:
            self.started[key].set()
            self.gates[key].wait(WAIT_S)
        return key

    def show(self, payload):
        self.shown.append(payload)
        for pred, ev in self.waiters:
            if pred(payload):
                ev.set()


@contextlib.contextmanager
def served(d: Dashboard):
    """``d`` as a served session: its work on a pool of two threads, its drawing through a
    :class:`LoopDoc`. On leaving, the pool's jobs are waited for."""
    scheduler.configure(2)
    try:
        d.runs.doc = LoopDoc()
        yield
    finally:
        scheduler.run_pool().shutdown(wait=True)
        scheduler.configure()


def gated_dashboard() -> tuple[Dashboard, Gated]:
    g = Gated()
    d = Dashboard(tabs=[*make_tabs(TABS[:1]), g])
    d.open_tab("Gated")
    assert g.shown and g.shown[-1] == (0, d.last.serial)
    return d, g


def test_two_quick_moves_of_a_tabs_control_draw_only_the_newer():
    d, g = gated_dashboard()
    serial = d.last.serial
    with served(d):
        gate = g.gate(1, serial)
        newer = g.drawn(lambda p: p[0] == 2)
        g.n = 1
        g.ctx.rerun()
        assert g.started[(1, serial)].wait(WAIT_S)  # the first move is being prepared
        g.n = 2
        g.ctx.rerun()  # the second move, before the first is drawn
        gate.set()
        assert newer.wait(WAIT_S)
    assert g.shown[-1] == (2, serial)
    assert (1, serial) not in g.shown  # the older refresh was never drawn


def test_a_tab_refresh_overtaken_by_a_run_is_not_drawn_over_it():
    d, g = gated_dashboard()
    old = d.last.serial
    with served(d):
        gate = g.gate(1, old)
        newer = g.drawn(lambda p: p[1] != old)
        g.n = 1
        g.ctx.rerun()
        assert g.started[(1, old)].wait(WAIT_S)  # the tab prepares for the run on screen ...
        d.set("seed", 5)  # ... when a change starts a new run
        gate.set()
        assert newer.wait(WAIT_S)
    assert d.last.sim.seed == 5
    assert g.shown[-1] == (1, d.last.serial)
    assert (1, old) not in g.shown  # the payload of the older run was never drawn


def test_a_figure_payload_older_than_the_one_shown_is_not_drawn():
    d = Dashboard()
    estimates = d.views[0]
    older = estimates.prepare(d.last)  # e.g. a tab opened while a run was finishing
    d.set("seed", 3)
    newer = {k: np.array(s.data["y"], copy=True) for k, s in d.figs.sources.items() if "y" in s.data}
    estimates.show(older)  # arrives after the newer run was drawn
    for k in newer:
        np.testing.assert_array_equal(d.figs.sources[k].data["y"], newer[k], err_msg=k)
    assert d.shows("est_x") == d.last.serial > older["serial"]
