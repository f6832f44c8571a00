"""One engine run of the dashboard and the series its views draw.

:func:`build` turns the dashboard's parameter values into an :class:`inscore.Scenario` and
:class:`inscore.Tuning`; :func:`compute` runs the engine and returns a :class:`RunResult`,
whose plot data (:meth:`RunResult.series`) and texts are made on demand, on the thread
that asks (a worker thread: no Bokeh or Panel here), and kept.
"""

from __future__ import annotations

import itertools
import math
import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import inscore
from inscore import InscoreValueError
from inscore.caches import MEMORY, BudgetExceeded

from ..figures import plots
from ..views import messages
from ..views.texts import COMPARE_EXPLANATION

__all__ = ["DASHBOARD_MAX_STEPS", "DOWNLOAD_MAX_STEPS", "NEES_SAMPLES", "RUN_BYTES_FIXED",
           "RUN_BYTES_PER_STEP", "RunResult", "build", "compute", "discretization_note", "run_bytes",
           "summary_table"]

#: Largest run (IMU samples) one dashboard session may ask for on a shared server.
DASHBOARD_MAX_STEPS = 2_000_000
#: Largest run offered as a CSV/NPZ download (bigger runs: ``inscore run`` on your machine).
DOWNLOAD_MAX_STEPS = 200_000
#: NEES is computed on at most this many samples (evenly strided) per run.
NEES_SAMPLES = 50_000
#: Bytes a run may hold per IMU step at its peak once every tab has drawn it: the simulation,
#: the three filter modes' estimates, the smoother, the series and the engine's temporaries
#: (resident memory measured: ~620 bytes a step at 4e5 and 2e6 steps, ~470 of them held after).
#: A run reserves this much of its process's memory budget (:mod:`inscore.caches`) for as long
#: as its :class:`RunResult` is alive; one that does not fit is refused before it starts.
RUN_BYTES_PER_STEP = 640
#: The part of a run's bytes that does not grow with its steps.
RUN_BYTES_FIXED = 2**20

#: Source keys of the truth (one simulation array each).
TRUTH_KEYS = ("a", "omega", "x", "v", "theta", "b1", "b2", "a_m", "omega_m")
_STATE = {s: i for i, s in enumerate(inscore.STATE_NAMES)}
#: Serial numbers of runs: a source remembers which run it shows by number, so an old run
#: (a long one holds hundreds of MB) is freed as soon as the page stops showing it.
_SERIALS = itertools.count(1)


def _no_data(key: str) -> dict[str, np.ndarray]:
    cols = ("t", "lo", "hi") if "band" in key else ("t", "y")
    return {c: np.zeros(0, dtype=np.float32) for c in cols}


@dataclass(eq=False)
class RunResult:
    """One engine run; the plot data are prepared on demand, per source, and kept.

    :meth:`series` gives the columns of the sources a view draws (computing only the
    missing ones); :meth:`estimate` runs another filter mode on the same data when a view
    asks (the Compare tab: milliseconds); :attr:`table` and :attr:`compare` are texts.
    """

    scenario: inscore.Scenario
    tuning: inscore.Tuning
    mode: str
    sim: Any
    est: Any
    ests: dict = field(default_factory=dict)
    data: dict = field(default_factory=dict)
    note: str = ""      # markup (app.views.messages): the discretization line
    status: str = ""    # plain text: the run's size and mode
    values: dict = field(default_factory=dict)
    serial: int = field(default_factory=lambda: next(_SERIALS))
    texts: dict = field(default_factory=dict, repr=False)
    lock: Any = field(default_factory=threading.RLock, repr=False)

    def estimate(self, mode: str):
        """The :class:`inscore.Estimate` of ``mode`` on this run's data (run once, then kept)."""
        with self.lock:
            if mode not in self.ests:
                self.ests[mode] = inscore.run_filter(self.sim, mode, self.tuning)
            return self.ests[mode]

    @property
    def smoothed(self):
        """The RTS smoother over this run's estimate (:func:`inscore.smooth`; run on first use,
        then kept: every tab and the summary table share it)."""
        with self.lock:
            sm = self.texts.get("smoothed")
            if sm is None:
                sm = self.texts["smoothed"] = inscore.smooth(self.est)
            return sm

    def var(self, i: int, est=None) -> np.ndarray:
        """(N,) the filter's variance of state ``i`` (:attr:`inscore.Estimate.variance`: ``P`` is
        not completed for it)."""
        return (self.est if est is None else est).variance[:, i]

    def series(self, keys) -> dict[str, dict]:
        """``{key: columns}`` of the sources ``keys`` (computed on first use, then kept)."""
        with self.lock:
            for k in keys:
                if k not in self.data:
                    self.data[k] = self._series(k)
            return {k: self.data[k] for k in keys}

    def _series(self, key: str) -> dict:
        sim, est = self.sim, self.est
        t = sim.t
        L, B = plots.line, plots.band
        if key in TRUTH_KEYS:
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
        if s not in _STATE:
            return _no_data(key)
        i = _STATE[s]
        if kind == "est":
            return L(t, est.x_hat[:, i], uniform=True)
        if kind == "band":
            return B(t, est.x_hat[:, i], self.var(i))
        if kind == "err":
            return L(t, est.x_hat[:, i] - getattr(sim, s), uniform=True)
        if kind == "eband":
            return B(t, None, self.var(i))
        if kind.startswith("sm"):  # the smoother overlay (app.figures.specs)
            return self._smooth_series(kind, i, s)
        raise KeyError(key)

    def _smooth_series(self, kind: str, i: int, s: str) -> dict:
        sm, t = self.smoothed, self.sim.t
        var = sm.variance[:, i]  # diag P_s without writing the whole P_s
        if kind == "smooth":
            return plots.line(t, sm.x_s[:, i], uniform=True)
        if kind == "smband":
            return plots.band(t, sm.x_s[:, i], var)
        if kind == "smerr":
            return plots.line(t, sm.x_s[:, i] - getattr(self.sim, s), uniform=True)
        if kind == "smeband":
            return plots.band(t, None, var)
        raise KeyError(f"{kind}_{s}")

    def _compare_series(self, key: str) -> dict:
        sim, t = self.sim, self.sim.t
        direct = self.estimate("direct")
        ff, fb = self.estimate("indirect-feedforward"), self.estimate("indirect-feedback")
        L, B = plots.line, plots.band
        if key == "cmp_err_direct":
            return L(t, direct.x_hat[:, 0] - sim.x, uniform=True)
        if key == "cmp_band_direct":
            return B(t, None, self.var(0, direct))
        if key == "cmp_err_ff":
            return L(t, ff.x_hat[:, 0] - sim.x, uniform=True)
        if key == "cmp_err_fb":
            return L(t, fb.x_hat[:, 0] - sim.x, uniform=True)
        if key == "cmp_band_indirect":
            return B(t, None, self.var(0, ff))
        i = _STATE[key[5:]]
        return L(t, direct.x_hat[:, i] - ff.x_hat[:, i], uniform=True)

    def _nees(self) -> tuple[np.ndarray, np.ndarray]:
        with self.lock:
            ne = self.texts.get("nees")
            if ne is None:
                sim, est = self.sim, self.est
                stride = max(1, -(-sim.t.shape[0] // NEES_SAMPLES))
                sub = slice(0, None, stride)
                xt = np.column_stack([getattr(sim, s)[sub] for s in inscore.STATE_NAMES])
                P = est.covariance.rows(sub)  # (not all of P: it is completed only when read)
                ne = self.texts["nees"] = (sim.t[sub], inscore.nees(xt, est.x_hat[sub], P), stride)
            return ne[0], ne[1]

    @property
    def table(self) -> str:
        """The RMSE/sigma table and the NEES/NIS line (computed on first use)."""
        with self.lock:
            if "table" not in self.texts:
                sim, est = self.sim, self.est
                _, ne = self._nees()
                stride = self.texts["nees"][2]
                err = [est.x_hat[:, i] - getattr(sim, s) for i, s in enumerate(inscore.STATE_NAMES)]
                rmse = np.array([math.sqrt(float(np.dot(e, e)) / e.size) for e in err])
                rms_sigma = np.sqrt([float(np.mean(self.var(i))) for i in range(5)])
                b5, b2 = inscore.chi2_bounds(5), inscore.chi2_bounds(2)
                smoothed = inscore.rmse(sim.x_true, self.smoothed.x_s)
                table = summary_table(rmse, rms_sigma, float(np.mean(ne)), inscore.fraction_inside(ne, b5),
                                      float(np.mean(est.nis)) if est.nis.size else math.nan,
                                      inscore.fraction_inside(est.nis, b2), b5, b2, smoothed)
                if stride > 1:
                    table += f"<p><i>NEES evaluated on every {stride}th sample ({ne.size:,} samples).</i></p>"
                self.texts["table"] = table
            return self.texts["table"]

    @property
    def compare(self) -> str:
        """The compare tab's text: the largest direct - indirect differences and why."""
        with self.lock:
            self._compare_stats()
            return self.texts["compare"]

    @property
    def max_diff(self) -> float:
        """Largest |direct - indirect| over all states, times and both indirect modes."""
        with self.lock:
            self._compare_stats()
            return self.texts["max_diff"]

    def _compare_stats(self) -> None:
        if "compare" in self.texts:
            return
        xh = self.estimate("direct").x_hat
        max_ff = float(np.max(np.abs(xh - self.estimate("indirect-feedforward").x_hat)))
        max_fb = float(np.max(np.abs(xh - self.estimate("indirect-feedback").x_hat)))
        self.texts["max_diff"] = max(max_ff, max_fb)
        self.texts["compare"] = (
            f"**Largest difference** over all states and times: direct vs indirect feedforward "
            f"**{max_ff:.1e}**, direct vs indirect feedback **{max_fb:.1e}** (state units).\n\n"
            + COMPARE_EXPLANATION)


def run_bytes(n_steps: int) -> int:
    """The memory budget's bytes for a run of ``n_steps`` IMU steps (:data:`RUN_BYTES_PER_STEP`)."""
    return RUN_BYTES_FIXED + RUN_BYTES_PER_STEP * int(n_steps)


def _mb(nbytes: int) -> str:
    return f"{nbytes / 1e9:.1f} GB" if nbytes >= 1e9 else f"{max(1, round(nbytes / 1e6)):,} MB"


def _reserve(sc: inscore.Scenario, shared: bool):
    """The budget's reservation of a run of ``sc`` (counted, never refused when ``shared``: its
    arrays are another run's); raises :class:`inscore.InscoreValueError` with one sentence when
    the run does not fit."""
    need = run_bytes(sc.n_steps)
    try:
        return MEMORY.reserve(need, f"run of {sc.n_steps} steps", check=not shared)
    except BudgetExceeded as exc:
        free = _mb(exc.free) if exc.free >= 1e6 else "0 MB"
        raise InscoreValueError(
            f"duration / h = {sc.duration:.10g} s / {sc.h:.10g} s = {sc.n_steps:,} steps needs "
            f"~{_mb(exc.needed)}; this server has ~{free} free for runs now: shorten duration or raise h.",
            "duration") from None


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
    steps = inscore.step_count(duration, h)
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
    kw["aid_interval"] = inscore.snap_aid_interval(h, float(values["aid_interval"]))
    kw["outages"] = outages
    sc = base.replace(**kw)  # diagnostics are Scenario.notes(): nothing to silence
    mistuned = values["tuning"] == "mistuned"
    tuning = inscore.Tuning(q_scale=values["q_scale"] if mistuned else 1.0,
                            r_scale=values["r_scale"] if mistuned else 1.0,
                            p0_scale=values["p0_scale"], Q=tb.Q, R=tb.R, P0=tb.P0, x0=tb.x0)
    return sc, tuning


def discretization_note(sc: inscore.Scenario) -> messages.Markup:
    """One line on the discretization (Euler's variance inflation ``1/(1 - h/2T)`` at this h/T),
    followed by the scenario's own notes (:meth:`inscore.Scenario.notes`), as markup of
    :mod:`app.views.messages` (the texts escaped, the app's bold kept)."""
    i1 = inscore.euler_variance_inflation(sc.h, sc.T1)
    i2 = inscore.euler_variance_inflation(sc.h, sc.T2)
    pct = lambda i: "unstable" if math.isinf(i) else f"+{100 * (i - 1):.1f}%"  # noqa: E731
    if sc.discretization == "euler":
        text = (f" forward Euler at h = {sc.h:g} s inflates the bias variances by "
                f"1/(1 - h/2T): b1 {pct(i1)} (h/T1 = {sc.h / sc.T1:.3g}), b2 {pct(i2)} "
                f"(h/T2 = {sc.h / sc.T2:.3g}); truth and filter share it, so the filter stays consistent.")
    else:
        text = (f" exact (the exact step of an IMU that samples: each reading "
                f"held over the step, biases exp(-h/T)): no variance inflation; "
                f"Euler at this h would inflate b1 by {pct(i1)} and b2 by {pct(i2)}.")
    line = messages.html(messages.strong("Discretization:"), text)
    notes = sc.notes()
    if notes:
        line = messages.html(line, " ", messages.strong(
            "Note: " + " ".join(n[:1].upper() + n[1:] for n in notes)))
    return line


def _fmt(v: float) -> str:
    return "nan" if not np.isfinite(v) else f"{v:.3g}"


def summary_table(rmse: np.ndarray, sigma: np.ndarray, nees_mean: float, nees_in: float,
                  nis_mean: float, nis_in: float, b5, b2, smoothed: np.ndarray | None = None) -> str:
    """HTML table of RMSE and RMS sigma per state plus the NEES/NIS consistency line; with
    ``smoothed`` (the RTS smoother's RMSE per state) a "smoothed RMSE" column."""
    sm = [None] * 5 if smoothed is None else list(smoothed)
    rows = "".join(
        f"<tr><td>{n}</td><td>{u}</td><td>{_fmt(r)}</td><td>{_fmt(s)}</td>"
        f"<td>{_fmt(r / s) if s > 0 else 'nan'}</td>" + ("" if q is None else f"<td>{_fmt(q)}</td>")
        + "</tr>"
        for n, u, r, s, q in zip(inscore.STATE_NAMES, inscore.STATE_UNITS, rmse, sigma, sm, strict=True))
    return (
        "<table class='inscore-summary'><thead><tr><th scope='col'>state</th><th scope='col'>unit</th>"
        "<th scope='col'>RMSE</th><th scope='col'>RMS sigma (filter)</th><th scope='col'>RMSE / sigma</th>"
        + ("" if smoothed is None else "<th scope='col'>smoothed RMSE (RTS)</th>") +
        f"</tr></thead><tbody>{rows}</tbody></table>"
        f"<p>NEES: mean {_fmt(nees_mean)} (5 if consistent), {100 * nees_in:.1f}% of samples inside "
        f"[{b5[0]:.2f}, {b5[1]:.2f}] (95% expected). NIS: mean {_fmt(nis_mean)} (2 if consistent), "
        f"{100 * nis_in:.1f}% inside [{b2[0]:.3f}, {b2[1]:.2f}].</p>")


def compute(values: dict[str, Any], base: inscore.Scenario | None = None,
            tuning_base: inscore.Tuning | None = None, previous: RunResult | None = None) -> RunResult:
    """Run the engine for dashboard ``values``; the plot data follow on demand (:meth:`RunResult.series`).

    ``previous``: the last run; its simulation is reused when only the filter changed (mode,
    tuning, P0), its filter runs too when nothing of theirs changed. Raises
    :class:`inscore.InscoreValueError` for an invalid combination, and for a run that does not
    fit the process's memory budget now (:func:`run_bytes`; one sentence with the steps, the
    memory the run needs and what is free), before it starts. The run's bytes stay reserved in
    the budget for as long as the returned :class:`RunResult` is alive.
    """
    sc, tuning = build(values, base, tuning_base)
    mode = values["mode"]
    seed = int(values["seed"])
    same_sim = previous is not None and previous.scenario == sc and previous.sim.seed == seed
    old = previous.ests if same_sim and previous.tuning == tuning else {}
    with _reserve(sc, shared=bool(old)) as reservation:  # refused here, before it starts, if it does not fit
        result = _compute(values, sc, tuning, mode, seed, previous, same_sim, old)
        reservation.hold(result)  # until the session lets the run go (replaced, or the session closed)
    return result


def _compute(values, sc, tuning, mode, seed, previous, same_sim, old) -> RunResult:
    sim = previous.sim if same_sim else inscore.simulate(sc, seed=seed)
    modes = list(inscore.MODES) if mode == "compare" else [mode]
    ests = {m: old[m] if m in old else inscore.run_filter(sim, m, tuning) for m in modes}
    # the same data and estimate (only a view setting changed, e.g. the smoother overlay): the
    # same series, texts and serial, so the sources already showing them are not sent again
    same = {"data": previous.data, "texts": previous.texts, "lock": previous.lock,
            "serial": previous.serial} if old and previous.est is ests[modes[0]] else {}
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
                     note=discretization_note(sc), status=status, values=dict(values), **same)
