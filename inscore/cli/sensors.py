"""The sensor commands of ``inscore``: ``sensors``, ``allan`` and ``fit-sensor``, and the
``--sensor NAME --aiding NAME`` flags of ``inscore run``.

:mod:`inscore.cli.command` wires them with :func:`register` (subcommands), and
:mod:`inscore.cli.run` with :func:`add_grade_arguments` plus :func:`grade_fields`; :func:`main`
runs them on their own. Bad input prints one sentence and exits with code 2, never a
traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from ..model.errors import InscoreValueError
from ..model.scenario import Scenario
from ..sensors.allan import allan_deviation, ieee_readings, read_white_noise
from ..sensors.fit import fit_recording, fit_text, readings_text
from ..sensors.grades import AIDING_GRADES, SENSOR_GRADES, aiding_grade, datasheet_figures, sensor_grade
from ..sensors.recording import AXES, read_recording

__all__ = ["FitProgress", "add_grade_arguments", "grade_fields", "main", "register"]


# --------------------------------------------------------------------------- run --sensor/--aiding
def add_grade_arguments(parser) -> None:
    """Add ``--sensor NAME`` and ``--aiding NAME`` to ``inscore run``'s parser (or a group)."""
    parser.add_argument("--sensor", choices=list(SENSOR_GRADES), default=None, metavar="NAME",
                        help="an IMU grade (inscore sensors lists them): sets q1..q4, T1, T2; "
                             "explicit --q1 .. --T2 flags override it")
    parser.add_argument("--aiding", choices=list(AIDING_GRADES), default=None, metavar="NAME",
                        help="an aiding grade: sets --aid-interval, --r1, --r2 (explicit flags "
                             "override it)")


def grade_fields(sensor: str | None = None, aiding: str | None = None,
                 h: float | None = None) -> dict[str, float]:
    """The Scenario fields of the named grades (``{}`` for none); merge the explicit flags on
    top: ``Scenario(**{**grade_fields(ns.sensor, ns.aiding, h), **explicit})``.

    ``h`` (s, default the Scenario's) rounds the aiding interval to a whole multiple of it.
    """
    out: dict[str, float] = {}
    if sensor is not None:
        out.update(sensor_grade(sensor).fields())
    if aiding is not None:
        out.update(aiding_grade(aiding).fields(h=Scenario.h if h is None else h))
    return out


# --------------------------------------------------------------------------- inscore sensors
def _cmd_sensors(ns: argparse.Namespace) -> int:
    print("IMU grades (--sensor NAME); white noise as ND = ADEV at 1 s, bias as a Gauss-Markov "
          "sigma with correlation time T")
    for g in SENSOR_GRADES.values():
        f = g.fields()
        print(f"\n{g.name}: {g.label}\n  {g.describe()}")
        print(f"  -> q1 {f['q1']:.4g}  q2 {f['q2']:.4g}  q3 {f['q3']:.4g}  q4 {f['q4']:.4g}  "
              f"T1 {f['T1']:g}  T2 {f['T2']:g}")
        print(f"  source: {g.source}")
        for a in g.assumptions:
            print(f"  assumed: {a}")
    print("\naiding grades (--aiding NAME); r = sigma^2 * aid_interval")
    for ag in AIDING_GRADES.values():
        f = ag.fields()
        print(f"\n{ag.name}: {ag.label}\n  -> aid_interval {f['aid_interval']:g} s  r1 {f['r1']:.4g}"
              f"  r2 {f['r2']:.4g}\n  source: {ag.source}")
    return 0


# --------------------------------------------------------------------------- inscore allan
def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not np.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a number > 0")
    return v


def _cmd_allan(ns: argparse.Namespace) -> int:
    base = Scenario(h=ns.h) if ns.h is not None else Scenario()
    sc = sensor_grade(ns.sensor).scenario(base) if ns.sensor else base
    if ns.out is not None and ns.out.suffix.lower() != ".csv":
        raise InscoreValueError(f"--out = {str(ns.out)!r} is not allowed: the file name must end "
                                f"in .csv.", "out")
    r = allan_deviation(sc, duration=ns.duration, seed=ns.seed)
    fig = datasheet_figures(sc.q1, sc.q2, sc.q3, sc.q4, sc.T1, sc.T2)
    print(f"inscore allan: {ns.sensor or 'lab'} IMU, still for {ns.duration:g} s at h = {sc.h:g} s, "
          f"seed {ns.seed}")
    for name, c, nd, unit, conv, ds in (
            ("accel", r.accel, np.sqrt(sc.q1), "m/s/√h", 60.0, fig.vrw),
            ("gyro", r.gyro, np.sqrt(sc.q3), "°/√h", 60.0 * 180 / np.pi, fig.arw)):
        read = read_white_noise(c.tau, c.adev)
        print(f"  {name}: -1/2 line at tau = 1 s {read:.4g} SI = {read * conv:.4g} {unit} "
              f"(datasheet {ds:.4g} {unit}; ratio {read / nd:.3f})")
        print("\n".join("  " + line for line in readings_text(ieee_readings(c), name)))
    if ns.out is not None:
        cols = {"tau": r.accel.tau, "accel_adev": r.accel.adev,
                "accel_closed_form": r.closed_form("accel"), "accel_edf": r.accel.edf,
                "gyro_adev": r.gyro.adev, "gyro_closed_form": r.closed_form("gyro"),
                "gyro_edf": r.gyro.edf}
        np.savetxt(ns.out, np.column_stack(list(cols.values())), delimiter=",",
                   header=",".join(cols), comments="", fmt="%.10g")
        print(f"wrote {ns.out}")
    return 0


# --------------------------------------------------------------------------- inscore fit-sensor
class FitProgress:
    """A :mod:`tqdm` bar on ``stream`` (default stderr) for ``fit-sensor``: reading and parsing
    the files take the first :attr:`READ_SHARE` of it, the Allan deviations and fits the rest.
    Call :meth:`reading` and :meth:`fitting` as the two progress callbacks. On a terminal it
    redraws in place; elsewhere (``--progress`` into a file or a log) it writes a line about
    every 10 %."""

    READ_SHARE = 0.8

    def __init__(self, stream=None):
        from tqdm import tqdm  # imported here: start-up time (inscore/__init__.py)

        from .sweep import LineStream  # the sweep's: each redraw a line of its own off a terminal

        stream = stream or sys.stderr
        tty = getattr(stream, "isatty", lambda: False)()
        self._bar = tqdm(total=100, desc="reading", file=stream if tty else LineStream(stream),
                         dynamic_ncols=tty,
                         ascii=not tty, mininterval=0.1 if tty else 0.0, miniters=1 if tty else 10,
                         bar_format="{desc}: {percentage:3.0f}%|{bar}| [{elapsed}<{remaining}]")

    def _to(self, fraction: float, what: str) -> None:
        n = round(100 * min(max(fraction, 0.0), 1.0))
        self._bar.set_description_str(what, refresh=False)
        if n > self._bar.n:
            self._bar.update(n - self._bar.n)

    def reading(self, fraction: float, what: str) -> None:
        """Progress of :func:`inscore.read_recording`."""
        self._to(self.READ_SHARE * fraction, what)

    def fitting(self, fraction: float, what: str) -> None:
        """Progress of :func:`inscore.fit_recording`."""
        self._to(self.READ_SHARE + (1 - self.READ_SHARE) * fraction, what)

    def close(self) -> None:
        """End the bar's line."""
        self._bar.close()


def _cmd_fit(ns: argparse.Namespace) -> int:
    show = ns.progress or getattr(sys.stderr, "isatty", lambda: False)()
    bar = FitProgress() if show else None
    try:
        rec = read_recording(ns.recording, axis=ns.axis, progress=bar.reading if bar else None)
        fits = fit_recording(rec, ns.tau_max, progress=bar.fitting if bar else None)
    finally:
        if bar is not None:
            bar.close()
    fields: dict[str, float] = {}
    names = ", ".join(str(p) for p in ns.recording)
    print(f"inscore fit-sensor: {names} (axis {ns.axis}); 95% intervals in brackets")
    for key in ("accel", "gyro"):
        if key in fits:
            s = rec[key]
            print(f"{s.source}: {len(s.t):,} samples, h = {s.h:.4g} s, {s.duration:g} s")
            print(fit_text(fits[key]))
            fields.update(fits[key].fields())
    if ns.out is not None:
        ns.out.write_text(json.dumps(fields, indent=2) + "\n")
        print(f"wrote {ns.out} (scenario fields: {', '.join(fields)})")
    else:
        print(json.dumps(fields))
    return 0


# --------------------------------------------------------------------------- wiring
def register(subparsers) -> None:
    """Add ``sensors``, ``allan`` and ``fit-sensor`` to ``inscore``'s subparsers (each sets
    ``func``, called with the parsed namespace, returning the exit code)."""
    s = subparsers.add_parser("sensors", help="list the IMU and aiding grades with their figures",
                              description="The IMU and aiding grades, in datasheet units, with "
                                          "their sources and their Scenario fields.")
    s.set_defaults(func=_cmd_sensors)
    a = subparsers.add_parser("allan", help="Allan deviation of a still IMU of a grade",
                              description="Overlapping Allan deviation (NIST SP 1065) of the "
                                          "simulated accelerometer and gyro errors of a still IMU.")
    a.add_argument("--sensor", choices=list(SENSOR_GRADES), default=None, metavar="NAME",
                   help="IMU grade (default the lab's); see inscore sensors")
    a.add_argument("--duration", type=_positive, default=3600.0, metavar="S",
                   help="length of the still recording, s (default 3600)")
    a.add_argument("--h", type=_positive, default=None, metavar="S",
                   help=f"IMU sample interval, s (default {Scenario.h})")
    a.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    a.add_argument("--out", type=Path, default=None, metavar="FILE.csv",
                   help="write tau, ADEV, closed form and edf per sensor")
    a.set_defaults(func=_cmd_allan)
    f = subparsers.add_parser("fit-sensor", help="fit q_white, q_bias, T to a still recording",
                              description="Read a static IMU recording (phyphox's or Sensor "
                                          "Logger's CSV or zip export, or t,a,omega), compute its "
                                          "Allan deviation, read its IEEE figures and fit white "
                                          "noise plus a Gauss-Markov bias; print the figures, the "
                                          "fit with 95% intervals and the Scenario fields as JSON.")
    f.add_argument("recording", nargs="+", type=Path,
                   help="CSV or zip file(s): an export's zip, one CSV with both sensors, or "
                        "Accelerometer.csv and Gyroscope.csv")
    f.add_argument("--axis", choices=AXES, default="x", help="axis to read (default x)")
    f.add_argument("--tau-max", type=_positive, default=None, metavar="S",
                   help="longest averaging time, s (default a tenth of the recording)")
    f.add_argument("--out", type=Path, default=None, metavar="FILE.json",
                   help="write the Scenario fields (q1, q2, T1, q3, q4, T2) as JSON")
    f.add_argument("--progress", action="store_true",
                   help="show the progress bar on stderr even when it is not a terminal (on a "
                        "terminal it is always shown)")
    f.set_defaults(func=_cmd_fit)


def main(argv: list[str] | None = None) -> int:
    """Run one of the sensor commands (``sensors``, ``allan``, ``fit-sensor``); the exit code."""
    p = argparse.ArgumentParser(prog="inscore")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    register(sub)
    ns = p.parse_args(sys.argv[1:] if argv is None else list(argv))
    try:
        return ns.func(ns)
    except (InscoreValueError, OSError) as exc:
        print(f"inscore {ns.command}: error: {exc}", file=sys.stderr)
        return 2

