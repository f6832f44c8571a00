"""The Allan deviation tab: the IMU's noise as the field characterises it, and a fit of an upload.

Two log-log figures (accelerometer, gyro) show the overlapping ADEV of a still recording of
the current IMU (``inscore.allan_deviation``), the same sensors at ``h / 10`` over
:data:`FINE_FRACTION` of the recording (a fifth of the samples: h-invariance where h matters
most, at short tau; the cost stays within the dashboard's budget, ``benchmarks/allan.py``),
the closed form, the -1/2 line read at tau = 1 s, the bias-instability region,
and the current noise settings in datasheet units as markers, with the IEEE readings of the
curves in the summary. A still recording (phyphox's or Sensor Logger's CSV or zip export, or
``t,a,omega``) uploaded over HTTP (:mod:`app.views.upload` in the page, :mod:`app.server.upload`
on the server, up to :data:`UPLOAD_LIMIT_BYTES`) is parsed and fitted on the engine's pool as
``inscore fit-sensor`` does (IEEE readings, fit, the tau range where the fit holds), while the
page keeps answering; its name and anything echoed from it are shown as escaped text.
"""

from __future__ import annotations

import hashlib
import logging
import math
import threading

import numpy as np
import panel as pn
from bokeh.models import BoxAnnotation, ColumnDataSource, HoverTool
from bokeh.plotting import figure

import inscore
from inscore.caches import ByteLRU, nbytes_of, sized_lru_cache

from ..figures.download import with_download
from ..figures.specs import OKABE_ITO
from ..server.scheduler import run_pool
from ..server.upload import MAX_UPLOAD_BYTES, UPLOAD_PATH, accept_uploads
from . import RunLike, TabContext, TabView
from .common import markdown
from .messages import QUOTE_LIMIT, clip, html, message_pane, pre, strong
from .upload import UploadInput

__all__ = ["FINE_FRACTION", "LENGTHS", "UPLOAD_LIMIT_BYTES", "AllanView"]

log = logging.getLogger(__name__)

#: Recording lengths offered (label -> s).
LENGTHS = {"10 minutes": 600.0, "1 hour": 3600.0, "4 hours": 14400.0}
#: The h/10 recording's length as a fraction of the main one's.
FINE_FRACTION = 0.02
#: Largest upload (bytes): the HTTP endpoint's limit (:data:`app.server.upload.MAX_UPLOAD_BYTES`).
UPLOAD_LIMIT_BYTES = MAX_UPLOAD_BYTES

_SIM, _SIM10, _CF, _LINE, _DS, _FIT = (OKABE_ITO[c] for c in ("blue", "sky blue", "black", "bluish green",
                                                             "vermillion", "reddish purple"))
_DEG = math.pi / 180
_G0 = 9.80665  # standard gravity (m/s^2), as the grades use it
_SENSORS = (("accel", "accelerometer error a_m - a", "m/s^2"),
            ("gyro", "gyro error omega_m - omega", "rad/s"))


@sized_lru_cache("allan curves", maxsize=32, entry_bytes=2**17)  # two ADEV curves of ~100 points
def _sensor_curves(sensor: str, fields: tuple, duration: float, seed: int):
    """One sensor's ADEV at h and at h/10 (over FINE_FRACTION of the length), cached on that
    sensor's fields ``(h, q_white, q_bias, T, discretization)`` only: a T1 move leaves the gyro's
    curves as they are (each curve is ~half of the tab's time)."""
    h, qw, qb, T, disc = fields
    # the other sensor's fields mirror this one's: valid whenever these are, and never read
    sc = inscore.Scenario(h=h, aid_interval=h, q1=qw, q2=qb, q3=qw, q4=qb, T1=T, T2=T,
                          discretization=disc)
    fine = sc.replace(h=h / 10, aid_interval=h / 10)
    return tuple(inscore.allan_of_series(inscore.still_error(s, sensor, seed=seed, duration=d), s.h)
                 for s, d in ((sc, duration), (fine, duration * FINE_FRACTION)))


def _curves(key: tuple, duration: float, seed: int) -> dict:
    """``{sensor: (ADEV at h, ADEV at h/10)}`` for the IMU's fields ``key`` = ``(h, q1, q2, q3,
    q4, T1, T2, discretization)``: the curves of ``inscore.allan_deviation`` (tested)."""
    h, q1, q2, q3, q4, T1, T2, disc = key
    return {"accel": _sensor_curves("accel", (h, q1, q2, T1, disc), duration, seed),
            "gyro": _sensor_curves("gyro", (h, q3, q4, T2, disc), duration, seed)}


#: The fits of the last two distinct uploads (in the process's memory budget, inscore.caches).
_FITS = ByteLRU(max_bytes=64 * 2**20, max_entries=2, name="allan uploads")


def _fit_upload(name: str, data: bytes) -> dict:
    """The fits of an upload (:func:`inscore.parse_export`, :func:`inscore.fit_recording`),
    kept for the last two distinct files (a page that reruns does not parse again)."""
    key = hashlib.sha1(name.encode() + b"\0" + data).hexdigest()
    hit = _FITS.get(key)
    if hit is None:
        hit = inscore.fit_recording(inscore.parse_export(data, name))
        _FITS.put(key, hit, nbytes_of(hit))
    return hit


def _bias_instability(sensors: dict) -> str:
    """The IEEE bias instability of the simulated curves (flat minimum / 0.664), as a sentence."""
    parts = []
    for key, unit, scale in (("accel", "µg", 1e6 / _G0), ("gyro", "°/h", 3600 / _DEG)):
        r = sensors[key]["ieee"]
        if r.bias_instability is None:
            continue
        word = "" if r.bias_is_floor else "below "
        parts.append(f"{key} {word}{r.bias_instability * scale:.3g} {unit} at tau {r.bias_tau:.3g} s")
    return ("IEEE bias instability (flat minimum / 0.664): " + ", ".join(parts) + ".") if parts else ""


class AllanView(TabView):
    """The "Allan deviation" tab (see the module docstring)."""

    title = "Allan deviation"
    text = (
        "**What am I looking at?** The Allan deviation of the IMU's errors while it stands still "
        "(an overlapping ADEV, as IEEE Std 952 characterises gyros): for each averaging time "
        "tau, how much two successive tau-averages of the reading differ. White noise falls "
        "with slope -1/2; read at tau = 1 s that line *is* the datasheet's noise density "
        "(VRW, ARW), `sqrt(q1)` and `sqrt(q3)`. The Gauss-Markov bias adds a bump near "
        "tau = 1.9 T at about 0.62 of its sigma (shaded: the bias-instability region). The "
        "light dashed curve is the same sensor at h/10 (over the first minute or so): it lies on "
        "the dark one, because changing h never changes the sensors.\n\n"
        "**Try this:** choose the consumer and the tactical sensor grades and compare where "
        "each curve bottoms out; then leave a phone still on a table for an hour, record it with "
        "phyphox or Sensor Logger, upload the export (its zip, or the Accelerometer and "
        "Gyroscope CSVs) and see which grade it is.")

    def figure_names(self) -> tuple[str, ...]:
        """The lab's names of the two figures: ``accel`` and ``gyro``."""
        return tuple(key for key, _, _ in _SENSORS)

    def figure_pane(self, name: str):
        """The pane of figure ``name`` (once built)."""
        return self._panes[name]

    def lab_build(self, ctx: TabContext):
        """The two figures only, for a lab step: no recording length (the hour), no upload (the
        session's uploads stay the tab's)."""
        self._start(ctx)
        self._figures()
        self.summary = self.fit_out = None
        return None

    def _start(self, ctx: TabContext) -> None:
        self._ctx = ctx
        #: the last upload: {"name", "size", "gen", "state": "fitting"|"done"|"error", "fits", "error"}
        self._upload: dict | None = None
        self._gen = 0
        self._lock = threading.Lock()
        self._duration = LENGTHS["1 hour"]

    def build(self, ctx: TabContext):
        self._start(ctx)
        figs = self._figures()
        self.length = pn.widgets.Select(label="recording length", options=list(LENGTHS),
                                        value="1 hour", width=160)
        self.length.param.watch(self._on_length, "value")
        doc = pn.state.curdoc
        sc = getattr(doc, "session_context", None) if doc is not None else None
        self._doc = doc if sc is not None else None
        self.upload = UploadInput(
            label=f"Still recording to fit (phyphox or Sensor Logger export: zip or CSV, or "
                  f"t,a,omega CSV), up to {UPLOAD_LIMIT_BYTES / 1e6:g} MB",
            accept=".csv,.txt,.zip", limit=UPLOAD_LIMIT_BYTES, url=self._upload_url(sc),
            session_id=str(sc.id) if sc is not None else "", sizing_mode="stretch_width")
        if self._doc is not None:
            accept_uploads(self._doc, self.receive_upload)
        self.summary = markdown("", sizing_mode="stretch_width")
        self.fit_out = message_pane(html(  # the upload's name and contents: escaped text
            "Upload a still recording: phyphox's or Sensor Logger's export (the zip, or its "
            "Accelerometer and Gyroscope CSV), or columns t,a,omega, up to "
            f"{UPLOAD_LIMIT_BYTES / 1e6:g} MB; longer ones: inscore fit-sensor FILE."), name="upload")
        return pn.Column(pn.Row(self.length, self.summary, sizing_mode="stretch_width"),
                         pn.FlexBox(*figs, sizing_mode="stretch_width"),
                         markdown("**Fit a sensor from a recording**"),
                         self.upload, self.fit_out, sizing_mode="stretch_width")

    def _figures(self) -> list:
        """The two log-log figures and their sources (``_src``, ``_box``, ``_panes``); their panes."""
        self._src: dict[str, ColumnDataSource] = {}
        self._box: dict[str, BoxAnnotation] = {}
        figs = []
        for key, title, unit in _SENSORS:
            f = figure(title=title, x_axis_type="log", y_axis_type="log", height=400,
                       sizing_mode="stretch_width", min_width=300,
                       x_axis_label="averaging time tau (s)", y_axis_label=f"Allan deviation ({unit})",
                       tools="pan,wheel_zoom,box_zoom,reset")
            with_download(f)  # PNG, SVG, the data drawn as CSV
            s = {n: ColumnDataSource({"tau": [], "adev": []}) for n in
                 ("sim", "sim10", "cf", "white", "one", "ds", "rec", "fit")}
            s["ds"].data = {"tau": [], "adev": [], "label": []}
            box = BoxAnnotation(fill_color=_DS, fill_alpha=0.08, line_alpha=0, visible=False)
            f.add_layout(box)
            r = f.line("tau", "adev", source=s["sim"], color=_SIM, line_width=2.5,
                       legend_label="simulated, h")
            f.scatter("tau", "adev", source=s["sim"], color=_SIM, size=5)
            f.line("tau", "adev", source=s["sim10"], color=_SIM10, line_width=2, line_dash="dashed",
                   legend_label="simulated, h/10")
            f.line("tau", "adev", source=s["cf"], color=_CF, line_width=1, legend_label="closed form")
            f.line("tau", "adev", source=s["white"], color=_LINE, line_dash="dotted", line_width=2,
                   legend_label="-1/2 line")
            f.scatter("tau", "adev", source=s["one"], color=_LINE, size=10, legend_label="read at 1 s")
            f.scatter("tau", "adev", source=s["ds"], marker="diamond", color=_DS, size=14,
                      legend_label="datasheet units")
            f.scatter("tau", "adev", source=s["rec"], marker="square", color=_FIT, size=6,
                      legend_label="upload")
            f.line("tau", "adev", source=s["fit"], color=_FIT, line_width=2, legend_label="fit")
            f.add_tools(HoverTool(renderers=[r], tooltips=[("tau", "@tau{0.000g} s"),
                                                           ("ADEV", f"@adev{{0.000e}} {unit}")]))
            leg = f.legend[0]                 # below the plot, in columns: no curve hidden
            f.center.remove(leg)
            f.add_layout(leg, "below")
            leg.ncols, leg.click_policy, leg.label_text_font_size = 3, "hide", "9pt"
            leg.spacing, leg.margin, leg.padding = 0, 4, 4
            self._src[key], self._box[key] = s, box
            figs.append(pn.pane.Bokeh(f, sizing_mode="stretch_width", min_width=300))
        self._panes = dict(zip(self.figure_names(), figs, strict=True))
        return figs

    @staticmethod
    def _upload_url(session_context) -> str:
        """The endpoint's path beside the page's own (the server's ``--prefix`` included)."""
        req = getattr(session_context, "request", None) if session_context is not None else None
        path = str(getattr(req, "path", "") or "/")
        return path.rsplit("/", 1)[0] + UPLOAD_PATH

    def _on_length(self, event) -> None:
        self._duration = LENGTHS[event.new]
        self._ctx.rerun()

    def receive_upload(self, name: str, data: bytes) -> str:
        """An upload's bytes (:func:`app.server.upload.accept_uploads`; the event loop's thread in
        a served page): parse and fit them on the engine's pool (latest upload wins), show
        "fitting" meanwhile; returns at once with the sentence the uploader shows."""
        size = len(data)
        shown = clip(name, QUOTE_LIMIT)  # the messages quote a short name; the parser reads it all
        with self._lock:
            self._gen += 1
            gen = self._gen
            self._upload = {"name": shown, "size": size, "gen": gen, "state": "fitting"}
        if size > UPLOAD_LIMIT_BYTES:
            self._finished(gen, error=f"{shown} has {size:,} bytes, over the upload limit of "
                                      f"{UPLOAD_LIMIT_BYTES:,}; fit it with inscore fit-sensor.")
            return f"{shown} is over the upload limit of {UPLOAD_LIMIT_BYTES / 1e6:g} MB."
        if self._doc is None:          # a page outside a server (a test): fit here and now
            self._fit(gen, name, data)
            return f"{shown} was fitted."
        self._ctx.rerun()              # shows "fitting" at once
        run_pool().submit(self._fit, gen, name, data)
        return (f"{shown} received ({size / 1e6:.1f} MB): parsing and fitting it; the result "
                f"appears below.")

    def _fit(self, gen: int, name: str, data: bytes) -> None:
        """Worker thread: the fit of an upload, then this tab again (unless a newer upload came)."""
        try:
            self._finished(gen, fits=_fit_upload(name, data))
        except inscore.InscoreValueError as e:
            self._finished(gen, error=clip(e))  # it may echo the file's header
        except Exception as e:  # never a traceback in the page: one sentence, the log has it
            log.exception("allan: fitting the upload %r failed", name)
            self._finished(gen, error=f"{clip(name, QUOTE_LIMIT)} could not be fitted "
                                      f"({type(e).__name__}).")

    def _finished(self, gen: int, fits=None, error: str | None = None) -> None:
        with self._lock:
            if gen != self._gen:
                return                 # overtaken by a newer upload
            self._upload = {**self._upload, "state": "error" if error else "done",
                            "fits": fits, "error": error}
        if self._doc is not None:
            self._ctx.rerun()

    # ------------------------------------------------------------------ worker thread
    def prepare(self, run: RunLike) -> dict:
        sc = run.scenario
        duration = getattr(self, "_duration", LENGTHS["1 hour"])
        seed = int((run.values or {}).get("seed", 0))
        key = (sc.h, sc.q1, sc.q2, sc.q3, sc.q4, sc.T1, sc.T2, sc.discretization)
        curves = _curves(key, duration, seed)
        fig = inscore.datasheet_figures(sc.q1, sc.q2, sc.q3, sc.q4, sc.T1, sc.T2)
        out: dict = {"sensors": {}, "fit": None, "fit_error": None}
        for name, (qw, qb, T, bias_si) in {
                "accel": (sc.q1, sc.q2, sc.T1, math.sqrt(sc.q2 * sc.T1 / 2)),
                "gyro": (sc.q3, sc.q4, sc.T2, math.sqrt(sc.q4 * sc.T2 / 2))}.items():
            c, c10 = curves[name]
            tau_cf = np.geomspace(c.tau[0], c.tau[-1], 120)
            n_read = inscore.read_white_noise(c.tau, c.adev)
            ds_tau, ds_val = [1.0], [math.sqrt(qw)]
            labels = ["noise density"]
            if qb > 0:
                ds_tau.append(inscore.GM_PEAK_TAU * T)
                ds_val.append(bias_si)
                labels.append("bias sigma")
            out["sensors"][name] = {
                "sim": {"tau": c.tau, "adev": c.adev}, "sim10": {"tau": c10.tau, "adev": c10.adev},
                "cf": {"tau": tau_cf, "adev": inscore.adev_closed_form(tau_cf, qw, qb, T)},
                "white": {"tau": c.tau[[0, -1]], "adev": n_read / np.sqrt(c.tau[[0, -1]])},
                "one": {"tau": [1.0], "adev": [n_read]},
                "ds": {"tau": ds_tau, "adev": ds_val, "label": labels},
                "region": inscore.bias_instability_region(qw, qb, T, tau_max=c.tau[-1]),
                "read": n_read, "ieee": inscore.ieee_readings(c)}
        out["summary"] = (f"{duration / 3600:g} h still at h = {sc.h:g} s: read at 1 s, "
                          f"VRW {out['sensors']['accel']['read'] * 60:.3g} m/s/√h "
                          f"(set {fig.vrw:.3g}), ARW {out['sensors']['gyro']['read'] * 60 / _DEG:.3g} "
                          f"°/√h (set {fig.arw:.3g}); bias σ {fig.accel_bias:.3g} µg, "
                          f"{fig.gyro_bias:.3g} °/h. {_bias_instability(out['sensors'])}")
        out["upload"] = up = dict(getattr(self, "_upload", None) or {})
        if up.get("state") == "done":
            out["fit"] = {k: {"rec": {"tau": f.curve.tau, "adev": f.curve.adev},
                              "fit": {"tau": f.curve.tau, "adev": f.model(f.curve.tau)},
                              "text": f"{f.source}\n{inscore.fit_text(f)}", "fields": f.fields()}
                          for k, f in up["fits"].items()}
        elif up.get("state") == "error":
            out["fit_error"] = up["error"]
        return out

    # ------------------------------------------------------------------ document thread
    def show(self, payload: dict) -> None:
        for name, d in payload["sensors"].items():
            src = self._src[name]
            for k in ("sim", "sim10", "cf", "white", "one", "ds"):
                src[k].data = {c: np.asarray(v) for c, v in d[k].items()}
            box, region = self._box[name], d["region"]
            box.visible = region is not None
            if region is not None:
                box.left, box.right = region[0], region[1]
            fit = (payload["fit"] or {}).get(name)
            for k in ("rec", "fit"):
                src[k].data = ({c: np.asarray(v) for c, v in fit[k].items()} if fit
                               else {"tau": [], "adev": []})
        if self.summary is None:  # the lab's figures only (lab_build)
            return
        self.summary.object = payload["summary"]
        up = payload.get("upload") or {}
        if payload["fit_error"]:
            self.fit_out.object = html(strong("The upload was not fitted:"), " ", payload["fit_error"])
        elif payload["fit"]:
            fields = {}
            for f in payload["fit"].values():
                fields.update(f["fields"])
            items = ", ".join(f"{k} = {v:.4g}" for k, v in fields.items())
            self.fit_out.object = html(strong("Fitted:"), " ", up.get("name", ""),
                                       *(pre(f["text"]) for f in payload["fit"].values()),
                                       strong("Scenario fields:"), " ", items)
        elif up.get("state") == "fitting":
            self.fit_out.object = html(strong("Fitting:"), " ",
                                       f"{up['name']} ({up['size'] / 1e6:.1f} MB): parsing it and "
                                       f"computing its Allan deviation; the page keeps answering.")
