"""The ``inscore`` command line: ``inscore run`` (batch runs and export), the sensor commands
(``sensors``, ``allan``, ``fit-sensor``), ``inscore lab`` (check a lab file), ``inscore sweep``,
and ``inscore dashboard`` through the ``inscore.commands`` entry point.

It owns the flags, their parsing and what the commands print and write; it must not hold
engine logic (every number comes from :mod:`inscore`'s packages below it, which never import
it) and never imports the dashboard to start. ``inscore = "inscore.cli:main"`` is the
console script; ``python -m inscore`` and ``python -m inscore.cli`` run the same.
"""

from .command import COMMANDS_GROUP, build_parser, main, plugin_command, warning_lines
from .run import RUN_FLAGS, scenario_from_args

__all__ = [
    "COMMANDS_GROUP",
    "RUN_FLAGS",
    "build_parser",
    "main",
    "plugin_command",
    "scenario_from_args",
    "warning_lines",
]
