"""The live dashboard: one :class:`Dashboard` per browser session.

Every control of the lab is a ``param`` parameter of :class:`Dashboard`; its bounds
are at once the validation (:meth:`Dashboard.coerce`) and the widget's range. One
function, :func:`build`, turns the parameters into an :class:`inscore.Scenario` and
:class:`inscore.Tuning`, and :func:`compute` runs the engine; its :class:`RunResult`
prepares the downsampled plot data per source, on demand. Plots live in :mod:`app.plots`,
the layout in :mod:`app.layout`.

Behaviour (issue 3):

* sliders act on release (``value_throttled``); a bare ``value`` change (a drag held
  still, or a direct websocket patch) commits after :data:`DEBOUNCE_S`;
* the engine runs off the event loop in a small thread pool; at most one run per
  session is in flight, a run overtaken by a newer value is not drawn, and the
  drawing happens on the document's thread (``doc.add_next_tick_callback``) inside
  ``pn.io.hold`` so the browser gets one message (data, texts, side labels and URL);
* only the open tab's data are prepared (on the worker thread) and sent; another tab
  gets the current run's data when it opens; its figures too are made only then (a new
  session makes the first tab's 5 figures, not all 28: less event-loop time per page);
  a filter-only change (mode, tuning, P0) reuses the simulation;
* a bad value or combination shows the engine's message in an alert; the last good
  plots stay; values from the URL go through the same validation;
* the URL query holds the parameters (read once when the session opens, written on
  every change).
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import itertools
import logging
import math
import tempfile
import threading
import urllib.parse
import warnings
import weakref
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import panel as pn
import param
from bokeh.models import CustomJSTickFormatter

import inscore
from inscore import InscoreValueError, InscoreWarning

from . import plots
from .texts import COMPARE_EXPLANATION

__all__ = ["DASHBOARD_MAX_STEPS", "DOWNLOAD_MAX_STEPS", "WIDGET_NAMES", "Dashboard", "RunResult",
           "build", "compute", "create_app"]

log = logging.getLogger(__name__)

#: Largest run (IMU samples) one dashboard session may ask for on a shared server.
DASHBOARD_MAX_STEPS = 2_000_000
#: Largest run offered as a CSV/NPZ download (bigger runs: ``inscore run`` on your machine).
DOWNLOAD_MAX_STEPS = 200_000
#: A slider's ``value`` without a ``value_throttled`` commits after this many seconds.
DEBOUNCE_S = 0.35
#: NEES is computed on at most this many samples (evenly strided) per run.
NEES_SAMPLES = 50_000

MODE_OPTIONS = ("direct", "indirect-feedforward", "indirect-feedback", "compare")

#: Engine runs of all sessions share this pool (2 cores: 2 workers).
_EXECUTOR = ThreadPoolExecutor(max_workers=2, thread_name_prefix="inscore-run")
#: ``warnings.catch_warnings`` is process-global: serialize it (Scenario() takes microseconds).
_WARN_LOCK = threading.Lock()

_LAB = inscore.Scenario()
_DURATION_MAX = 1000.0


@dataclass(frozen=True)
class Control:
    """How a parameter is shown: widget title, unit, log scale, slider step."""

    title: str
    unit: str = ""
    log: bool = False
    step: float = 0.01
    kind: str = "slider"


#: parameter -> its control; the ``title`` is the widget's stable ``name``.
CONTROLS: dict[str, Control] = {
    "h": Control("h (s)", "s", log=True),
    "duration": Control("duration (s)", "s", step=1.0),
    "aid_interval": Control("aiding interval (s)", "s", log=True),
    "T1": Control("T1 (s)", "s", log=True),
    "T2": Control("T2 (s)", "s", log=True),
    "q1": Control("q1 (m^2/s^3)", "m^2/s^3", log=True),
    "q2": Control("q2 (m^2/s^5)", "m^2/s^5", log=True),
    "q3": Control("q3 (rad^2/s)", "rad^2/s", log=True),
    "q4": Control("q4 (rad^2/s^3)", "rad^2/s^3", log=True),
    "r1": Control("r1 (m^2 s)", "m^2 s", log=True),
    "r2": Control("r2 (rad^2 s)", "rad^2 s", log=True),
    "profile": Control("motion profile", kind="select"),
    "amplitude": Control("amplitude (m/s^2)", "m/s^2", step=0.05),
    "rate_amplitude": Control("rate amplitude (rad/s)", "rad/s", step=0.01),
    "frequency": Control("frequency (Hz)", "Hz", step=0.005),
    "step_time": Control("step time (s)", "s", step=0.5),
    "seed": Control("seed", kind="int"),
    "outage": Control("outage", kind="check"),
    "outage_window": Control("outage window (s)", "s", step=0.5, kind="range"),
    "discretization": Control("discretization", kind="radio"),
    "mode": Control("mode", kind="select"),
    "tuning": Control("tuning", kind="radio"),
    "q_scale": Control("Q scale", log=True),
    "r_scale": Control("R scale", log=True),
    "p0_scale": Control("P0 scale", log=True),
}

#: Profile parameters -> the profiles that use them (their controls are hidden for the others).
PROFILE_CONTROLS = {"amplitude": ("sine", "step"), "rate_amplitude": ("sine", "step"),
                    "frequency": ("sine",), "step_time": ("step",)}

#: The widget titles (Panel ``name``), stable: the load tests find widgets by them.
WIDGET_NAMES = tuple(c.title for c in CONTROLS.values()) + ("Lab values", "Download CSV", "Download NPZ")

#: The order of the parameters in the URL query.
URL_PARAMS = tuple(CONTROLS)


class Dashboard(pn.viewable.Viewer):
    """One session's dashboard: the lab's parameters, the engine runs, the figures.

    Create with no arguments for the lab's values (URL query parameters, when served,
    override them after validation). ``load(scenario, tuning)`` sets every parameter
    from an engine scenario (used by the Explore tab).
    """

    # --- scenario -----------------------------------------------------------------
    h = param.Number(_LAB.h, bounds=(1e-4, 0.1), doc="IMU sample interval and filter step (s).")
    duration = param.Number(_LAB.duration, bounds=(1.0, _DURATION_MAX), doc="Length of the run (s).")
    aid_interval = param.Number(_LAB.aid_interval, bounds=(1e-4, 10.0),
                                doc="Time between aiding measurements (s), snapped to a multiple of h.")
    T1 = param.Number(_LAB.T1, bounds=(0.01, 100.0), doc="Accelerometer bias correlation time (s).")
    T2 = param.Number(_LAB.T2, bounds=(0.01, 100.0), doc="Gyro bias correlation time (s).")
    q1 = param.Number(_LAB.q1, bounds=(1e-6, 10.0), doc="Accelerometer white-noise PSD (m^2/s^3).")
    q2 = param.Number(_LAB.q2, bounds=(1e-5, 10.0), doc="b1 driving-noise PSD (m^2/s^5).")
    q3 = param.Number(_LAB.q3, bounds=(1e-7, 1.0), doc="Gyro white-noise PSD (rad^2/s).")
    q4 = param.Number(_LAB.q4, bounds=(1e-5, 10.0), doc="b2 driving-noise PSD (rad^2/s^3).")
    r1 = param.Number(_LAB.r1, bounds=(1e-6, 1.0), doc="Position aiding noise PSD (m^2 s).")
    r2 = param.Number(_LAB.r2, bounds=(1e-8, 0.1), doc="Angle aiding noise PSD (rad^2 s).")
    profile = param.Selector(default=_LAB.profile, objects=list(inscore.PROFILES), doc="Motion profile.")
    amplitude = param.Number(_LAB.amplitude, bounds=(-5.0, 5.0),
                             doc="Acceleration amplitude of the sine and step profiles (m/s^2).")
    rate_amplitude = param.Number(_LAB.rate_amplitude, bounds=(-2.0, 2.0),
                                  doc="Angular-rate amplitude of the sine and step profiles (rad/s).")
    frequency = param.Number(_LAB.frequency, bounds=(0.0, 5.0),
                             doc="Frequency of the sine profile (Hz); the lab's 1 rad/s is 0.159 Hz.")
    step_time = param.Number(_LAB.step_time, bounds=(0.0, 1000.0), doc="Time of the step profile's step (s).")
    seed = param.Integer(0, bounds=(0, 2**31 - 1), doc="Seed of the random numbers.")
    outage = param.Boolean(False, doc="Switch the aiding off inside the outage window.")
    outage_window = param.Range((40.0, 60.0), bounds=(0.0, 1000.0), doc="Outage (start, end) in s.")
    discretization = param.Selector(default="euler", objects=["euler", "exact"],
                                    doc="Forward Euler (the lab's) or exact (expm, Van Loan).")
    # --- filter -------------------------------------------------------------------
    mode = param.Selector(default="direct", objects=list(MODE_OPTIONS), doc="Filter, or compare all.")
    tuning = param.Selector(default="matched", objects=["matched", "mistuned"],
                            doc="Matched: the filter knows the truth's Q and R; mistuned: scaled.")
    q_scale = param.Number(1.0, bounds=(0.01, 100.0), doc="Factor on the filter's Q (mistuned).")
    r_scale = param.Number(1.0, bounds=(0.01, 100.0), doc="Factor on the filter's R (mistuned).")
    p0_scale = param.Number(1.0, bounds=(0.01, 100.0), doc="Factor on the filter's initial P0.")

    def __init__(self, **params):
        super().__init__(**params)
        self._lock = threading.RLock()
        self._doc = pn.state.curdoc
        served = self._doc is not None and self._doc.session_context is not None
        self._location = pn.state.location if served else None
        self._base = inscore.Scenario()       # fields without a control (kept from load())
        self._tuning_base = inscore.Tuning()  # the same for the tuning
        self._more_outages: tuple = ()        # outage windows after the first (load(), URL)
        self._gen = 0            # generation of the newest requested run
        self._drawn = 0          # generation now on screen
        self._running = False
        self._timers: dict[str, threading.Timer] = {}
        self._syncing = False
        self.last: RunResult | None = None  # last good run (on screen)
        self.error: str = ""                # message of the alert, "" when none
        self.runs_drawn = 0
        self.runs_skipped = 0
        self._active = 0         # index of the tab on screen
        self._shows: dict[str, int] = {}  # source/text -> serial of the run it shows
        self._url_ready = not served  # served: the URL is written once the page has loaded

        b5, b2 = inscore.chi2_bounds(5), inscore.chi2_bounds(2)
        self.figs = plots.Figures(nees_bounds=b5, nis_bounds=b2)
        from .layout import FIGURE_TABS

        self._tab_sources = [self.figs.sources_of(k for row in t.rows for k in row) for t in FIGURE_TABS]
        self._tab_texts = [t.texts for t in FIGURE_TABS]
        self._make_widgets()
        self._make_panes()
        url_errors = self._read_url()
        self.param.watch(self._on_params, list(URL_PARAMS))
        self._refresh_labels()
        if served:
            pn.state.onload(self._on_load)
        self._tabs_made: set[int] = set()  # tabs whose content is made (see _on_tab)
        self._tabs_lock = threading.Lock()
        self._request(sync=True)  # fills the first tab's sources (the other tabs': when opened)
        if url_errors:
            self._show_error("The link's parameters were not all usable: " + " ".join(url_errors))
        self._layout = self._make_layout()
        self.tabs[0].extend(self._make_tab(0))  # only the first tab's figures, now
        self.tabs.param.watch(self._on_tab, "active")
        if served:  # Panel's own refusals of a widget value reach this session's alert
            _BY_DOC[self._doc] = weakref.ref(self)

    def _on_load(self) -> None:
        """The page has loaded: write the URL (the browser applies location changes only now)
        and send this session's small messages without Nagle's delay."""
        self._url_ready = True
        self._write_url()
        set_nodelay(self._doc)

    # ------------------------------------------------------------------ validation
    def coerce(self, name: str, value: Any) -> Any:
        """``value`` for parameter ``name`` checked against its bounds/objects, or
        :class:`inscore.InscoreValueError` with a sentence naming the range."""
        p = self.param[name]
        c = CONTROLS[name]
        unit = f" {c.unit}" if c.unit else ""
        if isinstance(p, param.Boolean):
            if isinstance(value, bool | np.bool_):
                return bool(value)
            if value in (0, 1, "true", "false", "True", "False"):
                return value in (1, "true", "True")
            raise InscoreValueError(f"{c.title} = {value!r} is not allowed: it is on (true) or off (false).",
                                    name)
        if isinstance(p, param.Selector):
            if value in p.objects:
                return value
            raise InscoreValueError(
                f"{c.title} = {value!r} is not allowed: choose one of "
                f"{', '.join(map(repr, p.objects))}.", name)
        if isinstance(p, param.Range):
            try:
                lo, hi = (float(v) for v in value)
            except (TypeError, ValueError):
                raise InscoreValueError(f"{c.title} = {value!r} is not allowed: give (start, end) in s.",
                                        name) from None
            if not (math.isfinite(lo) and math.isfinite(hi) and p.bounds[0] <= lo < hi <= p.bounds[1]):
                raise InscoreValueError(
                    f"{c.title} = ({lo:g}, {hi:g}) s is not allowed: it needs "
                    f"{p.bounds[0]:g} <= start < end <= {p.bounds[1]:g} s.", name)
            return (lo, hi)
        lo, hi = p.bounds
        if isinstance(p, param.Integer):
            try:
                f = float(value)
            except (TypeError, ValueError):
                f = math.nan
            if not math.isfinite(f) or f != int(f) or isinstance(value, bool):
                raise InscoreValueError(f"{c.title} = {value!r} is not allowed: it must be a whole number "
                                        f"from {lo} to {hi}.", name)
            v = int(f)
        else:
            try:
                v = float(value)
            except (TypeError, ValueError, OverflowError):
                v = math.nan
            if isinstance(value, bool) or not math.isfinite(v):
                raise InscoreValueError(f"{c.title} = {value!r} is not allowed: it must be a finite number "
                                        f"from {lo:g} to {hi:g}{unit}.", name)
        if not lo <= v <= hi:
            g = (lambda x: f"{x:,}") if isinstance(p, param.Integer) else (lambda x: f"{x:g}")
            raise InscoreValueError(f"{c.title} = {g(v)}{unit} is not allowed: the dashboard accepts "
                                    f"{g(lo)} to {g(hi)}{unit}.", name)
        return v

    def _from_widget(self, name: str, raw: Any) -> Any:
        """A widget's value in the parameter's units (log sliders hold log10)."""
        if CONTROLS[name].log:
            try:
                e = float(raw)
            except (TypeError, ValueError):
                e = math.nan
            lo, hi = self.param[name].bounds
            if not math.isfinite(e) or not (math.log10(lo) - 1e-6 <= e <= math.log10(hi) + 1e-6):
                shown = f"10^{raw!r}" if not (math.isfinite(e) and abs(e) < 300) else f"{10 ** e:g}"
                raise InscoreValueError(
                    f"{CONTROLS[name].title} = {shown} is not allowed: the dashboard accepts "
                    f"{lo:g} to {hi:g}{' ' + CONTROLS[name].unit if CONTROLS[name].unit else ''}.", name)
            return float(min(max(10 ** e, lo), hi))
        if CONTROLS[name].kind == "range" and raw is not None:
            try:
                return tuple(raw)
            except TypeError:
                return raw
        return raw

    def _to_widget(self, name: str, value: Any) -> Any:
        if CONTROLS[name].log:
            return round(math.log10(value), 4)
        return value

    # ------------------------------------------------------------------ widgets
    def _make_widgets(self) -> None:
        self.widgets: dict[str, pn.widgets.Widget] = {}
        self.labels: dict[str, pn.pane.HTML] = {}
        log_fmt = CustomJSTickFormatter(code="return Number(Math.pow(10, tick).toPrecision(3)).toString()")
        for name, c in CONTROLS.items():
            p = self.param[name]
            value = getattr(self, name)
            kw = dict(label=c.title, sizing_mode="stretch_width", margin=(2, 8))
            if c.kind == "slider" and c.log:
                lo, hi = p.bounds
                w = pn.widgets.FloatSlider(start=math.log10(lo), end=math.log10(hi), step=c.step,
                                           value=self._to_widget(name, value), format=log_fmt, **kw)
            elif c.kind == "slider":
                end = max(self.duration, value) if name == "step_time" else p.bounds[1]
                w = pn.widgets.FloatSlider(start=p.bounds[0], end=end, step=c.step, value=value, **kw)
            elif c.kind == "range":
                w = pn.widgets.RangeSlider(start=0.0, end=self.duration, step=c.step, value=value, **kw)
            elif c.kind == "select":
                w = pn.widgets.Select(options=list(p.objects), value=value, **kw)
            elif c.kind == "radio":
                w = pn.widgets.RadioButtonGroup(options=list(p.objects), value=value, color="default",
                                                **kw)
            elif c.kind == "int":
                w = pn.widgets.IntInput(start=p.bounds[0], end=p.bounds[1], value=value, **kw)
            else:
                w = pn.widgets.Checkbox(value=value, **kw)
            if c.kind in ("slider", "range"):
                w.param.watch(partial(self._on_throttled, name), "value_throttled")
                w.param.watch(partial(self._on_drag, name), "value")
            else:
                w.param.watch(partial(self._on_widget, name), "value")
            self.widgets[name] = w
            if name in ("h", "aid_interval", "q1", "q2", "q3", "q4", "r1", "r2", "T1", "T2",
                        "q_scale", "r_scale", "p0_scale", "duration", "frequency"):
                self.labels[name] = pn.pane.HTML("", styles={"font-size": "11px", "color": "#555"},
                                                 margin=(0, 12, 6, 12), sizing_mode="stretch_width")
        self.reset_button = pn.widgets.Button(label="Lab values", color="primary",
                                              sizing_mode="stretch_width", margin=(6, 8))
        self.reset_button.on_click(lambda event: self.reset())
        self.csv_button = pn.widgets.FileDownload(callback=self._csv_bytes, filename="inscore-run.csv",
                                                  label="Download CSV",
                                                  color="default", sizing_mode="stretch_width",
                                                  margin=(2, 8))
        self.npz_button = pn.widgets.FileDownload(callback=self._npz_bytes, filename="inscore-run.npz",
                                                  label="Download NPZ",
                                                  color="default", sizing_mode="stretch_width",
                                                  margin=(2, 8))

    def _make_panes(self) -> None:
        self.alert = pn.pane.Alert("", alert_type="danger", visible=False, sizing_mode="stretch_width",
                                   name="alert", margin=(4, 8))
        self.table = pn.pane.HTML("", sizing_mode="stretch_width", name="summary")
        self.note = pn.pane.HTML("", sizing_mode="stretch_width", name="note",
                                 styles={"font-size": "13px"})
        self.compare_info = pn.pane.Markdown("", sizing_mode="stretch_width", name="compare")
        self.status = pn.pane.HTML("", sizing_mode="stretch_width", name="status",
                                   styles={"font-size": "12px", "color": "#555"}, margin=(0, 10))
        self.download_note = pn.pane.HTML("", styles={"font-size": "11px", "color": "#555"}, margin=(0, 12))

    # ------------------------------------------------------------------ events
    def _on_drag(self, name: str, event) -> None:
        """A slider's ``value`` moved: commit it unless ``value_throttled`` follows soon."""
        if self._syncing:
            return
        with self._lock:
            self._cancel_timer(name)
            timer = threading.Timer(DEBOUNCE_S, self._commit_safe, args=(name, event.new))
            timer.daemon = True
            self._timers[name] = timer
        timer.start()

    def _on_throttled(self, name: str, event) -> None:
        """A slider was released: commit at once."""
        if self._syncing:
            return
        with self._lock:
            self._cancel_timer(name)
        self._commit_safe(name, event.new)

    def _cancel_timer(self, name: str) -> None:
        """Drop a pending debounced commit of ``name`` (caller holds the lock)."""
        old = self._timers.pop(name, None)
        if old is not None:
            old.cancel()

    def _on_widget(self, name: str, event) -> None:
        if self._syncing:
            return
        self._commit_safe(name, event.new)

    def _commit_safe(self, name: str, raw: Any) -> None:
        """Validate a widget value and set the parameter; never raises (a bad value: alert)."""
        try:
            with self._lock:
                value = self.coerce(name, self._from_widget(name, raw))
                if name == "outage_window":
                    value = (value[0], value[1])
                current = getattr(self, name)
                if value != current:
                    self.param.update({name: value})
                elif CONTROLS[name].log and self._to_widget(name, value) != raw:
                    self._sync_widgets([name])
        except InscoreValueError as exc:
            self._show_error(str(exc))
            self._sync_widgets([name])
        except Exception:  # never let a websocket patch kill the session
            log.exception("dashboard: refused a value for %s", name)
            self._show_error(f"{CONTROLS[name].title}: that value could not be used.")
            self._sync_widgets([name])

    def _on_params(self, *events) -> None:
        names = [e.name for e in events]
        self._request()  # first: the run starts; the labels and URL follow with its drawing
        try:
            self._sync_widgets(names)
        except Exception:
            log.exception("dashboard: widget sync failed")

    def _sync_widgets(self, names) -> None:
        with self._lock:
            self._syncing = True
            try:
                for name in names:
                    w = self.widgets.get(name)
                    if w is None:
                        continue
                    v = self._to_widget(name, getattr(self, name))
                    if name == "outage_window":
                        w.end = max(self.duration, v[1])
                    if w.value != v:
                        w.value = v
                if "duration" in names or "step_time" in names:
                    self.widgets["step_time"].end = max(self.duration, self.step_time)
                if "duration" in names:
                    ow = self.widgets["outage_window"]
                    ow.end = self.duration
                    lo, hi = self.outage_window
                    ow.value = (min(lo, self.duration), min(hi, self.duration))
            finally:
                self._syncing = False

    def _refresh_labels(self) -> None:
        mistuned = self.tuning == "mistuned"
        for n in ("q_scale", "r_scale"):
            self.widgets[n].disabled = not mistuned
        self.widgets["outage_window"].disabled = not self.outage
        for name, profiles in PROFILE_CONTROLS.items():  # shown only where they matter
            shown = self.profile in profiles
            self.widgets[name].visible = shown
            if name in self.labels:
                self.labels[name].visible = shown
        texts = side_labels(self.param.values())
        tb = self._tuning_base
        for key, own, scale in (("q_scale", tb.Q, self.q_scale), ("r_scale", tb.R, self.r_scale)):
            if own is not None:  # from the Explore tab or the link: the filter has its own Q/R
                f = scale if mistuned else 1.0
                texts[key] = (f"filter {key[0].upper()} = {f:.3g} x its own "
                              f"({', '.join(f'{x:.3g}' for x in own)}), not the truth's")
        for name, text in texts.items():
            if name in self.labels:
                self.labels[name].object = text

    # ------------------------------------------------------------------ URL
    def _read_url(self) -> list[str]:
        """Apply the URL query's parameters that pass validation; messages for the others."""
        if self._location is None:
            return []
        try:
            query = dict(self._location.query_params)
        except Exception:
            return ["the query could not be read."]
        errors, good = [], {}
        for name in URL_PARAMS:
            if name not in query:
                continue
            raw = query[name]
            try:
                if name == "outage_window":
                    raw = parse_pair(raw)
                good[name] = self.coerce(name, raw)
            except InscoreValueError as exc:
                errors.append(str(exc))
            except Exception:  # whatever a link holds, the page opens
                errors.append(f"{CONTROLS[name].title} = {str(raw)[:40]!r} could not be read.")
        extras, bad = parse_extras(query)
        errors += bad
        if extras:
            with self._lock:
                tq = {k: extras[k] for k in ("Q", "R") if k in extras}
                if tq:
                    self._tuning_base = dataclasses.replace(self._tuning_base, **tq)
                if "more_outages" in extras:
                    self._more_outages = extras["more_outages"]
        if good:
            self.param.update(**good)
            self._sync_widgets(list(good))
        return errors

    def _write_url(self) -> None:
        if self._location is None:
            return
        try:
            ours = url_query(self.values(), self._base, self._tuning_base)
            query = {k: v for k, v in self._location.query_params.items()
                     if k not in URL_PARAMS and k not in URL_EXTRAS}  # keep what is not ours
            query.update(ours)
            search = "?" + urllib.parse.urlencode(query, safe=",")
            if search != self._location.search:
                self._location.search = search
        except Exception:
            log.exception("dashboard: URL update failed")

    # ------------------------------------------------------------------ runs
    def values(self) -> dict[str, Any]:
        """The current parameter values (a snapshot), with the outage windows after the first."""
        out = {k: getattr(self, k) for k in URL_PARAMS}
        out["more_outages"] = self._more_outages
        return out

    def _visible(self) -> tuple[list[str], tuple[str, ...]]:
        """Source keys and text panes ("table", "compare") of the tab on screen."""
        i = self._active
        if i >= len(self._tab_sources):
            return [], ()
        return self._tab_sources[i], self._tab_texts[i]

    def _request(self, sync: bool = False) -> None:
        """Ask for a run with the current values (at most one in flight per session)."""
        with self._lock:
            self._gen += 1
            if self._running and not sync:
                return  # the running job sees the newer generation and starts it when done
            self._running = not sync
            job = (self._gen, self.values(), self._base, self._tuning_base)
        if sync or self._doc is None:
            self._finish(*self._work(*job))
            with self._lock:
                self._running = False
            return
        _EXECUTOR.submit(self._job, *job)

    def _work(self, gen, values, base, tuning_base):
        try:
            r = compute(values, base, tuning_base, previous=self.last)
            keys, texts = self._visible()
            r.series(keys)  # the visible tab's data, still on the worker thread
            for name in texts:
                getattr(r, name)
            return gen, r, None
        except InscoreValueError as exc:
            return gen, None, str(exc)
        except MemoryError:
            return gen, None, "The run needs more memory than the server has: shorten duration or raise h."
        except Exception as exc:  # a bug: tell the user in one sentence, log the traceback
            log.exception("dashboard: run failed")
            return gen, None, f"The run failed ({type(exc).__name__}); the last good plots stay."

    def _job(self, gen, values, base, tuning_base) -> None:
        """Worker thread: run, then schedule the drawing on the document's thread."""
        result = self._work(gen, values, base, tuning_base)
        with self._lock:
            newer = self._gen != gen
            if newer:
                self.runs_skipped += 1
                job = (self._gen, self.values(), self._base, self._tuning_base)
            else:
                self._running = False
        if newer:
            _EXECUTOR.submit(self._job, *job)  # overtaken: do not draw, run the newest
            return
        try:
            self._doc.add_next_tick_callback(partial(self._finish, *result))
        except Exception:  # the session has closed
            with self._lock:
                self._running = False

    def _finish(self, gen, result, error) -> None:
        """Document thread: draw a run (if still the newest) or show its error, with the side
        labels and the URL, all in one hold (one message to the browser)."""
        with self._lock:
            if gen != self._gen and self._drawn:
                self.runs_skipped += 1
                return
            self._drawn = gen
        try:
            with self._held():
                if error is None:
                    self.last = result
                    self._draw(result)
                    self.runs_drawn += 1
                else:
                    self._show_error(error)
                self._refresh_labels()
                if self._url_ready:
                    self._write_url()
        except Exception:
            log.exception("dashboard: drawing failed")

    def _held(self):
        """``pn.io.hold`` on the session's document (a no-op context without one)."""
        return pn.io.hold(self._doc) if self._doc is not None else contextlib.nullcontext()

    def _fill(self, r: RunResult, keys=None, texts=None) -> None:
        """Put run ``r`` into the visible tab's sources and texts (or into ``keys`` and ``texts``)
        that do not show it yet."""
        visible, shown = self._visible()
        keys = visible if keys is None else keys
        texts = shown if texts is None else texts
        stale = [k for k in keys if self._shows.get(k) != r.serial]
        data = r.series(stale)
        self.figs.update(data)
        for k in stale:
            self._shows[k] = r.serial
        for name in texts:
            if self._shows.get(name) != r.serial:
                pane = self.table if name == "table" else self.compare_info
                pane.object = getattr(r, name)
                self._shows[name] = r.serial

    def _draw(self, r: RunResult) -> None:
        self._fill(r)
        self.figs.update({}, r.scenario.outages)
        self.note.object = r.note
        self.status.object = r.status
        small = r.scenario.n_steps <= DOWNLOAD_MAX_STEPS
        self.csv_button.disabled = not small
        self.npz_button.disabled = not small
        self.download_note.object = "" if small else (
            f"Downloads are offered up to {DOWNLOAD_MAX_STEPS:,} steps; this run has "
            f"{r.scenario.n_steps:,}. Use <code>inscore run</code> for it.")
        self.error = ""
        self.alert.visible = False

    def _tab_keys(self, i: int) -> tuple[list[str], tuple[str, ...]]:
        """Source keys and text panes of tab ``i``."""
        if i >= len(self._tab_sources):
            return [], ()
        return self._tab_sources[i], self._tab_texts[i]

    def _on_tab(self, event) -> None:
        """Another tab opens: here (a Panel callback thread when served) prepare its data from
        the run on screen and, the first time, make its figures (not yet in the document); then,
        on the document's thread, put the data in and, the first time, the figures after them
        (so a figure arrives with the current run's data, never empty)."""
        i = self._active = int(event.new)
        r = self.last
        try:
            new = self._make_tab(i)
            if r is not None:
                keys, texts = self._tab_keys(i)
                r.series(keys)
                for name in texts:
                    getattr(r, name)
        except Exception:
            log.exception("dashboard: preparing a tab failed")
            return
        if self._doc is None:
            self._show_tab(i, new)
        else:
            pn.state.execute(partial(self._show_tab, i, new))

    def _make_tab(self, i: int) -> list | None:
        """Tab ``i``'s content the first time it is asked for (``None`` afterwards). Any thread."""
        from .layout import tab_content

        with self._tabs_lock:
            if i in self._tabs_made:
                return None
            self._tabs_made.add(i)
        try:
            return tab_content(self, i)
        except BaseException:
            with self._tabs_lock:
                self._tabs_made.discard(i)
            raise

    def _show_tab(self, i: int, new: list | None) -> None:
        """Document thread: tab ``i`` gets the run on screen (the newest drawn) and, when ``new``
        is given, its content after it, in one hold."""
        r = self.last
        try:
            with self._held():
                if r is not None:
                    self._fill(r, *self._tab_keys(i))
                if new:
                    self.tabs[i].extend(new)
        except Exception:
            log.exception("dashboard: showing a tab failed")

    def refused(self, exc: BaseException) -> None:
        """A widget refused a value in its own validation (e.g. a Select sent an option it does
        not have, an integer box a fraction): name the control and the value in the alert and put
        the control back on the value in use. Called from any thread; the page is changed on
        the event loop."""

        def on_loop():
            try:
                bad = []
                for name, w in self.widgets.items():
                    for model, _parent in list(getattr(w, "_models", {}).values()):
                        shown = getattr(model, "value", w.value)
                        if shown != w.value and not (isinstance(w.value, tuple)
                                                     and tuple(shown) == w.value):
                            bad.append((name, shown))
                if bad:
                    name, shown = bad[0]
                    p = self.param[name]
                    allowed = (f"choose one of {', '.join(map(repr, p.objects))}"
                               if isinstance(p, param.Selector) else
                               f"a whole number from {p.bounds[0]} to {p.bounds[1]}"
                               if isinstance(p, param.Integer) else str(exc))
                    message = f"{CONTROLS[name].title} = {shown!r} is not allowed: {allowed}."
                else:
                    message = f"A value sent to the page is not allowed: {exc}"
                with self._held():
                    self._show_error(message)
                    with self._lock:
                        self._syncing = True
                        try:
                            for name, _shown in bad:
                                self.widgets[name].param.trigger("value")
                        finally:
                            self._syncing = False
            except Exception:  # the handler of a handler: log, never raise into Bokeh
                log.exception("dashboard: showing a refused value failed")

        if self._doc is None:
            on_loop()
        else:
            self._doc.add_next_tick_callback(on_loop)

    def _show_error(self, message: str) -> None:
        self.error = message
        self.alert.object = message + " The plots show the last valid run."
        self.alert.visible = True

    # ------------------------------------------------------------------ actions
    def reset(self) -> None:
        """Set every parameter back to the lab's values ("Lab values" button)."""
        with self._lock:
            self._base = inscore.Scenario()
            self._tuning_base = inscore.Tuning()
            self._more_outages = ()
        defaults = {k: self.param[k].default for k in URL_PARAMS}
        changed = {k: v for k, v in defaults.items() if getattr(self, k) != v}
        if changed:
            self.param.update(**changed)
        else:
            self._request()

    def load(self, scenario: inscore.Scenario, tuning: inscore.Tuning | None = None) -> None:
        """Set every parameter from an engine ``scenario`` and ``tuning`` (the Explore tab).

        Fields without a control (x0, P0, further outages, the tuning's own Q/R)
        are kept and used; values outside the dashboard's ranges are refused with a message.
        """
        tuning = inscore.Tuning() if tuning is None else tuning
        new: dict[str, Any] = {}
        errors = []
        sc = scenario
        fields = {"h": sc.h, "duration": sc.duration, "aid_interval": sc.aid_interval, "T1": sc.T1,
                  "T2": sc.T2, "q1": sc.q1, "q2": sc.q2, "q3": sc.q3, "q4": sc.q4, "r1": sc.r1, "r2": sc.r2,
                  "profile": sc.profile, "amplitude": sc.amplitude, "rate_amplitude": sc.rate_amplitude,
                  "frequency": sc.frequency, "step_time": sc.step_time,
                  "discretization": sc.discretization, "outage": bool(sc.outages),
                  "q_scale": tuning.q_scale, "r_scale": tuning.r_scale, "p0_scale": tuning.p0_scale,
                  "tuning": "matched" if (tuning.q_scale == 1 and tuning.r_scale == 1 and tuning.Q is None
                                          and tuning.R is None) else "mistuned"}
        if sc.outages:
            fields["outage_window"] = tuple(sc.outages[0])
        for k, v in fields.items():
            try:
                new[k] = self.coerce(k, v)
            except InscoreValueError as exc:
                errors.append(str(exc))
        if self.mode == "compare":
            new["mode"] = "direct"
        with self._lock:
            self._base = sc
            self._more_outages = tuple(sc.outages[1:])
            self._tuning_base = inscore.Tuning(Q=tuning.Q, R=tuning.R, P0=tuning.P0, x0=tuning.x0)
        changed = {k: v for k, v in new.items() if getattr(self, k) != v}
        if changed:
            self.param.update(**changed)
        else:
            self._request()
        if errors:
            self._show_error("Loaded with changes: " + " ".join(errors))

    def _download(self, kind: str):
        r = self.last
        if r is None or r.scenario.n_steps > DOWNLOAD_MAX_STEPS:
            return None
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / f"run.{kind}"
            (inscore.save_csv if kind == "csv" else inscore.save_npz)(path, r.sim, r.est)
            return io.BytesIO(path.read_bytes())

    def _csv_bytes(self):
        return self._download("csv")

    def _npz_bytes(self):
        return self._download("npz")

    # ------------------------------------------------------------------ layout
    def _make_layout(self):
        from .layout import make_layout

        return make_layout(self)

    def __panel__(self):
        """The session's layout."""
        return self._layout


# ====================================================================== engine side
#: Source keys of the truth (one simulation array each).
_TRUTH_KEYS = ("a", "omega", "x", "v", "theta", "b1", "b2", "a_m", "omega_m")
_STATE = {s: i for i, s in enumerate(inscore.STATE_NAMES)}
#: Serial numbers of runs: a source remembers which run it shows by number, so an old run
#: (a 1e6-step one holds ~300 MB) is freed as soon as the page stops showing it.
_SERIALS = itertools.count(1)


@dataclass(eq=False)
class RunResult:
    """One engine run; the plot data are prepared on demand, per source, and kept.

    :meth:`series` gives the columns of the sources a view draws (computing only the
    missing ones), so a change redraws the visible tab without preparing the others;
    :attr:`table` and :attr:`compare` are the texts of the errors and compare tabs.
    """

    scenario: inscore.Scenario
    tuning: inscore.Tuning
    mode: str
    sim: Any
    est: Any
    ests: dict = field(default_factory=dict)
    data: dict = field(default_factory=dict)
    note: str = ""
    status: str = ""
    values: dict = field(default_factory=dict)
    serial: int = field(default_factory=lambda: next(_SERIALS))
    _texts: dict = field(default_factory=dict, repr=False)
    _lock: Any = field(default_factory=threading.Lock, repr=False)

    def var(self, i: int, est=None) -> np.ndarray:
        """(N,) the filter's variance of state ``i``: a view of ``P``'s diagonal, no copy."""
        return (self.est if est is None else est).P[:, i, i]

    def series(self, keys) -> dict[str, dict]:
        """``{key: columns}`` of the sources ``keys`` (computed on first use, then kept)."""
        with self._lock:
            for k in keys:
                if k not in self.data:
                    self.data[k] = self._series(k)
            return {k: self.data[k] for k in keys}

    def _series(self, key: str) -> dict:
        sim, est = self.sim, self.est
        t = sim.t
        L, B = plots.line, plots.band
        if key in _TRUTH_KEYS:
            return L(t, getattr(sim, key), uniform=True)
        if key in ("y_x", "y_theta"):
            return L(sim.t_aid, sim.y[:, 0 if key == "y_x" else 1])
        if key == "nees":
            return L(*self._nees())
        if key == "nis":
            return L(sim.t_aid, est.nis)
        if key in ("ins_x", "ins_theta"):
            i = _STATE[key[4:]]
            return L(t, est.x_ins[:, i] - getattr(sim, key[4:]), uniform=True)
        if key.startswith(("cmp_", "diff_")):
            return self._compare_series(key)
        kind, _, s = key.partition("_")
        i = _STATE[s]
        if kind == "est":
            return L(t, est.x_hat[:, i], uniform=True)
        if kind == "band":
            return B(t, est.x_hat[:, i], self.var(i))
        if kind == "err":
            return L(t, est.x_hat[:, i] - getattr(sim, s), uniform=True)
        if kind == "eband":
            return B(t, None, self.var(i))
        raise KeyError(key)

    def _compare_series(self, key: str) -> dict:
        if self.mode != "compare":
            return plots._empty("band" if "band" in key else "line")
        sim, t = self.sim, self.sim.t
        ff, fb = self.ests["indirect-feedforward"], self.ests["indirect-feedback"]
        L, B = plots.line, plots.band
        if key == "cmp_err_direct":
            return self._series("err_x")
        if key == "cmp_band_direct":
            return self._series("eband_x")
        if key == "cmp_err_ff":
            return L(t, ff.x_hat[:, 0] - sim.x, uniform=True)
        if key == "cmp_err_fb":
            return L(t, fb.x_hat[:, 0] - sim.x, uniform=True)
        if key == "cmp_band_indirect":
            return B(t, None, self.var(0, ff))
        i = _STATE[key[5:]]
        return L(t, self.est.x_hat[:, i] - ff.x_hat[:, i], uniform=True)

    def _nees(self) -> tuple[np.ndarray, np.ndarray]:
        ne = self._texts.get("nees")
        if ne is None:
            sim, est = self.sim, self.est
            stride = max(1, -(-sim.t.shape[0] // NEES_SAMPLES))
            sub = slice(0, None, stride)
            xt = np.column_stack([getattr(sim, s)[sub] for s in inscore.STATE_NAMES])
            ne = self._texts["nees"] = (sim.t[sub], inscore.nees(xt, est.x_hat[sub], est.P[sub]), stride)
        return ne[0], ne[1]

    @property
    def table(self) -> str:
        """The RMSE/sigma table and the NEES/NIS line (computed on first use)."""
        with self._lock:
            if "table" not in self._texts:
                sim, est = self.sim, self.est
                _, ne = self._nees()
                stride = self._texts["nees"][2]
                err = [est.x_hat[:, i] - getattr(sim, s) for i, s in enumerate(inscore.STATE_NAMES)]
                rmse = np.array([math.sqrt(float(np.dot(e, e)) / e.size) for e in err])
                rms_sigma = np.sqrt([float(np.mean(self.var(i))) for i in range(5)])
                b5, b2 = inscore.chi2_bounds(5), inscore.chi2_bounds(2)
                table = summary_table(rmse, rms_sigma, float(np.mean(ne)), inscore.fraction_inside(ne, b5),
                                      float(np.mean(est.nis)) if est.nis.size else math.nan,
                                      inscore.fraction_inside(est.nis, b2), b5, b2)
                if stride > 1:
                    table += f"<p><i>NEES evaluated on every {stride}th sample ({ne.size:,} samples).</i></p>"
                self._texts["table"] = table
            return self._texts["table"]

    @property
    def compare(self) -> str:
        """The compare tab's text: the largest direct - indirect differences and why."""
        with self._lock:
            self._compare_stats()
            return self._texts["compare"]

    @property
    def max_diff(self) -> float:
        """Largest |direct - indirect| over all states, times and both indirect modes (nan unless compare)."""
        with self._lock:
            self._compare_stats()
            return self._texts["max_diff"]

    def _compare_stats(self) -> None:
        if "compare" in self._texts:
            return
        if self.mode != "compare":
            self._texts["max_diff"] = math.nan
            self._texts["compare"] = (
                "Set **mode** to **compare** to run the direct and both indirect filters on the same "
                "data and see their difference.")
            return
        xh = self.est.x_hat
        max_ff = float(np.max(np.abs(xh - self.ests["indirect-feedforward"].x_hat)))
        max_fb = float(np.max(np.abs(xh - self.ests["indirect-feedback"].x_hat)))
        self._texts["max_diff"] = max(max_ff, max_fb)
        self._texts["compare"] = (
            f"**Largest difference** over all states and times: direct vs indirect feedforward "
            f"**{max_ff:.1e}**, direct vs indirect feedback **{max_fb:.1e}** (state units).\n\n"
            + COMPARE_EXPLANATION)


def set_nodelay(doc) -> bool:
    """Switch off Nagle's algorithm on the websocket(s) of ``doc``'s session.

    Bokeh sends a patch as many small frames (header, metadata, content, one per buffer);
    with Nagle on, the last frames can wait for the browser's delayed ACK (~40 ms) -- tornado
    documents the effect and ``set_nodelay(True)`` as its cure. Uses Bokeh's server session
    internals, so any failure is ignored (the page then only loses those milliseconds).
    """
    try:
        session = doc.session_context._session
        conns = list(session._subscribed_connections)
        for conn in conns:
            conn._socket.set_nodelay(True)
        return bool(conns)
    except Exception:
        log.debug("dashboard: could not set TCP_NODELAY", exc_info=True)
        return False


def _snap_aid(h: float, aid: float) -> float:
    k = max(1, round(aid / h))
    return k * h


def build(values: dict[str, Any], base: inscore.Scenario | None = None,
          tuning_base: inscore.Tuning | None = None) -> tuple[inscore.Scenario, inscore.Tuning]:
    """The engine's :class:`~inscore.Scenario` and :class:`~inscore.Tuning` for dashboard ``values``.

    The aiding interval is snapped to the nearest whole multiple of ``h`` and the outage window
    clipped to the run; the run size is limited to :data:`DASHBOARD_MAX_STEPS`. Raises
    :class:`inscore.InscoreValueError` (the engine's message) for an invalid combination.
    """
    base = inscore.Scenario() if base is None else base
    tb = inscore.Tuning() if tuning_base is None else tuning_base
    h, duration = float(values["h"]), float(values["duration"])
    steps = int(math.floor(duration / h + 1e-9)) + 1
    if steps > DASHBOARD_MAX_STEPS:
        raise InscoreValueError(
            f"duration / h = {duration:g} s / {h:g} s = {steps:,} steps is over this shared dashboard's "
            f"limit of {DASHBOARD_MAX_STEPS:,} steps: shorten duration or increase h (or use "
            f"`inscore run` on your own machine).", "duration")
    outages = tuple(values.get("more_outages", base.outages[1:]))
    if values["outage"]:
        s0, s1 = values["outage_window"]
        s0, s1 = min(s0, duration), min(s1, duration)
        if s1 > s0:
            outages = ((s0, s1),) + tuple(w for w in outages if w[1] <= duration and w[0] < w[1])
    else:
        outages = ()
    kw = {k: values[k] for k in ("h", "duration", "T1", "T2", "q1", "q2", "q3", "q4", "r1", "r2",
                                 "profile", "amplitude", "rate_amplitude", "frequency", "step_time",
                                 "discretization")}
    kw["aid_interval"] = _snap_aid(h, float(values["aid_interval"]))
    kw["outages"] = outages
    with _WARN_LOCK, warnings.catch_warnings():
        warnings.simplefilter("ignore", InscoreWarning)
        sc = base.replace(**kw)
    mistuned = values["tuning"] == "mistuned"
    tuning = inscore.Tuning(q_scale=values["q_scale"] if mistuned else 1.0,
                            r_scale=values["r_scale"] if mistuned else 1.0,
                            p0_scale=values["p0_scale"], Q=tb.Q, R=tb.R, P0=tb.P0, x0=tb.x0)
    return sc, tuning


def discretization_note(sc: inscore.Scenario) -> str:
    """One line on the discretization: Euler's variance inflation ``1/(1 - h/2T)`` at this h/T."""
    i1 = inscore.euler_variance_inflation(sc.h, sc.T1)
    i2 = inscore.euler_variance_inflation(sc.h, sc.T2)
    pct = lambda i: "unstable" if math.isinf(i) else f"+{100 * (i - 1):.1f}%"  # noqa: E731
    if sc.discretization == "euler":
        warn = " <b>That is a visible bias: use a smaller h or exact.</b>" if max(i1, i2) > 1.05 else ""
        return (f"<b>Discretization:</b> forward Euler at h = {sc.h:g} s inflates the bias variances by "
                f"1/(1 - h/2T): b1 {pct(i1)} (h/T1 = {sc.h / sc.T1:.3g}), b2 {pct(i2)} "
                f"(h/T2 = {sc.h / sc.T2:.3g}); truth and filter share it, so the filter stays "
                f"consistent.{warn}")
    return (f"<b>Discretization:</b> exact (Phi = expm(A h), Qd by Van Loan): no variance inflation; "
            f"Euler at this h would inflate b1 by {pct(i1)} and b2 by {pct(i2)}.")


def _fmt(v: float) -> str:
    return "nan" if not np.isfinite(v) else f"{v:.3g}"


def summary_table(rmse: np.ndarray, sigma: np.ndarray, nees_mean: float, nees_in: float,
                  nis_mean: float, nis_in: float, b5, b2) -> str:
    """HTML table of RMSE and RMS sigma per state plus the NEES/NIS consistency line."""
    rows = "".join(
        f"<tr><td>{n}</td><td>{u}</td><td>{_fmt(r)}</td><td>{_fmt(s)}</td>"
        f"<td>{_fmt(r / s) if s > 0 else 'nan'}</td></tr>"
        for n, u, r, s in zip(inscore.STATE_NAMES, inscore.STATE_UNITS, rmse, sigma, strict=True))
    return (
        "<table class='inscore-summary'><thead><tr><th>state</th><th>unit</th><th>RMSE</th>"
        "<th>RMS sigma (filter)</th><th>RMSE / sigma</th></tr></thead>"
        f"<tbody>{rows}</tbody></table>"
        f"<p>NEES: mean {_fmt(nees_mean)} (5 if consistent), {100 * nees_in:.1f}% of samples inside "
        f"[{b5[0]:.2f}, {b5[1]:.2f}] (95% expected). NIS: mean {_fmt(nis_mean)} (2 if consistent), "
        f"{100 * nis_in:.1f}% inside [{b2[0]:.3f}, {b2[1]:.2f}].</p>")


def _every(k: int) -> str:
    if k == 1:
        return "every"
    suffix = "th" if 10 <= k % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(k % 10, "th")
    return f"every {k}{suffix}"


def side_labels(v: dict[str, Any]) -> dict[str, str]:
    """The small text beside each numeric control: its value and, for noise, the discrete sigma."""
    h = float(v["h"])
    aid = _snap_aid(h, float(v["aid_interval"]))
    sq = math.sqrt
    out = {
        "h": f"h = {h:.3g} s: {1 / h:.4g} IMU samples per second",
        "duration": f"{int(math.floor(v['duration'] / h + 1e-9)) + 1:,} steps "
                    f"(limit {DASHBOARD_MAX_STEPS:,})",
        "aid_interval": f"{aid:.3g} s: aiding at {_every(round(aid / h))} IMU sample",
        "T1": f"T1 = {v['T1']:.3g} s; Euler needs h &lt; 2 T1",
        "T2": f"T2 = {v['T2']:.3g} s; Euler needs h &lt; 2 T2",
        "q1": f"q1 = {v['q1']:.3g}: accelerometer noise sigma sqrt(q1/h) = {sq(v['q1'] / h):.3g} m/s^2",
        "q2": f"q2 = {v['q2']:.3g}: bias b1 sigma sqrt(q2 T1/2) = {sq(v['q2'] * v['T1'] / 2):.3g} m/s^2",
        "q3": f"q3 = {v['q3']:.3g}: gyro noise sigma sqrt(q3/h) = {sq(v['q3'] / h):.3g} rad/s",
        "q4": f"q4 = {v['q4']:.3g}: bias b2 sigma sqrt(q4 T2/2) = {sq(v['q4'] * v['T2'] / 2):.3g} rad/s",
        "r1": f"r1 = {v['r1']:.3g}: position aiding sigma sqrt(r1/h_aid) = {math.sqrt(v['r1'] / aid):.3g} m",
        "r2": f"r2 = {v['r2']:.3g}: angle aiding sigma sqrt(r2/h_aid) = {math.sqrt(v['r2'] / aid):.3g} rad",
        "q_scale": f"filter Q = {v['q_scale']:.3g} x true Q" if v["tuning"] == "mistuned"
                   else "matched: filter Q = true Q",
        "r_scale": f"filter R = {v['r_scale']:.3g} x true R" if v["tuning"] == "mistuned"
                   else "matched: filter R = true R",
        "p0_scale": f"filter P0 = {v['p0_scale']:.3g} x true P0",
        "frequency": (f"period {1 / v['frequency']:.3g} s, 2 pi f = {2 * math.pi * v['frequency']:.3g} rad/s"
                      if v["frequency"] > 0 else "f = 0: a constant a = 0, omega = rate amplitude"),
    }
    return out


def compute(values: dict[str, Any], base: inscore.Scenario | None = None,
            tuning_base: inscore.Tuning | None = None, previous: RunResult | None = None) -> RunResult:
    """Run the engine for dashboard ``values``; the plot data follow on demand (:meth:`RunResult.series`).

    ``previous``: the last run; its simulation is reused when only the filter changed (mode,
    tuning, P0), its filter runs too when nothing of theirs changed. Raises
    :class:`inscore.InscoreValueError` for an invalid combination.
    """
    sc, tuning = build(values, base, tuning_base)
    mode = values["mode"]
    seed = int(values["seed"])
    same_sim = previous is not None and previous.scenario == sc and previous.sim.seed == seed
    sim = previous.sim if same_sim else inscore.simulate(sc, seed=seed)
    modes = list(inscore.MODES) if mode == "compare" else [mode]
    old = previous.ests if same_sim and previous.tuning == tuning else {}
    ests = {m: old[m] if m in old else inscore.run_filter(sim, m, tuning) for m in modes}
    tuned = f", tuning {values['tuning']}" if values["tuning"] != "matched" else ""
    status = (f"{sc.n_steps:,} steps, {sim.aid_index.size:,} aiding epochs, mode {mode}{tuned}, "
              f"seed {values['seed']}.")
    if abs(sc.aid_interval - float(values["aid_interval"])) > 1e-9 * sc.aid_interval:
        status += f" Aiding interval snapped to {sc.aid_interval:g} s (a whole multiple of h)."
    if values["outage"] and not sc.outages:
        status += " The outage window lies after the end of the run: no outage."
    if sc.profile == "step" and sc.step_time >= sc.duration:
        status += " The step time lies after the end of the run: no step."
    return RunResult(scenario=sc, tuning=tuning, mode=mode, sim=sim, est=ests[modes[0]], ests=ests,
                     note=discretization_note(sc), status=status, values=dict(values))


def parse_pair(raw: Any) -> tuple[float, float]:
    """``"40,60"``, ``[40, 60]`` or ``"[40, 60]"`` -> ``(40.0, 60.0)`` (InscoreValueError otherwise)."""
    if isinstance(raw, str):
        raw = raw.strip("[]() ").split(",")
    try:
        a, b = raw
        return float(a), float(b)
    except (TypeError, ValueError):
        raise InscoreValueError(f"outage window = {raw!r} is not allowed: give start,end in s.",
                                "outage_window") from None


#: URL keys beyond the controls: what ``load()`` may bring that has no widget.
URL_EXTRAS = ("Q", "R", "more_outages")


def _g(x: float) -> str:
    return f"{x:.6g}"


def url_query(values: dict[str, Any], base: inscore.Scenario | None = None,
              tuning_base: inscore.Tuning | None = None) -> dict[str, str]:
    """The URL query for parameter ``values`` (short, readable numbers; a default that 6 digits
    cannot hold, like the lab's frequency 1/(2 pi) Hz, in full), plus the extras of ``load()``:
    the tuning's own ``Q``/``R`` and the outage windows after the first (``more_outages``)."""
    out = {}
    for k in URL_PARAMS:
        v = values[k]
        if isinstance(v, bool):
            out[k] = "true" if v else "false"
        elif isinstance(v, float):
            out[k] = _g(v)
            if float(out[k]) != v and v == Dashboard.param[k].default:
                out[k] = repr(v)
        elif isinstance(v, tuple):
            out[k] = ",".join(_g(x) for x in v)
        else:
            out[k] = str(v)
    if tuning_base is not None:
        for k in ("Q", "R"):
            if getattr(tuning_base, k) is not None:
                out[k] = ",".join(_g(x) for x in getattr(tuning_base, k))
    more = values.get("more_outages") or ()
    if more:
        out["more_outages"] = ",".join(f"{_g(a)}-{_g(b)}" for a, b in more)
    return out


def parse_extras(query: dict[str, str]) -> tuple[dict[str, Any], list[str]]:
    """The URL's ``Q``, ``R`` and ``more_outages``, checked by the engine: ``({field: value}, errors)``."""
    good: dict[str, Any] = {}
    errors = []
    for key, n, what in (("Q", 4, "q1,q2,q3,q4 of the filter"), ("R", 2, "r1,r2 of the filter")):
        if key not in query:
            continue
        raw = str(query[key])
        try:
            vals = tuple(float(x) for x in raw.split(","))
            if len(vals) != n:
                raise ValueError
            inscore.Tuning(**{key: vals})  # the engine's validation
            good[key] = vals
        except InscoreValueError as exc:
            errors.append(f"{key}: {exc}")
        except (TypeError, ValueError):
            errors.append(f"{key} = {raw[:40]!r} is not allowed: give {n} numbers ({what}), comma-separated.")
    if "more_outages" in query:
        raw = str(query["more_outages"])
        try:
            wins = tuple(tuple(float(x) for x in w.split("-")) for w in raw.split(",") if w)
            if not all(len(w) == 2 and 0 <= w[0] < w[1] <= _DURATION_MAX for w in wins):
                raise ValueError
            good["more_outages"] = wins
        except (TypeError, ValueError):
            errors.append(f"more_outages = {raw[:40]!r} is not allowed: give start-end windows in s, "
                          f"comma-separated, with 0 <= start < end <= {_DURATION_MAX:g}.")
    return good, errors


#: session document -> weak reference to its Dashboard (for Panel's exception handler)
_BY_DOC: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _exception_handler(exc: BaseException) -> None:
    """``pn.config.exception_handler``: an exception Panel caught while applying a change from
    the browser (a widget's own validation) becomes that session's alert, never a traceback."""
    log.warning("dashboard: a change from the browser was refused: %s", exc)
    doc = pn.state.curdoc
    ref = _BY_DOC.get(doc) if doc is not None else None
    dash = ref() if ref is not None else None
    if dash is not None:
        dash.refused(exc)


# Process-wide (set outside any session: Panel keeps per-session copies of settings made
# inside one). Panel calls it with the session's document as pn.state.curdoc.
if pn.config.exception_handler is None:
    pn.config.exception_handler = _exception_handler


def create_app() -> pn.viewable.Viewable:
    """A new dashboard for one session (the URL query sets its parameters)."""
    try:
        return Dashboard()
    except Exception:  # never a traceback in the browser: one sentence, the details in the log
        log.exception("dashboard: the session could not be created")
        return pn.pane.Alert("The dashboard could not start for this link; try it without the part "
                             "after '?' or press reload.", alert_type="danger")
