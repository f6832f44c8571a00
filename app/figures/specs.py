"""What each figure of the dashboard draws and says: the palette, the styles, the spec table.

No Bokeh here (:mod:`app.figures.plots` builds the figures from these specs). Colours come from
:data:`OKABE_ITO` only, by name; the role of a series is told by its line style as well as its
colour, so the figures read the same to a colour-blind viewer and in greyscale:

========================  ==================================  =====================
series                    style                               contrast on white
========================  ==================================  =====================
truth                     solid black line                    21:1
measurement               dotted vermillion line, or dots     3.9:1
estimate (the filter)     dashed blue line                    5.2:1
free INS                  dash-dot reddish purple line        3.1:1
NEES, NIS, feedforward    bluish green                        3.4:1
filter's +-2 sigma        sky blue band (a fill)              -
smoothed (RTS smoother)   long-dashed vermillion line         3.9:1
smoother's +-2 sigma      vermillion band (a lighter fill)    -
========================  ==================================  =====================

The smoother's series are an overlay (:attr:`Spec.overlay`): drawn only while the dashboard's
``smooth`` switch is on, and made only the first time it is (:meth:`app.figures.plots.Figures.show_overlay`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["GUIDE", "OKABE_ITO", "OUTAGE", "SMOOTHED", "SMOOTH_COLOR", "TEXT", "Glyph", "Spec", "specs"]

#: The Okabe-Ito colour-blind-safe palette (Okabe & Ito, "Color Universal Design", 2008):
#: the only colours the figures use, by name.
OKABE_ITO = {
    "black": "#000000",
    "orange": "#E69F00",
    "sky blue": "#56B4E9",
    "bluish green": "#009E73",
    "yellow": "#F0E442",
    "blue": "#0072B2",
    "vermillion": "#D55E00",
    "reddish purple": "#CC79A7",
}
#: Every text drawn in a figure (titles, axis labels, ticks, legends): 15.9:1 on white.
TEXT = "#222222"
#: Reference lines (the chi-square bounds): 7.5:1 on white.
GUIDE = "#555555"
#: The outage shading (a light grey fill behind the data).
OUTAGE = "#999999"

#: (colour name, line dash) of each role.
TRUTH = ("black", "solid")
MEASURED = ("vermillion", "dotted")
ESTIMATE = ("blue", "dashed")
FREE_INS = ("reddish purple", "dashdot")
STATISTIC = ("bluish green", "solid")
FEEDFORWARD = ("bluish green", "dashed")
#: The RTS smoother, in every tab that draws it (a long dash: Bokeh's "10 4" pattern).
SMOOTHED = ("vermillion", "10 4")
#: The smoother's colour as a hex string (for the tabs that draw with ``bokeh.plotting``).
SMOOTH_COLOR = OKABE_ITO[SMOOTHED[0]]
#: The five states of the difference plot: five colours and five dashes.
STATE_STYLES = (("blue", "solid"), ("vermillion", "dashed"), ("bluish green", "dotted"),
                ("reddish purple", "dashdot"), ("black", "dotdash"))
_DASH_WORDS = {"solid": "solid", "dashed": "dashed", "dotted": "dotted", "dashdot": "dash-dot",
               "dotdash": "dot-dash",
               SMOOTHED[1]: "long-dashed"}


@dataclass
class Glyph:
    """One drawn series: ``kind`` is "line", "scatter" or "band"; ``color`` a name of
    :data:`OKABE_ITO`; ``dash`` a Bokeh line dash (lines only)."""

    kind: str
    source: str
    label: str
    color: str
    dash: str = "solid"
    alpha: float = 1.0
    width: float = 1.5

    def describe(self) -> str:
        """How the series looks and what it is, e.g. ``"dashed blue line: estimate"``."""
        if self.kind == "band":
            return f"shaded {self.color} band: {self.label}"
        if self.kind == "scatter":
            return f"{self.color} dots: {self.label}"
        return f"{_DASH_WORDS[self.dash]} {self.color} line: {self.label}"


@dataclass
class Spec:
    """A figure: its key, title, y-axis label, unit and glyphs."""

    key: str
    title: str
    ylabel: str
    unit: str
    glyphs: list[Glyph]
    y_log: bool = False
    spans: tuple[float, ...] = ()
    height: int = 210
    #: Glyphs drawn only when the smoother overlay is switched on (empty: no overlay).
    overlay: list[Glyph] = field(default_factory=list)

    @property
    def unit_suffix(self) -> str:
        """``" m"`` (a space and the unit), or "" where the values carry no single unit."""
        return f" {self.unit}" if self.unit and self.unit != "state units" else ""

    def drawn(self, overlay: bool = False) -> list[Glyph]:
        """The glyphs drawn: the figure's own, and with ``overlay`` the overlay's after them."""
        return self.glyphs + self.overlay if overlay else self.glyphs

    def describe(self, overlay: bool = False) -> str:
        """The data-independent part of the figure's text alternative (``overlay``: the
        smoother's series are drawn too)."""
        scale = " (logarithmic axis)" if self.y_log else ""
        series = "; ".join(g.describe() for g in self.drawn(overlay))
        text = f"{self.title}. {self.ylabel}{scale} against time t (s). {series[0].upper()}{series[1:]}."
        if self.spans:
            text += (f" Dashed grey lines at {' and '.join(f'{v:.3g}' for v in self.spans)}: "
                     "the 95% chi-square band.")
        return text


def _line(source: str, label: str, style: tuple[str, str], alpha: float = 1.0, width: float = 1.5) -> Glyph:
    return Glyph("line", source, label, style[0], style[1], alpha, width)


def _band(source: str, label: str, alpha: float = 0.3, color: str = "sky blue") -> Glyph:
    return Glyph("band", source, label, color, alpha=alpha)


def _smoothed(band: str, line: str, label: str) -> list[Glyph]:
    """The smoother overlay of a figure: its +-2 sigma band and its line."""
    return [_band(band, "smoothed +-2 sigma", 0.22, SMOOTHED[0]), _line(line, label, SMOOTHED, 1.0, 2.0)]


def _with_overlays(all_specs: list[Spec]) -> list[Spec]:
    """The smoother overlay on the estimate (``est_*``), error (``err_*``) and INS (``ins_*``)
    figures: source keys ``smooth_<state>``/``smband_<state>`` (the smoothed estimate and band),
    ``smerr_<state>``/``smeband_<state>`` (the smoothed error and its band around zero)."""
    for sp in all_specs:
        kind, _, s = sp.key.partition("_")
        if kind == "est":
            sp.overlay = _smoothed(f"smband_{s}", f"smooth_{s}", "smoothed (RTS)")
        elif kind in ("err", "ins"):
            sp.overlay = _smoothed(f"smeband_{s}", f"smerr_{s}", "smoothed - true")
    return all_specs


def _est_glyphs(state: str) -> list[Glyph]:
    return [_band(f"band_{state}", "estimate +-2 sigma"), _line(state, "true", TRUTH, 0.9, 1.2),
            _line(f"est_{state}", "estimate", ESTIMATE, 1.0, 1.6)]


def _err_glyphs(state: str) -> list[Glyph]:
    return [_band(f"eband_{state}", "+-2 sigma (filter)"), _line(f"err_{state}", "estimate - true", ESTIMATE)]


def _ins_glyphs(state: str) -> list[Glyph]:
    return [_band(f"eband_{state}", "filter +-2 sigma"),
            _line(f"ins_{state}", "free INS (no aiding)", FREE_INS),
            _line(f"err_{state}", "filter", ESTIMATE, 1.0, 1.2)]


def _truth(key: str, title: str, ylabel: str, unit: str, source: str) -> Spec:
    return Spec(key, title, ylabel, unit, [_line(source, source, TRUTH)])


def specs(nees_bounds: tuple[float, float], nis_bounds: tuple[float, float]) -> list[Spec]:
    """All figures of the dashboard, in the order the layout uses them."""
    S, G, T = Spec, Glyph, _truth
    states, units = ("x", "v", "b1", "theta", "b2"), ("m", "m/s", "m/s^2", "rad", "rad/s")
    return _with_overlays([
        # --- truth and sensors (lab figures 1-5) -------------------------------
        T("fig1_a", "Fig. 1: true acceleration a", "a (m/s^2)", "m/s^2", "a"),
        T("fig1_omega", "Fig. 1: true angular rate omega", "omega (rad/s)", "rad/s", "omega"),
        T("fig2_x", "Fig. 2: true position x", "x (m)", "m", "x"),
        T("fig2_v", "Fig. 2: true velocity v", "v (m/s)", "m/s", "v"),
        T("fig2_theta", "Fig. 2: true angle theta", "theta (rad)", "rad", "theta"),
        T("fig3_b1", "Fig. 3: accelerometer bias b1 (Gauss-Markov)", "b1 (m/s^2)", "m/s^2", "b1"),
        T("fig3_b2", "Fig. 3: gyro bias b2 (Gauss-Markov)", "b2 (rad/s)", "rad/s", "b2"),
        S("fig4_a", "Fig. 4: measured vs true acceleration", "a (m/s^2)", "m/s^2",
          [_line("a_m", "IMU a_m", MEASURED, 0.8, 1.0), _line("a", "true a", TRUTH, 1.0, 1.6)]),
        S("fig4_x", "Fig. 4: position aiding vs true position", "x (m)", "m",
          [G("scatter", "y_x", "aiding y1", MEASURED[0], alpha=0.7), _line("x", "true x", TRUTH, 1.0, 1.4)]),
        S("fig5_omega", "Fig. 5: measured vs true angular rate", "omega (rad/s)", "rad/s",
          [_line("omega_m", "gyro omega_m", MEASURED, 0.8, 1.0),
           _line("omega", "true omega", TRUTH, 1.0, 1.6)]),
        S("fig5_theta", "Fig. 5: angle aiding vs true angle", "theta (rad)", "rad",
          [G("scatter", "y_theta", "aiding y2", MEASURED[0], alpha=0.7),
           _line("theta", "true theta", TRUTH, 1.0, 1.4)]),
        # --- estimates (lab figures 6-9) ----------------------------------------
        S("est_x", "Fig. 6/8: estimated vs true position x", "x (m)", "m", _est_glyphs("x")),
        S("est_v", "Fig. 6/8: estimated vs true velocity v", "v (m/s)", "m/s", _est_glyphs("v")),
        S("est_theta", "Fig. 6/8: estimated vs true angle theta", "theta (rad)", "rad", _est_glyphs("theta")),
        S("est_b1", "Fig. 7/9: estimated vs true accelerometer bias b1", "b1 (m/s^2)", "m/s^2",
          _est_glyphs("b1")),
        S("est_b2", "Fig. 7/9: estimated vs true gyro bias b2", "b2 (rad/s)", "rad/s", _est_glyphs("b2")),
        # --- errors and consistency ------------------------------------------------
        S("err_x", "Position error", "x error (m)", "m", _err_glyphs("x")),
        S("err_v", "Velocity error", "v error (m/s)", "m/s", _err_glyphs("v")),
        S("err_theta", "Angle error", "theta error (rad)", "rad", _err_glyphs("theta")),
        S("err_b1", "Accelerometer bias error", "b1 error (m/s^2)", "m/s^2", _err_glyphs("b1")),
        S("err_b2", "Gyro bias error", "b2 error (rad/s)", "rad/s", _err_glyphs("b2")),
        S("nees", "NEES (5 states) with its 95% chi-square band", "NEES (-)", "",
          [_line("nees", "NEES", STATISTIC, 0.9, 1.0)], y_log=True, spans=nees_bounds),
        S("nis", "NIS (2 measurements) with its 95% chi-square band", "NIS (-)", "",
          [G("scatter", "nis", "NIS", STATISTIC[0], alpha=0.7)], y_log=True, spans=nis_bounds),
        # --- free INS drift ---------------------------------------------------------
        S("ins_x", "Free INS vs Kalman filter: position error", "x error (m)", "m", _ins_glyphs("x")),
        S("ins_theta", "Free INS vs Kalman filter: angle error", "theta error (rad)", "rad",
          _ins_glyphs("theta")),
        # --- compare --------------------------------------------------------------------
        S("cmp_direct", "Direct filter: position error", "x error (m)", "m",
          [_band("cmp_band_direct", "+-2 sigma"), _line("cmp_err_direct", "estimate - true", ESTIMATE)]),
        S("cmp_indirect", "Indirect filters: position error", "x error (m)", "m",
          [_band("cmp_band_indirect", "+-2 sigma"),
           _line("cmp_err_ff", "feedforward - true", FEEDFORWARD),
           _line("cmp_err_fb", "feedback - true", FREE_INS[:1] + ("dotted",), 0.9, 1.2)]),
        S("cmp_diff", "Difference direct - indirect (feedforward), every state", "difference (state units)",
          "state units", [_line(f"diff_{s}", f"{s} ({u})", st, 1.0, 1.2)
                          for s, u, st in zip(states, units, STATE_STYLES, strict=True)]),
    ])
