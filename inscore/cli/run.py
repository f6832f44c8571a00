"""``inscore run``: simulate and filter one scenario (or a Monte Carlo over runs), print a
summary, export the run.

Every flag is named after the :class:`~inscore.Scenario` or :class:`~inscore.Tuning` field it
sets, and generated with its help, unit, default and choices from the parameter table
:data:`inscore.fields.FIELDS` (:data:`RUN_FLAGS`). A bad value prints the engine's validation
message and exits with code 2, without a traceback (:func:`inscore.cli.main`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from ..evaluate.consistency import monte_carlo_series
from ..evaluate.metrics import summarize
from ..evaluate.montecarlo import run_monte_carlo
from ..fields import FIELDS, GROUPS, Field
from ..io import save_csv, save_npz
from ..kalman.modes import run_filter
from ..kalman.smoother import smooth
from ..model.errors import InscoreValueError
from ..model.scenario import Scenario
from ..model.tuning import Tuning
from ..model.values import STATE_NAMES, STATE_UNITS
from ..simulate import simulate
from . import sensors

__all__ = ["RUN_FLAGS", "add_parser", "scenario_from_args"]

#: The ``inscore run`` flags generated from the parameter table: flag -> its :class:`Field`
#: (every field of ``inscore.fields.FIELDS`` with a flag: the scenario and tuning fields,
#: ``--mode``, ``--seed`` and the switch ``--smooth``). The flag names are a contract; the table
#: keeps them.
RUN_FLAGS: dict[str, Field] = {f.flag: f for f in FIELDS.values() if f.flag is not None}

#: argparse group titles of the table's groups, in the order the lab teaches them.
_GROUP_TITLES = {"imu": "IMU (Task 3) and its sample interval", "filter": "filter (Task 4-5)",
                 "run": "run", "aiding": "aiding", "profile": "motion profile (Task 1)"}


def _flag_help(f: Field) -> str:
    """The table's one-sentence help with the unit and default, e.g. ``"... (s; default 0.01)"``."""
    if f.kind == "bool":
        default = "on" if f.default else "off"
    else:
        default = f"{f.default:g}" if isinstance(f.default, float) else str(f.default)
    unit = f"{f.unit}; " if f.unit else ""
    return f"{f.help} ({unit}default {default})".replace("%", "%%")


def _dest(f: Field) -> str:
    """The argparse destination of field ``f``'s flag (every field of ``RUN_FLAGS`` has one)."""
    assert f.flag is not None
    return f.flag.replace("-", "_")


def _add_field_flag(group, f: Field) -> None:
    """One flag of the table: its type, choices and default (``None`` = the engine's default)."""
    kw: dict = {"help": _flag_help(f), "dest": _dest(f)}
    if f.kind == "float":
        kw.update(type=float, default=None, metavar="X")
    elif f.kind == "int":
        kw.update(type=int, default=f.default, metavar="N")
    elif f.kind == "bool":  # a switch: --smooth
        kw.update(action="store_true", default=f.default)
    else:
        kw.update(choices=list(f.choices), default=f.default if f.target == "run" else None)
    group.add_argument(f"--{f.flag}", **kw)


def _outage(text: str) -> tuple[float, float]:
    try:
        a, b = text.split(":")
        return float(a), float(b)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--outage {text!r}: give START:END in seconds, e.g. 40:60") from None


def add_parser(subparsers) -> None:
    """Add ``run`` to ``inscore``'s subparsers: the table's flags in their groups, ``--outage``,
    the grade flags (:func:`inscore.cli.sensors.add_grade_arguments`) and the run's options;
    the parsed namespace's ``func`` runs it and returns the exit code."""
    r = subparsers.add_parser("run", help="simulate and filter one scenario; print a summary; export",
                              description="Simulate the lab's INS and run a Kalman filter on it. "
                                          "Prints RMSE and mean sigma per state and the NEES/NIS "
                                          "consistency; --out writes the run.")
    groups = {g: r.add_argument_group(_GROUP_TITLES[g]) for g in GROUPS}
    for f in RUN_FLAGS.values():
        _add_field_flag(groups[f.group], f)
    groups["aiding"].add_argument(
        "--outage", type=_outage, action="append", default=[], metavar="START:END",
        help="an aiding outage from START to END, s; repeatable")
    sensors.add_grade_arguments(groups["imu"])
    o = groups["run"]
    o.add_argument("--scenario", type=Path, default=None, metavar="FILE.json",
                   help="start from the scenario fields in FILE.json (e.g. written by inscore "
                        "fit-sensor --out); --sensor/--aiding and explicit flags override them")
    o.add_argument("--runs", type=int, default=1, metavar="N",
                   help="N > 1: Monte Carlo over N runs, averaged NEES/NIS (default 1); --out "
                        "FILE.csv then writes the per-sample series with the N-run NEES band, "
                        "and FILE_nis.csv the per-epoch NIS with its band")
    o.add_argument("--settle", type=float, default=1.0, metavar="S",
                   help="skip the first S seconds in the consistency figures (default 1)")
    o.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="write the run to FILE.npz (everything to recompute it) or FILE.csv")
    r.set_defaults(func=_cmd_run)


def scenario_from_args(ns: argparse.Namespace) -> tuple[Scenario, Tuning]:
    """The :class:`Scenario` and :class:`Tuning` the parsed flags describe."""
    kw = {f.name: getattr(ns, _dest(f)) for f in RUN_FLAGS.values()
          if f.target == "scenario"}
    kw = {k: v for k, v in kw.items() if v is not None}
    base = _scenario_file(ns.scenario) if getattr(ns, "scenario", None) is not None else {}
    h = kw.get("h", base.get("h"))
    grades = sensors.grade_fields(getattr(ns, "sensor", None), getattr(ns, "aiding", None), h)
    kw = {**base, **grades, **kw}  # explicit flags win over the grades, grades over the file
    if ns.outage or "outages" not in kw:
        kw["outages"] = tuple(ns.outage)
    sc = Scenario.from_dict(kw)
    tkw = {f.name: getattr(ns, _dest(f)) for f in RUN_FLAGS.values()
           if f.target == "tuning"}
    tu = Tuning(**{k: v for k, v in tkw.items() if v is not None})
    return sc, tu


def _scenario_file(path: Path) -> dict:
    """The scenario fields of a JSON file (an object of Scenario fields, or ``{"scenario": {...}}``)."""
    try:
        d = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InscoreValueError(f"--scenario {str(path)!r} could not be read as JSON ({exc}).",
                                "scenario") from None
    if isinstance(d, dict) and isinstance(d.get("scenario"), dict):
        d = d["scenario"]
    if not isinstance(d, dict):
        raise InscoreValueError(f"--scenario {str(path)!r} must hold a JSON object of scenario "
                                f"fields (such as q1, T1, h).", "scenario")
    return d


def _write_columns(path: Path, cols: dict) -> None:
    np.savetxt(path, np.column_stack(list(cols.values())), delimiter=",", header=",".join(cols),
               comments="", fmt="%.17g")


def _table(rmse, sigma) -> str:
    lines = [f"{'state':<7}{'unit':<8}{'RMSE':>12}{'mean sigma':>13}"]
    for n, u, a, b in zip(STATE_NAMES, STATE_UNITS, rmse, sigma, strict=True):
        lines.append(f"{n:<7}{u:<8}{a:>12.4g}{b:>13.4g}")
    return "\n".join(lines)


def _cmd_run(ns: argparse.Namespace) -> int:
    sc, tu = scenario_from_args(ns)
    for note in sc.notes():
        print(f"inscore run: warning: {note}", file=sys.stderr)
    if ns.runs < 1:
        raise InscoreValueError(f"--runs = {ns.runs} is not allowed: it must be >= 1.", "runs")
    if ns.out is not None and ns.out.suffix.lower() not in (".npz", ".csv"):
        raise InscoreValueError(f"--out = {str(ns.out)!r} is not allowed: the file name must end "
                                f"in .npz or .csv.", "out")
    head = (f"inscore run: {sc.profile} profile, {sc.duration:g} s at h = {sc.h:g} s "
            f"({sc.n_steps:,} steps), aiding every {sc.aid_interval:g} s, {sc.discretization}, "
            f"{ns.mode}, {'matched' if tu.is_matched else 'mistuned'} filter")
    if ns.runs > 1:
        mc = run_monte_carlo(sc, runs=ns.runs, seed=ns.seed, mode=ns.mode, tuning=tu)
        print(head + f", {ns.runs} Monte Carlo runs")
        print(_table(mc.rmse, mc.sigma))
        print(f"averaged NEES inside its 95% band {mc.nees_bounds[0]:.3g}..{mc.nees_bounds[1]:.3g}: "
              f"{100 * mc.nees_inside(ns.settle):.1f}% of samples after {ns.settle:g} s")
        print(f"averaged NIS  inside its 95% band {mc.nis_bounds[0]:.3g}..{mc.nis_bounds[1]:.3g}: "
              f"{100 * mc.nis_inside(ns.settle):.1f}% of epochs after {ns.settle:g} s")
        if ns.out is not None:
            per_sample, per_epoch = monte_carlo_series(mc)
            cols = {"t": mc.t, "nees": mc.nees}  # the columns of earlier versions first
            cols.update({f"rmse_{n}": mc.rmse_t[:, i] for i, n in enumerate(STATE_NAMES)})
            cols.update({f"sigma_{n}": mc.sigma_t[:, i] for i, n in enumerate(STATE_NAMES)})
            cols.update(per_sample)
            if ns.out.suffix.lower() == ".npz":
                np.savez_compressed(ns.out, **cols, nis=mc.nis, t_aid=mc.t_aid,  # type: ignore[arg-type]
                                    nis_lo=per_epoch["nis_lo"], nis_hi=per_epoch["nis_hi"])
                print(f"wrote {ns.out}")
            else:
                nis_path = ns.out.with_name(ns.out.stem + "_nis.csv")
                _write_columns(ns.out, cols)
                _write_columns(nis_path, per_epoch)
                print(f"wrote {ns.out} and {nis_path}")
        return 0
    sim = simulate(sc, seed=ns.seed)
    est = run_filter(sim, mode=ns.mode, tuning=tu)
    s = summarize(est, sim, settle=ns.settle)
    print(head + f", seed {ns.seed}")
    print(_table(s.rmse, s.sigma))
    print(f"NEES inside its 95% chi-square(5) band: {100 * s.nees_inside:.1f}% of samples after "
          f"{ns.settle:g} s (mean {s.nees_mean:.3g}; 5 when consistent)")
    print(f"NIS  inside its 95% chi-square(2) band: {100 * s.nis_inside:.1f}% of epochs after "
          f"{ns.settle:g} s (mean {s.nis_mean:.3g}; 2 when consistent)")
    sm = smooth(est) if ns.smooth else None
    if sm is not None:
        s_rmse = np.sqrt(np.mean((sm.x_s - sim.x_true) ** 2, axis=0))
        print("smoothed RMSE: " + "  ".join(f"{n} {v:.4g}" for n, v in zip(STATE_NAMES, s_rmse,
                                                                          strict=True)))
    if ns.out is not None:
        (save_npz if ns.out.suffix.lower() == ".npz" else save_csv)(ns.out, sim, est, sm)
        print(f"wrote {ns.out}")
    return 0
