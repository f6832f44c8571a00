"""The live dashboard: one :class:`Dashboard` per browser session, composed of its parts.

* :class:`app.page.state.SessionState` -- the session's values, in one place: every field of
  :data:`inscore.fields.FIELDS` as a ``param`` parameter, and what a link or the Explore tab
  brings beyond the controls; every change goes through its one writer;
* :class:`app.page.controls.Sidebar` -- the sidebar (one component of native inputs); its values
  are validated (:func:`app.page.controls.coerce`) and written into the state, and the state's
  values are put back on it;
* :class:`app.page.links.Link` -- the URL query into the state (validated) and back;
* :class:`app.page.tabs.TabSet` -- the tabs (:class:`app.views.TabView`, listed in
  :mod:`app.views.registry`): built when opened, prepared off the loop, shown in place;
* :class:`app.server.scheduler.LatestWins` -- the session's jobs off the event loop, on one pool;
* :mod:`app.page.results` -- a run and its series (:class:`RunResult`, :func:`build`, :func:`compute`);
* :mod:`app.server.session` -- per-session server hooks (TCP_NODELAY, Panel's exception handler);
* :mod:`app.page.layout` -- where everything sits on the page.

A change of the state (from the page, the URL, :meth:`Dashboard.load`, "Lab values") asks for
one job, and so do a tab that opens and a view's own control (``ctx.rerun()``): the job runs
the engine on a worker thread of the engine's pool for a snapshot of the state (a filter-only
change reuses the simulation; unchanged values reuse the run), builds the open tab there the
first time and prepares it, and draws it on the event loop inside one ``hold`` (one message),
with the side texts and the URL. Panel's own callbacks (a change from the page) run on the
event loop too: the server runs Panel without a thread pool. Only the
newest job is drawn. A bad value or combination shows one sentence in the alert and keeps the
last good plots. Every message (the alert, the note and status lines) is a
:class:`app.views.messages.MessagePane`: what came from outside is shown as escaped text,
never as markup.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import logging
import tempfile
from functools import partial
from pathlib import Path
from typing import Any

import panel as pn
from panel.io.state import set_curdoc

import inscore
from inscore import InscoreValueError
from inscore.fields import FIELDS

from ..figures import plots
from ..server.scheduler import LatestWins, on_loop
from ..server.session import register
from ..views import messages
from ..views.registry import make_tabs
from .controls import WIDGET_NAMES, Sidebar, coerce, control_spec, control_state, side_labels, wire_values
from .grades import datasheet_texts, grade_texts
from .layout import make_layout
from .links import Link
from .results import DASHBOARD_MAX_STEPS, DOWNLOAD_MAX_STEPS, RunResult, build, compute
from .state import EXTRAS, SessionState
from .tabs import TabSet
from .urlstate import URL_EXTRAS, URL_PARAMS, parse_extras, parse_pair, url_query

__all__ = ["DASHBOARD_MAX_STEPS", "DOWNLOAD_MAX_STEPS", "URL_EXTRAS", "URL_PARAMS", "WIDGET_NAMES",
           "Dashboard", "RunResult", "build", "compute", "create_app", "parse_extras", "parse_pair",
           "url_query"]

log = logging.getLogger(__name__)


class Dashboard(pn.viewable.Viewer):
    """One session's dashboard: its state, the engine runs, the tabs.

    Parameters
    ----------
    tabs : list of TabView, optional
        The views, instead of :func:`app.views.registry.make_tabs`.
    location : panel.io.location.Location, optional
        The page's location, whose query sets the values (validated) before the first run and
        shows the state after every run; default: ``pn.state.location`` when served, else none.
    state : SessionState, optional
        The values to start from (default: the lab's, then the link's).
    **values
        Fields to start from instead of the lab's (the URL's keys, e.g. ``Dashboard(T1=5.0)``
        in a notebook); not with ``state``.

    ``load(scenario, tuning)`` sets the state from an engine scenario (the Explore tab). Test
    hooks: :meth:`set` (a value as the page sends it), :meth:`open_tab`, :meth:`download`.
    """

    def __init__(self, tabs=None, *, location=None, state: SessionState | None = None, **values):
        if values and state is not None:
            raise TypeError("Dashboard: give either state or field values, not both")
        super().__init__()
        doc = pn.state.curdoc
        served = doc is not None and doc.session_context is not None
        self._doc = doc if served else None
        self.state = SessionState(**values) if state is None else state
        self.link = Link(self.state, pn.state.location if served and location is None else location,
                         ready=not served)  # served: the URL is written once the page has loaded
        self.last: RunResult | None = None    # the run on screen
        self._latest: RunResult | None = None  # the newest run computed (drawn, or about to be)
        self._requests = itertools.count()     # numbers the jobs, in the order they are asked for
        self.error = ""                        # message of the alert, "" when none
        self.runs_drawn = 0                    # runs drawn (a new serial on screen)
        self.figs = plots.Figures(nees_bounds=inscore.chi2_bounds(5), nis_bounds=inscore.chi2_bounds(2))
        self.views = list(make_tabs() if tabs is None else tabs)
        self._step_controls: list[Sidebar] = []  # a lab step's controls (controls_of), kept in line
        self.tabset = TabSet(self.views, self.figs, refresh=self._request, load=self.load,
                             current=self.current, change=self.change, controls=self.controls_of,
                             served=served)
        self.tabs = self.tabset.widget
        _, url_errors = self.link.apply()  # no watcher yet: the first run below is the one
        self.controls = Sidebar(on_reset=self.reset, **wire_values(self.state.values()))
        self.controls.param.watch(self._on_control, list(URL_PARAMS))
        self.csv_button = pn.widgets.FileDownload(callback=partial(self.download, "csv"),
                                                  filename="inscore-run.csv", label="Download CSV",
                                                  sizing_mode="stretch_width", margin=(2, 8))
        self.npz_button = pn.widgets.FileDownload(callback=partial(self.download, "npz"),
                                                  filename="inscore-run.npz", label="Download NPZ",
                                                  sizing_mode="stretch_width", margin=(2, 8))
        self.alert = messages.alert_pane(name="alert", margin=(4, 8))
        self.note = messages.message_pane(name="note", styles={"font-size": "13px"}, margin=(0, 10))
        self.status = messages.message_pane(name="status", margin=(0, 10),
                                            styles={"font-size": "12px", "color": "#4a4a4a"})
        self.download_note = messages.message_pane(name="download_note", margin=(0, 12),
                                                   styles={"font-size": "11px", "color": "#4a4a4a"},
                                                   sizing_mode=None)
        self.state.param.watch(self._on_state, [*URL_PARAMS, *EXTRAS])
        self.runs = LatestWins(self._doc, self._work, self._finish)
        self._layout = make_layout(self)
        self.tabset.build_first()
        self.runs.request(self._job(), sync=True)  # fills the first tab (the others: when opened)
        if url_errors:
            self._show_error("The link's parameters were not all usable: " + " ".join(url_errors))
        if served:
            pn.state.onload(self._on_load)
            register(self._doc, self)  # Panel's refusals of a value reach this alert

    def _on_load(self) -> None:
        """The page has loaded: write the URL (the browser applies location changes only now)."""
        self.link.ready = True
        self.write_url()

    # ------------------------------------------------------------------ the state
    def _show_values(self, names, wait: bool = True) -> None:
        """Put the state's values of fields ``names`` on the controls (``wait``: as
        :meth:`SessionState.snapshot`)."""
        values = self.state.values(wait)
        self.controls.show_values({n: values[n] for n in names})
        for c in self._step_controls:
            mine = [n for n in names if n in c.fields]
            if mine:
                c.show_values({n: values[n] for n in mine})

    def _on_control(self, *events) -> None:
        """Values from the page: validate each, write the good ones into the state (one change),
        put the refused ones back. The state's own values coming back from the controls are
        equal to it and change nothing."""
        good, bad = {}, []
        for e in events:
            try:
                value = coerce(e.name, e.new)
                if value != getattr(self.state, e.name):
                    good[e.name] = value
            except InscoreValueError as exc:
                bad.append(e.name)
                self._show_error(str(exc))
            except Exception:  # never let a websocket patch kill the session
                log.exception("dashboard: refused a value for %s", e.name)
                bad.append(e.name)
                self._show_error(f"{FIELDS[e.name].label}: that value could not be used.")
        if good:  # a grade and its values (or "custom" and the moved value): one change, one run
            self.state.change(good)
        if bad:
            self._set_back(bad)

    def _set_back(self, names) -> None:
        """Put the state's values of ``names`` back on the controls after a refusal; served, on
        the next turn of the event loop, after Panel has finished with the refused change: Panel
        may echo that change to the page from a callback it schedules (before the page has said
        ``document_ready``), and a value that is not equal to itself (NaN) is never recognised
        as the page's own, so the set-back must come after it to be the page's last word."""
        if self._doc is None:
            self._show_values(names)
            return

        def later() -> None:
            with self._held():
                self._show_values(names, wait=False)

        try:
            on_loop(self._doc, later)
        except Exception:  # the session has closed
            log.debug("dashboard: the session is gone", exc_info=True)

    def _on_state(self, *events) -> None:
        """The state changed (inside its writer, under its lock): a job, then the controls."""
        self._request()  # first: the run starts; the controls and URL follow with its drawing
        self._show_values([e.name for e in events if e.name in FIELDS])

    def set(self, name: str, value: Any) -> None:
        """Set control ``name`` to ``value`` as the page does (test hook; validated, may alert)."""
        self.controls.send(name, value)

    def _refresh_controls(self, v: dict[str, Any], tuning_base: inscore.Tuning) -> None:
        """The side texts and the disabled/hidden controls for values ``v`` (a snapshot)."""
        texts = {**side_labels(v, DASHBOARD_MAX_STEPS), **grade_texts(v)}
        mistuned = v["tuning"] == "mistuned"
        for key, own in (("q_scale", tuning_base.Q), ("r_scale", tuning_base.R)):
            if own is not None:  # from the Explore tab or the link: the filter has its own Q/R
                f = v[key] if mistuned else 1.0
                texts[key] = (f"filter {key[0].upper()} = {f:.3g} x its own "
                              f"({', '.join(f'{x:.3g}' for x in own)}), not the truth's")
        state = {"side": texts, "datasheet": datasheet_texts(v), **control_state(v)}
        for c in (self.controls, *self._step_controls):
            if state != c.state:
                c.state = state

    # ------------------------------------------------------------------ runs
    def current(self) -> tuple[inscore.Scenario, inscore.Tuning]:
        """The scenario and tuning on screen (the lab's before the first run)."""
        r = self.last
        return (r.scenario, r.tuning) if r is not None else (inscore.Scenario(), inscore.Tuning())

    def shows(self, key: str) -> int | None:
        """The serial of the run figure source ``key`` shows (None: never filled)."""
        return self.tabset.shows(key)

    def open_tab(self, title_or_index) -> None:
        """Open a tab by title or index (test hook: what a click on the tab does)."""
        self.tabset.open(title_or_index)

    def _job(self):
        """The state's snapshot and the job's number (taken with the request, under the lock)."""
        with self.state.lock:
            return (*self.state.snapshot(), next(self._requests))

    def _request(self) -> None:
        """Bring the page in line with the state (a change, a tab opened or refreshed): one job,
        latest wins."""
        with self.state.lock:  # the jobs' numbers in the order of their requests
            self.runs.request(self._job())

    def _work(self, job):
        """Worker thread: the run for the values (the newest run again, shared, when they did not
        change) and the open tab's payload; on an error, its sentence and the payload of the run
        on screen."""
        values, base, tuning_base, number = job
        r, error = None, None
        try:
            r = self._latest = compute(values, base, tuning_base, previous=self._latest or self.last)
        except InscoreValueError as exc:
            error = str(exc)
        except MemoryError:
            error = "The run needs more memory than the server has: shorten duration or raise h."
        except Exception as exc:  # a bug: one sentence for the user, the traceback in the log
            log.exception("dashboard: run failed")
            error = f"The run failed ({type(exc).__name__}); the last good plots stay."
        # the session's document is Panel's current one here too: a tab built here finds it
        with set_curdoc(self._doc) if self._doc is not None else contextlib.nullcontext():
            active, payload = self.tabset.prepare(r if r is not None else self.last)
        return r, active, payload, error, number, (values, base, tuning_base)

    def _held(self):
        """``pn.io.hold`` on the session's document (a no-op context without one)."""
        return pn.io.hold(self._doc) if self._doc is not None else contextlib.nullcontext()

    def _finish(self, result) -> None:
        """Document thread: draw a run or show its error, the open tab's payload, and the side
        texts and the URL of the job's values, in one hold (one message to the browser). It does
        not wait for the state's lock: a change made meanwhile brings its own job."""
        r, active, payload, error, number, inputs = result
        try:
            with self._held():
                if error is None:
                    new = self.last is None or r.serial != self.last.serial
                    self.last = r
                    self.figs.update({}, r.scenario.outages)
                    self._draw_texts(r)
                    self.runs_drawn += new
                else:
                    self._show_error(error)
                self.tabset.show(active, number, payload)
                self._refresh_controls(inputs[0], inputs[2])
                self.write_url(inputs)
        except Exception:
            log.exception("dashboard: drawing failed")

    def _draw_texts(self, r: RunResult) -> None:
        self.note.object = r.note
        self.status.object = r.status
        small = r.scenario.n_steps <= DOWNLOAD_MAX_STEPS
        self.csv_button.disabled = self.npz_button.disabled = not small
        self.download_note.object = "" if small else messages.html(
            f"Downloads are offered up to {DOWNLOAD_MAX_STEPS:,} steps; this run has "
            f"{r.scenario.n_steps:,}. Use ", messages.code("inscore run"), " for it.")
        self.error = ""
        self.alert.visible = False

    @property
    def runs_skipped(self) -> int:
        """Jobs overtaken by a newer one (not drawn)."""
        return self.runs.skipped

    # ------------------------------------------------------------------ the link
    def read_url(self) -> list[str]:
        """Apply the URL query's values that pass validation (a run follows, as for any change);
        one sentence per other part."""
        return self.link.apply()[1]

    def write_url(self, snapshot: tuple | None = None) -> None:
        """Put the state (or its ``snapshot``) into the page's URL (after every drawn run, once
        loaded)."""
        try:
            self.link.write(snapshot)
        except Exception:
            log.exception("dashboard: URL update failed")

    def adopt(self, request=None) -> None:
        """This page was built ahead (:mod:`app.server.pool`) on an empty URL query and now goes to
        the session whose HTTP ``request`` asked for it: apply that link's query as a new page
        does (the values, one run drawn before the page is sent, the alert for refused
        parts). Document thread."""
        self.link.take(request)
        linked, url_errors = self.link.apply(quiet=True)  # the run below is the one
        if linked:
            self._show_values(URL_PARAMS)
            self.runs.request(self._job(), sync=True)
        if url_errors:
            self._show_error("The link's parameters were not all usable: " + " ".join(url_errors))

    # ------------------------------------------------------------------ errors
    def refused(self, exc: BaseException) -> None:
        """Panel refused a value from the page in its own validation: say so in the alert and
        put every control back on the value in use. Any thread; the page changes on the
        document's thread."""

        def on_doc():
            try:
                with self._held():
                    self._show_error(f"A value sent to the page is not allowed: {messages.clip(exc)}")
                    self._show_values(URL_PARAMS, wait=False)
            except Exception:  # the handler of a handler: log, never raise into Bokeh
                log.exception("dashboard: showing a refused value failed")

        if self._doc is None:
            on_doc()
        else:
            on_loop(self._doc, on_doc)

    def _show_error(self, message: str) -> None:
        """Show sentence ``message`` (plain text: escaped) in the alert; :attr:`error` keeps it."""
        self.error = message
        self.alert.object = messages.alert(message)
        self.alert.visible = True

    # ------------------------------------------------------------------ actions
    def reset(self) -> None:
        """Set every value back to the lab's ("Lab values")."""
        self.state.reset()

    def change(self, values: dict[str, Any], reset: bool = False) -> list[str]:
        """Set field ``values`` as the sidebar would (each validated with :func:`coerce`, the
        grade rule applied) in one change, one run; ``reset``: every other field at the lab's
        value and the extras emptied, in the same change (the Lab tab's "Set up this step").
        Returns one sentence per value refused (the others are set)."""
        good, errors = {}, []
        for k, v in values.items():
            if k not in FIELDS:
                errors.append(f"{k} is not a setting of the dashboard.")
                continue
            try:
                good[k] = coerce(k, v)
            except InscoreValueError as exc:
                errors.append(str(exc))
        if reset:
            defaults = {k: self.state.param[k].default for k in URL_PARAMS}
            self.state.change({**defaults, **good}, base=inscore.Scenario(), tuning_base=inscore.Tuning(),
                              more_outages=())
        elif good:
            self.state.change(good)
        return errors

    def controls_of(self, names) -> Sidebar:
        """The session's controls of fields ``names`` only, beside a lab step: the sidebar's
        inputs, validation and side texts, kept in line with the state as the sidebar is."""
        names = [n for n in dict.fromkeys(names) if n in FIELDS]
        values = self.state.values()
        c = Sidebar(spec=control_spec(names), compact=True, **wire_values({n: values[n] for n in names}))
        c.fields = frozenset(names)
        c.state = self.controls.state
        c.param.watch(self._on_control, names)
        self._step_controls.append(c)
        return c

    def load(self, scenario: inscore.Scenario, tuning: inscore.Tuning | None = None) -> None:
        """Set the state from an engine ``scenario`` and ``tuning`` (the Explore tab).

        Fields without a control (x0, P0, further outages, the tuning's own Q/R) are kept and
        used; values outside the dashboard's ranges are refused with a message.
        """
        errors = self.state.load(scenario, tuning)
        if errors:
            self._show_error("Loaded with changes: " + " ".join(errors))

    def download(self, kind: str) -> io.BytesIO | None:
        """The run on screen as the engine's ``"csv"`` or ``"npz"`` (None when too large); with
        the smoother overlay on, the smoothed ``x_s``, ``P_s`` too (as ``inscore run --smooth``)."""
        r = self.last
        if r is None or r.scenario.n_steps > DOWNLOAD_MAX_STEPS:
            return None
        sm = r.smoothed if r.values.get("smooth") else None
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / f"run.{kind}"
            (inscore.save_csv if kind == "csv" else inscore.save_npz)(path, r.sim, r.est, sm)
            return io.BytesIO(path.read_bytes())

    def __panel__(self):
        """The session's layout."""
        return self._layout


def create_app() -> pn.viewable.Viewable:
    """A new dashboard for one session (the URL query sets its parameters)."""
    try:
        # No pn.extension("mathjax"): the page loads Bokeh's MathJax bundle (from this server)
        # only when a tab of equations opens (app.page.lazymath, through PAGE_TEMPLATE).
        from .layout import PAGE_TEMPLATE

        doc = pn.state.curdoc
        if doc is not None and doc.session_context is not None:
            doc.template = PAGE_TEMPLATE  # app.page.layout: viewport tag, MathJax on demand, its SVG hidden
        return Dashboard()
    except Exception:  # never a traceback in the browser: one sentence, the details in the log
        log.exception("dashboard: the session could not be created")
        return pn.pane.Alert("The dashboard could not start for this link; try it without the part "
                             "after '?' or press reload.", alert_type="danger")
