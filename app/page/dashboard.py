"""The live dashboard: one :class:`Dashboard` per browser session, wiring the parts together.

* :mod:`app.page.controls` -- the sidebar (one component of native inputs) and the validation;
* :mod:`app.page.urlstate` -- the URL query <-> the parameters;
* :mod:`app.server.scheduler` -- latest-wins runs off the event loop, on one pool sized by one setting;
* :mod:`app.page.results` -- a run and its series (:class:`RunResult`, :func:`build`, :func:`compute`);
* :mod:`app.views` -- the tabs (:class:`app.views.TabView`), listed in :mod:`app.views.registry`,
  hosted by :mod:`app.page.tabs` (built when opened, prepared off the loop, shown in place);
* :mod:`app.server.session` -- per-session server hooks (TCP_NODELAY, Panel's exception handler);
* :mod:`app.page.layout` -- where everything sits on the page.

Every control is a ``param`` parameter of :class:`Dashboard`, generated from
:data:`inscore.fields.FIELDS`; its bounds are the control's range and, through
:func:`app.page.controls.coerce`, the validation of every value (from the page, a raw websocket
patch, the URL or :meth:`Dashboard.load`). A change runs the engine on a worker thread (a
filter-only change reuses the simulation), prepares the open tab's data there, and draws it
on the document's thread inside one ``hold`` (one message), with the side texts and the URL.
A bad value or combination shows one sentence in the alert and keeps the last good plots.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import logging
import tempfile
import threading
from functools import partial
from pathlib import Path
from typing import Any

import panel as pn
import param

import inscore
from inscore import InscoreValueError
from inscore.fields import FIELDS

from ..figures import plots
from ..server.scheduler import LatestWins
from ..server.session import register, set_nodelay
from ..views.registry import make_tabs
from .controls import WIDGET_NAMES, Sidebar, coerce, control_state, from_field, side_labels
from .grades import datasheet_texts, grade_texts, with_grades
from .links import LinkState
from .results import DASHBOARD_MAX_STEPS, DOWNLOAD_MAX_STEPS, RunResult, build, compute
from .tabs import TabHost, ViewContext
from .urlstate import URL_EXTRAS, URL_PARAMS, UrlState, parse_extras, parse_pair, url_query

__all__ = ["DASHBOARD_MAX_STEPS", "DOWNLOAD_MAX_STEPS", "URL_EXTRAS", "URL_PARAMS", "WIDGET_NAMES",
           "Dashboard", "RunResult", "build", "compute", "create_app", "parse_extras", "parse_pair",
           "set_nodelay", "url_query"]

log = logging.getLogger(__name__)

_Parameters = param.parameterized_class(
    "DashboardParameters", {f.name: from_field(f) for f in FIELDS.values()}, bases=pn.viewable.Viewer)


class Dashboard(LinkState, TabHost, _Parameters):
    """One session's dashboard: the lab's parameters, the engine runs, the tabs.

    Create with no arguments for the lab's values (URL query parameters, when served,
    override them after validation); ``tabs``: TabView instances instead of
    :func:`app.views.registry.make_tabs`. ``load(scenario, tuning)`` sets every parameter
    from an engine scenario (the Explore tab). Test hooks: :meth:`set` (a value as the page
    sends it), :meth:`open_tab`, :meth:`download`, :attr:`url`.
    """

    def __init__(self, tabs=None, **params):
        super().__init__(**params)
        self._lock = threading.RLock()
        self._doc = pn.state.curdoc
        served = self._doc is not None and self._doc.session_context is not None
        self.url = UrlState(pn.state.location if served else None)
        self._base = inscore.Scenario()       # fields without a control (kept from load())
        self._tuning_base = inscore.Tuning()  # the same for the tuning
        self._more_outages: tuple = ()        # outage windows after the first (load(), URL)
        # The thread that is putting the controls in line with the values (their echo is not a
        # change from the page); per thread: Panel may process the page's next change in another
        # callback thread meanwhile, and that one must not be dropped.
        self._syncing: int | None = None
        self._adopting: int | None = None  # the thread setting a link's values: it runs once (adopt)
        self._linked = False
        self._url_ready = not served  # served: the URL is written once the page has loaded
        self.last: RunResult | None = None    # last good run (on screen)
        self.error = ""                       # message of the alert, "" when none
        self.runs_drawn = 0                   # runs drawn (a new serial on screen)
        self._active = 0
        self._shows: dict[str, int] = {}      # source -> serial of the run it shows
        self._drawn: dict[int, int] = {}      # tab -> ticket of the request whose payload it shows
        self._pending: dict[int, Any] = {}    # tab -> content built, appended with its first payload
        self._tickets = itertools.count()
        self._latest: RunResult | None = None  # the newest run computed (drawn, or about to be)
        self._built: set[int] = set()
        self._build_lock = threading.Lock()
        self.figs = plots.Figures(nees_bounds=inscore.chi2_bounds(5), nis_bounds=inscore.chi2_bounds(2))
        self.views = list(make_tabs() if tabs is None else tabs)
        self._contexts = [ViewContext(self, i) for i in range(len(self.views))]
        self.controls = Sidebar(on_reset=self.reset, **self._wire(list(URL_PARAMS)))
        self.controls.param.watch(self._on_control, list(URL_PARAMS))
        self.csv_button = pn.widgets.FileDownload(callback=partial(self.download, "csv"),
                                                  filename="inscore-run.csv", label="Download CSV",
                                                  sizing_mode="stretch_width", margin=(2, 8))
        self.npz_button = pn.widgets.FileDownload(callback=partial(self.download, "npz"),
                                                  filename="inscore-run.npz", label="Download NPZ",
                                                  sizing_mode="stretch_width", margin=(2, 8))
        self.alert = pn.pane.Alert("", alert_type="danger", visible=False, sizing_mode="stretch_width",
                                   name="alert", margin=(4, 8))
        self.note = pn.pane.HTML("", sizing_mode="stretch_width", name="note", styles={"font-size": "13px"},
                                 margin=(0, 10))
        self.status = pn.pane.HTML("", sizing_mode="stretch_width", name="status", margin=(0, 10),
                                   styles={"font-size": "12px", "color": "#4a4a4a"})
        self.download_note = pn.pane.HTML("", styles={"font-size": "11px", "color": "#4a4a4a"},
                                          margin=(0, 12))
        url_errors = self._apply_link()
        self.param.watch(self._on_params, list(URL_PARAMS))
        self.runs = LatestWins(self._doc if served else None, self._work, self._finish)
        from .layout import make_layout

        self._layout = make_layout(self)
        self._build_tab(0)
        self.runs.request(self._job(), sync=True)  # fills the first tab (the others: when opened)
        if url_errors:
            self._show_error("The link's parameters were not all usable: " + " ".join(url_errors))
        self.tabs.param.watch(self._on_tab, "active")
        if served:
            pn.state.onload(self._on_load)
            register(self._doc, self)  # Panel's refusals of a value reach this alert

    def _on_load(self) -> None:
        """The page has loaded: write the URL (the browser applies location changes only now)
        and send this session's small messages without Nagle's delay."""
        self._url_ready = True
        self.write_url()
        set_nodelay(self._doc)

    # ------------------------------------------------------------------ controls
    def _wire(self, names) -> dict[str, Any]:
        """The controls' values for parameters ``names`` (a range as a list, as JSON has it)."""
        return {n: list(v) if isinstance(v := getattr(self, n), tuple) else v for n in names}

    def _sync_controls(self, names) -> None:
        with self._lock:
            outer, self._syncing = self._syncing, threading.get_ident()
            try:
                self.controls.param.update(self._wire(names))
            finally:
                self._syncing = outer

    def _on_control(self, *events) -> None:
        """Values from the page: validate each, set the good ones, put the refused ones back."""
        if self._syncing == threading.get_ident():  # our own echo
            return
        good, bad = {}, []
        for e in events:
            try:
                value = coerce(e.name, e.new)
                if value != getattr(self, e.name):
                    good[e.name] = value
            except InscoreValueError as exc:
                bad.append(e.name)
                self._show_error(str(exc))
            except Exception:  # never let a websocket patch kill the session
                log.exception("dashboard: refused a value for %s", e.name)
                bad.append(e.name)
                self._show_error(f"{FIELDS[e.name].label}: that value could not be used.")
        if good:  # a grade and its values (or "custom" and the moved value): one update, one run
            self.param.update(with_grades(self.param.values(), good))
        if bad:
            self._sync_controls(bad)

    def set(self, name: str, value: Any) -> None:
        """Set control ``name`` to ``value`` as the page does (test hook; validated, may alert)."""
        self.controls.send(name, value)

    def _on_params(self, *events) -> None:
        if self._adopting == threading.get_ident():
            return
        self._request()  # first: the run starts; the controls and URL follow with its drawing
        self._sync_controls([e.name for e in events])

    def _refresh_controls(self) -> None:
        """The side texts and the disabled/hidden controls for the current values."""
        v = self.param.values()
        texts = {**side_labels(v, DASHBOARD_MAX_STEPS), **grade_texts(v)}
        mistuned = self.tuning == "mistuned"
        for key, own, scale in (("q_scale", self._tuning_base.Q, self.q_scale),
                                ("r_scale", self._tuning_base.R, self.r_scale)):
            if own is not None:  # from the Explore tab or the link: the filter has its own Q/R
                f = scale if mistuned else 1.0
                texts[key] = (f"filter {key[0].upper()} = {f:.3g} x its own "
                              f"({', '.join(f'{x:.3g}' for x in own)}), not the truth's")
        state = {"side": texts, "datasheet": datasheet_texts(v), **control_state(v)}
        if state != self.controls.state:
            self.controls.state = state

    # ------------------------------------------------------------------ runs
    def values(self) -> dict[str, Any]:
        """The current parameter values (a snapshot), with the outage windows after the first."""
        out = {k: getattr(self, k) for k in URL_PARAMS}
        out["more_outages"] = self._more_outages
        return out

    def current(self) -> tuple[inscore.Scenario, inscore.Tuning]:
        """The scenario and tuning on screen (the lab's before the first run)."""
        r = self.last
        return (r.scenario, r.tuning) if r is not None else (inscore.Scenario(), inscore.Tuning())

    def _job(self):
        with self._lock:
            return self.values(), self._base, self._tuning_base, next(self._tickets)

    def _request(self) -> None:
        """Bring the page in line with the values (a change, a tab opened or refreshed): one
        job, latest wins."""
        self.runs.request(self._job())

    def _work(self, job):
        """Worker thread: the run for the values (the newest run again when they did not change)
        and the open tab's payload; on an error, its sentence and the payload of the run on screen."""
        values, base, tuning_base, ticket = job
        active = self._active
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
        payload = self._prepare_tab(active, r if r is not None else self.last)
        return r, active, payload, error, ticket

    def _held(self):
        """``pn.io.hold`` on the session's document (a no-op context without one)."""
        return pn.io.hold(self._doc) if self._doc is not None else contextlib.nullcontext()

    def _finish(self, result) -> None:
        """Document thread: draw a run or show its error, the open tab's payload, the side texts
        and the URL, in one hold (one message to the browser)."""
        r, active, payload, error, ticket = result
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
                self._show_tab(active, ticket, payload)
                self._refresh_controls()
                if self._url_ready:
                    self.write_url()
        except Exception:
            log.exception("dashboard: drawing failed")

    def _draw_texts(self, r: RunResult) -> None:
        self.note.object = r.note
        self.status.object = r.status
        small = r.scenario.n_steps <= DOWNLOAD_MAX_STEPS
        self.csv_button.disabled = self.npz_button.disabled = not small
        self.download_note.object = "" if small else (
            f"Downloads are offered up to {DOWNLOAD_MAX_STEPS:,} steps; this run has "
            f"{r.scenario.n_steps:,}. Use <code>inscore run</code> for it.")
        self.error = ""
        self.alert.visible = False

    @property
    def runs_skipped(self) -> int:
        """Runs overtaken by a newer value (not drawn)."""
        return self.runs.skipped

    # ------------------------------------------------------------------ errors
    def refused(self, exc: BaseException) -> None:
        """Panel refused a value from the page in its own validation: say so in the alert and
        put every control back on the value in use. Any thread; the page changes on the
        document's thread."""

        def on_doc():
            try:
                with self._held():
                    self._show_error(f"A value sent to the page is not allowed: {exc}")
                    self._sync_controls(list(URL_PARAMS))
            except Exception:  # the handler of a handler: log, never raise into Bokeh
                log.exception("dashboard: showing a refused value failed")

        if self._doc is None:
            on_doc()
        else:
            self._doc.add_next_tick_callback(on_doc)

    def _show_error(self, message: str) -> None:
        self.error = message
        self.alert.object = message + " The plots show the last valid run."
        self.alert.visible = True

    # ------------------------------------------------------------------ actions
    def reset(self) -> None:
        """Set every parameter back to the lab's values ("Lab values")."""
        with self._lock:
            self._base = inscore.Scenario()
            self._tuning_base = inscore.Tuning()
            self._more_outages = ()
        changed = {k: self.param[k].default for k in URL_PARAMS if getattr(self, k) != self.param[k].default}
        if changed:
            self.param.update(**changed)
        else:
            self._request()

    def load(self, scenario: inscore.Scenario, tuning: inscore.Tuning | None = None) -> None:
        """Set every parameter from an engine ``scenario`` and ``tuning`` (the Explore tab).

        Fields without a control (x0, P0, further outages, the tuning's own Q/R) are kept and
        used; values outside the dashboard's ranges are refused with a message.
        """
        tuning = inscore.Tuning() if tuning is None else tuning
        sc = scenario
        fields = {n: getattr(sc, n) for n, f in FIELDS.items() if f.target == "scenario"}
        fields.update(q_scale=tuning.q_scale, r_scale=tuning.r_scale, p0_scale=tuning.p0_scale,
                      outage=bool(sc.outages))
        own = tuning.Q is not None or tuning.R is not None
        fields["tuning"] = "mistuned" if (tuning.q_scale != 1 or tuning.r_scale != 1 or own) else "matched"
        if sc.outages:
            fields["outage_window"] = tuple(sc.outages[0])
        new, errors = {}, []
        for k, v in fields.items():
            try:
                new[k] = coerce(k, v)
            except InscoreValueError as exc:
                errors.append(str(exc))
        if self.mode == "compare":
            new["mode"] = "direct"
        with self._lock:
            self._base = sc
            self._more_outages = tuple(sc.outages[1:])
            self._tuning_base = inscore.Tuning(Q=tuning.Q, R=tuning.R, P0=tuning.P0, x0=tuning.x0)
        new = with_grades(self.param.values(), new)  # the grades these values are, or "custom"
        changed = {k: v for k, v in new.items() if getattr(self, k) != v}
        if changed:
            self.param.update(**changed)
        else:
            self._request()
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
