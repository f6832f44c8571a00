"""The dashboard's "Explore" tab: a two-parameter Monte Carlo sweep with heatmaps.

The user picks two fields (any numeric :class:`~inscore.Scenario` or
:class:`~inscore.Tuning` field) and their ranges, and runs a sweep
(:mod:`inscore.sweep`) on a background thread: progress is shown, the sweep can be
cancelled, and a session runs one sweep at a time (the server at most one per core).
Two heatmaps fill in as the points finish: the RMSE of a chosen state and the NEES
(or NIS) consistency, i.e. the fraction of the time the run-averaged NEES lies inside
its 95% chi-square band. Clicking a cell calls ``on_load(scenario, tuning)`` with that
point, which the dashboard loads into its main view. This module runs the sweep and holds
its state; what the tab draws (the heatmaps, the layout) is :mod:`app.views.explore.heatmaps`.

Thread safety: the sweep thread never touches a Bokeh model or a widget itself; it
hands each batch of finished rows to the session's event loop with
``Document.add_next_tick_callback`` (the document lock is held there), and the
results of a superseded or cancelled sweep are dropped by a run token.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from functools import partial

import panel as pn
import param
from panel.io.state import set_curdoc

import inscore
from inscore.sweep import FIELDS, parse_grid, plan_sweep, run_sweep

from ...server import scheduler
from ..messages import clip
from .heatmaps import CONSISTENCY, SweepHeatmaps, explore_layout, short

__all__ = ["CONSISTENCY", "MAX_POINTS_PER_AXIS", "MAX_RUN_STEPS", "NUMERIC_FIELDS", "ExploreView",
           "default_range"]

#: Largest number of values per axis of the Explore grid.
MAX_POINTS_PER_AXIS = 15
#: Largest sweep the Explore tab runs (runs x samples, summed over the points): one that keeps
#: one core busy for less than a minute. Bigger sweeps belong to ``inscore sweep``.
MAX_RUN_STEPS = 100_000_000
# Sweeps running at once on this server (each uses one thread): app.server.scheduler.sweep_slots,
# sized with the run pool by one setting (app.server.scheduler.compute_threads).

#: The fields the Explore tab can sweep: the numeric ones of :data:`inscore.sweep.FIELDS`.
NUMERIC_FIELDS = [n for n, f in FIELDS.items() if f.kind is float]
_UPDATE_EVERY = 0.25  # s between two heatmap updates while a sweep runs


def default_range(name: str, scenario: inscore.Scenario | None = None,
                  tuning: inscore.Tuning | None = None) -> tuple[float, float, bool]:
    """A sensible ``(start, stop, log)`` for sweeping ``name`` around its current value."""
    if FIELDS[name].target == "tuning":
        return 0.01, 100.0, True
    v = getattr(scenario or inscore.Scenario(), name)
    if v > 0:
        return float(f"{v / 10:.6g}"), float(f"{v * 10:.6g}"), True
    return 0.0, 1.0, False


class ExploreView(pn.viewable.Viewer):
    """Sweep two Scenario/Tuning parameters and show RMSE and NEES-consistency heatmaps.

    ``on_load(scenario, tuning)`` is called when the user clicks a heatmap cell; the
    dashboard loads that point into its main view. ``base``, if given, returns the
    ``(scenario, tuning)`` the sweep starts from (the main view's current one);
    otherwise the lab's defaults.
    """

    x_field = param.Selector(default="q_scale", objects=NUMERIC_FIELDS, label="x parameter")
    x_start = param.Number(default=0.01, label="x from")
    x_stop = param.Number(default=100.0, label="x to")
    x_count = param.Integer(default=7, bounds=(2, MAX_POINTS_PER_AXIS), label="x values")
    x_log = param.Boolean(default=True, label="x log-spaced")
    y_field = param.Selector(default="r_scale", objects=NUMERIC_FIELDS, label="y parameter")
    y_start = param.Number(default=0.01, label="y from")
    y_stop = param.Number(default=100.0, label="y to")
    y_count = param.Integer(default=7, bounds=(2, MAX_POINTS_PER_AXIS), label="y values")
    y_log = param.Boolean(default=True, label="y log-spaced")
    runs = param.Integer(default=20, bounds=(1, 500), label="Monte Carlo runs per point")
    seed = param.Integer(default=0, bounds=(0, None), label="seed")
    mode = param.Selector(default="direct", objects=list(inscore.MODES), label="filter")
    rmse_state = param.Selector(default="x", objects=list(inscore.STATE_NAMES), label="RMSE of")
    consistency = param.Selector(default="NEES inside its 95% band", objects=list(CONSISTENCY),
                                 label="consistency")
    status = param.String(default="Choose two parameters and their ranges, then Run.")
    running = param.Boolean(default=False, constant=True)
    done = param.Integer(default=0, constant=True)
    total = param.Integer(default=0, constant=True)

    def __init__(self, on_load: Callable[[inscore.Scenario, inscore.Tuning], None] | None = None,
                 base: Callable[[], tuple[inscore.Scenario, inscore.Tuning]] | None = None, **params):
        super().__init__(**params)
        self.on_load = on_load
        self._base = base
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._cancel = threading.Event()
        self._token = 0
        self._plan = None
        self._rows: dict[int, dict] = {}
        self._doc = None
        self.heatmaps = SweepHeatmaps()
        self._source = self.heatmaps.source
        self.rmse_figure, self.consistency_figure = self.heatmaps.figures
        self._source.selected.on_change("indices", self._on_select)
        self._layout = None
        self._set_titles()
        for ax in ("x", "y"):  # a field given without its range: its default range
            if f"{ax}_field" in params and not {f"{ax}_start", f"{ax}_stop", f"{ax}_log"} & set(params):
                (self._x_defaults if ax == "x" else self._y_defaults)()

    # ------------------------------------------------------------------ plots
    def _set_titles(self) -> None:
        self.heatmaps.set_titles(self.rmse_state, self.consistency)

    def _draw(self) -> None:
        self.heatmaps.draw(self._plan, self._rows, self.rmse_state, self.consistency)

    def _redraw(self) -> None:
        self._schedule(self._draw)

    @param.depends("rmse_state", "consistency", watch=True)
    def _restyle(self) -> None:
        def restyle():
            self._set_titles()
            self._draw()

        self._schedule(restyle)

    @param.depends("x_field", watch=True)
    def _x_defaults(self) -> None:
        sc, tu = self._base_point()
        self.x_start, self.x_stop, self.x_log = default_range(self.x_field, sc, tu)

    @param.depends("y_field", watch=True)
    def _y_defaults(self) -> None:
        sc, tu = self._base_point()
        self.y_start, self.y_stop, self.y_log = default_range(self.y_field, sc, tu)

    # ------------------------------------------------------------------ sweep
    def _base_point(self) -> tuple[inscore.Scenario, inscore.Tuning]:
        if self._base is None:
            return inscore.Scenario(), inscore.Tuning()
        return self._base()

    def make_plan(self):
        """The validated sweep of the current settings; raises InscoreValueError if refused."""
        if self.x_field == self.y_field:
            raise inscore.InscoreValueError(
                f"x parameter = y parameter = {self.x_field!r} is not allowed: choose two different "
                f"parameters.", "y_field")
        grids = []
        for ax in ("x", "y"):
            name = getattr(self, f"{ax}_field")
            spec = (f"{name}={getattr(self, f'{ax}_start')!r}:{getattr(self, f'{ax}_stop')!r}:"
                    f"{getattr(self, f'{ax}_count')}:{'log' if getattr(self, f'{ax}_log') else 'lin'}")
            try:
                grids.append(parse_grid(spec))
            except inscore.InscoreValueError as exc:
                raise inscore.InscoreValueError(f"{ax} axis: {exc}".replace(f"--grid {spec!r}: ", ""),
                                                exc.param) from None
        sc, tu = self._base_point()
        plan = plan_sweep(grids, runs=self.runs, seed=self.seed, mode=self.mode, scenario=sc, tuning=tu)
        if plan.run_steps > MAX_RUN_STEPS:
            raise inscore.InscoreValueError(
                f"this sweep is {plan.run_steps / 1e6:.0f} M run-steps ({len(plan.points)} points x "
                f"{self.runs} runs x {plan.points[0].scenario.n_steps:,} steps), over the Explore tab's "
                f"limit of {MAX_RUN_STEPS / 1e6:.0f} M: use fewer values or runs, a shorter duration, "
                f"or the command line (inscore sweep).", "runs")
        return plan

    def start(self) -> bool:
        """Start a sweep of the current settings on a background thread.

        Returns False (and says why in :attr:`status`) if one is already running in this
        session, the server is busy, or the settings are refused.
        """
        with self._lock:
            if self._thread is not None and self._thread.is_alive():
                self.status = "A sweep is already running in this session: cancel it first."
                return False
            try:
                plan = self.make_plan()
            except inscore.InscoreValueError as exc:
                self.status = f"Not run: {clip(exc)}"
                return False
            slots = scheduler.sweep_slots()
            if not slots.acquire(blocking=False):
                self.status = (f"The server is running {scheduler.pool_size()} sweeps already; try again "
                               f"in a moment.")
                return False
            self._slots = slots
            self._token += 1
            token = self._token
            self._cancel = threading.Event()
            self._plan, self._rows = plan, {}
            self._doc = pn.state.curdoc
            with param.edit_constant(self):
                self.running, self.done, self.total = True, 0, len(plan.points)
            notes = getattr(plan, "notes", None) or getattr(plan, "warnings", ())  # the engine's notes
            warn = f" Note: {notes[0]}" if notes else ""
            self.status = f"Running {len(plan.points)} points x {self.runs} runs...{warn}"

            def reset():
                self.heatmaps.set_axes(plan, self.x_field, self.y_field)
                self._source.selected.indices = []
                self._draw()

            self._schedule(reset)
            self._thread = threading.Thread(target=self._work, args=(plan, token, self._cancel),
                                            name=f"inscore-explore-{token}", daemon=True)
            self._thread.start()
            return True

    def cancel(self) -> None:
        """Stop the running sweep after the point in progress (its finished points stay shown)."""
        self._cancel.set()

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the sweep thread; True when no sweep is running any more."""
        t = self._thread
        if t is not None:
            t.join(timeout)
            return not t.is_alive()
        return True

    def _work(self, plan, token: int, cancel: threading.Event) -> None:
        """The sweep thread: runs the points, hands finished rows to the event loop in batches."""
        batch: list[dict] = []
        last = time.monotonic()
        t0 = last
        names = plan.param_names
        idx = {tuple(p.params[k] for k in names): p.index for p in plan.points}

        def progress(done, total, row):
            nonlocal last
            batch.append((idx[tuple(row[k] for k in names)], row))
            if time.monotonic() - last >= _UPDATE_EVERY:
                self._schedule(partial(self.apply_batch, token, list(batch), None), from_worker=True)
                batch.clear()
                last = time.monotonic()

        error = None
        res = None
        try:
            res = run_sweep(plan, workers=1, progress=progress, cancel=cancel)
        except Exception as exc:  # shown to the user, never a traceback in the browser
            error = f"{type(exc).__name__}: {clip(exc)}"
        finally:
            self._slots.release()
        elapsed = time.monotonic() - t0
        if error is not None:
            final = f"The sweep stopped: {error}"
        elif res.cancelled:
            final = f"Cancelled after {len(res.rows)} of {len(plan.points)} points ({elapsed:.1f} s)."
        else:
            nfail = len(res.failed)
            rate = res.run_steps / elapsed / 1e6 if elapsed > 0 else float("nan")
            final = (f"Done: {len(res.rows)} points x {plan.points[0].runs} runs in {elapsed:.1f} s "
                     f"({rate:.3g} M run-steps/s)"
                     + (f"; {nfail} failed (hover a cell for the reason)" if nfail else "")
                     + ". Click a cell to load that point into the main view.")
        self._schedule(partial(self.apply_batch, token, list(batch), final), from_worker=True)

    def _schedule(self, fn: Callable[[], None], from_worker: bool = False) -> None:
        """Run ``fn`` where it may change Bokeh models: under the session's document lock.

        From the sweep thread (``from_worker``) it is always handed to the event loop
        (:func:`app.server.scheduler.on_loop`); from a Panel callback :meth:`pn.state.execute`
        runs it at once if this thread holds the lock, else schedules it. Without a server
        session it runs at once.
        """
        doc = self._doc if from_worker else (pn.state.curdoc or self._doc)
        if doc is None or doc.session_context is None:
            fn()
            return
        if not from_worker:
            with set_curdoc(doc):
                pn.state.execute(fn)
            return

        def in_doc():
            with set_curdoc(doc):
                fn()

        try:
            scheduler.on_loop(doc, in_doc)
        except Exception:  # the session is gone: nothing to draw
            self._cancel.set()

    @property
    def token(self) -> int:
        """The run token of the newest sweep (a batch carrying an older one is dropped)."""
        return self._token

    @property
    def cells(self) -> dict[str, list]:
        """The heatmaps' columns as drawn (one entry per cell: i, j, rmse, cons, state, ...)."""
        return self._source.data

    def select(self, index: int) -> None:
        """Select heatmap cell ``index`` as a click does (loads it into the main view)."""
        self._source.selected.indices = [index]

    def apply_batch(self, token: int, batch: list, final: str | None) -> None:
        """Event-loop side of the sweep thread: add finished ``(index, row)`` pairs and, with
        ``final``, the closing status; a batch of a superseded sweep (old ``token``) is dropped."""
        if token != self._token:
            return  # a superseded sweep
        for index, row in batch:
            self._rows[index] = row
        with param.edit_constant(self):
            self.done = len(self._rows)
            if final is not None:
                self.running = False
        if final is not None:
            self.status = final
        elif not self._cancel.is_set():
            self.status = f"Running: {self.done} of {self.total} points..."
        self._redraw()

    # ------------------------------------------------------------------ click
    def point_at(self, index: int) -> tuple[inscore.Scenario, inscore.Tuning]:
        """The Scenario and Tuning of heatmap cell ``index`` of the current sweep."""
        p = self._plan.points[index]
        return p.scenario, p.tuning

    def _on_select(self, attr, old, new) -> None:
        if not new or self._plan is None:
            return
        index = int(new[0])
        if index >= len(self._plan.points):
            return
        p = self._plan.points[index]
        what = ", ".join(f"{k} = {short(p.params[k])}" for k, _ in self._plan.grids)
        if self.on_load is None:
            self.status = f"Selected {what}."
            return
        try:
            self.on_load(p.scenario, p.tuning)
        except Exception as exc:  # the dashboard refused it: say so, keep going
            self.status = f"Could not load {what}: {clip(exc)}"
            return
        self.status = f"Loaded {what} ({p.mode}) into the main view."

    # ------------------------------------------------------------------ layout
    def _session_destroyed(self, session_context) -> None:
        self._token += 1
        self._cancel.set()

    def __panel__(self):
        """The view's layout: controls on the left, the two heatmaps and the progress on the right."""
        if self._layout is not None:
            return self._layout
        self._layout, self.run_button, self.cancel_button, self.progress = explore_layout(self)
        if pn.state.curdoc is not None and pn.state.curdoc.session_context is not None:
            pn.state.on_session_destroyed(self._session_destroyed)
        return self._layout
