"""The ``inscore`` command: its parser, its dispatcher and the commands other packages add.

``inscore run`` is :mod:`inscore.cli.run`, ``sensors``, ``allan`` and ``fit-sensor`` are
:mod:`inscore.cli.sensors`, ``lab`` is :mod:`inscore.cli.lab`, ``sweep`` is
:mod:`inscore.cli.sweep`, and ``dashboard`` comes from the ``inscore.commands`` entry point
(:func:`plugin_command`), so the engine never imports the dashboard. A bad value prints the
engine's message and exits with code 2, without a traceback; the warnings a run raises are
printed once each, after it.
"""

from __future__ import annotations

import argparse
import sys
import warnings

from ..model.errors import InscoreValueError, InscoreWarning
from . import lab, run, sensors
from .sweep import main as sweep_main

__all__ = ["COMMANDS_GROUP", "build_parser", "main", "plugin_command", "warning_lines"]

#: Entry-point group of commands other packages add to ``inscore`` (the dashboard is one:
#: ``[project.entry-points."inscore.commands"] dashboard = "app.dashboard:main"``).
COMMANDS_GROUP = "inscore.commands"


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser of the ``inscore`` command."""
    p = argparse.ArgumentParser(
        prog="inscore", description="INS + Kalman filter engine of the TTK5 lab 2.")
    p.add_argument("--version", action="version", version=f"inscore {_version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    run.add_parser(sub)
    sensors.register(sub)
    lab.add_parser(sub)
    d = sub.add_parser("dashboard", help="serve the live dashboard (see the README)",
                       add_help=False)
    d.set_defaults(func=_cmd_dashboard)
    s = sub.add_parser("sweep", help="Monte Carlo sweeps over a parameter grid", add_help=False)
    s.set_defaults(func=_cmd_sweep)
    return p


def _version() -> str:
    """The installed package's version (its metadata, made from ``inscore.__version__``)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("inscore")
    except PackageNotFoundError:  # run from a checkout that was never installed
        return "(not installed)"


def plugin_command(name: str):
    """The ``main(argv) -> int`` that another package registers as ``inscore NAME``, or ``None``.

    Looked up in the :data:`COMMANDS_GROUP` entry points only when the command is run, so
    the engine never imports the dashboard (or anything else) to start.
    """
    from importlib.metadata import entry_points

    for ep in entry_points(group=COMMANDS_GROUP, name=name):
        return ep.load()
    return None


def _cmd_dashboard(ns: argparse.Namespace, rest: list[str]) -> int:
    serve_main = plugin_command("dashboard")
    if serve_main is None:
        raise InscoreValueError("the dashboard is not installed: install inscore with its app "
                                "(pip install -e . from the repository).", "command")
    return serve_main(rest)


def _cmd_sweep(ns: argparse.Namespace, rest: list[str]) -> int:
    return sweep_main(rest)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``inscore`` console script; returns the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    if argv and argv[0] in ("dashboard", "sweep"):
        ns = argparse.Namespace(command=argv[0])
        func = _cmd_dashboard if argv[0] == "dashboard" else _cmd_sweep
        try:
            return func(ns, argv[1:])
        except InscoreValueError as exc:
            print(f"inscore {argv[0]}: error: {exc}", file=sys.stderr)
            return 2
    ns = parser.parse_args(argv)
    # Record the warnings the run raises (the filters in force still apply: -W error still
    # raises, -W ignore still hides) and print each distinct one once, after the run.
    with warnings.catch_warnings(record=True) as caught:
        try:
            code = ns.func(ns)
        except (InscoreValueError, OSError) as exc:
            print(f"inscore {ns.command}: error: {exc}", file=sys.stderr)
            code = 2
    for line in warning_lines(caught, f"inscore {ns.command}"):
        print(line, file=sys.stderr)
    return code


def warning_lines(caught, prog: str = "inscore") -> list[str]:
    """One line per distinct warning in ``caught`` (``warnings.WarningMessage`` records).

    An :class:`~inscore.InscoreWarning` reads ``"PROG: warning: MESSAGE"``, like the
    scenario's notes; any other warning (a numpy ``RuntimeWarning``, a deprecation)
    also names its category and where it was raised. Repeats are printed once.
    """
    seen: dict[tuple, str] = {}
    for w in caught:
        cat = w.category
        text = str(w.message)
        key = (cat, text) if issubclass(cat, InscoreWarning) else (cat, text, w.filename, w.lineno)
        if key in seen:
            continue
        if issubclass(cat, InscoreWarning):
            seen[key] = f"{prog}: warning: {text}"
        else:
            seen[key] = f"{prog}: warning: {cat.__name__}: {text} ({w.filename}:{w.lineno})"
    return list(seen.values())
