"""The guided lab: the lab file, the run quantities its answers are written in, checking a
student's answer against the engine's value for the student's own run, and the "reproduce in
Python" snippet.

* :mod:`~inscore.lab.format` -- the lab file (Markdown steps with a TOML front matter each) and
  its parser (:func:`parse_lab`, :func:`read_lab`, :func:`default_lab`: the shipped
  ``labs/ttk5-lab2.md``), which refuses a bad file with one sentence naming the line and the field;
* :mod:`~inscore.lab.quantities` -- the documented quantities of a run (:data:`QUANTITIES`) and
  the safe evaluator of answer expressions over them (:func:`evaluate`: an AST walk over a
  whitelist, never ``eval``);
* :mod:`~inscore.lab.check` -- :func:`check`, one answer against the run, as a :class:`Verdict`;
* :mod:`~inscore.lab.reproduce` -- :func:`reproduce_snippet`;
* :mod:`~inscore.lab.runs` -- a step's run without the dashboard (:func:`step_values`,
  :func:`scenario_of`, :func:`run_values`), for the tests and the parser's check of a scenario.

Above :mod:`inscore.evaluate`, :mod:`inscore.sensors` and :mod:`inscore.fields`, which it uses;
below :mod:`inscore.sweep` and :mod:`inscore.cli`. It never imports panel, bokeh or the
dashboard: the Lab tab (``app/views/lab.py``) shows what this package reads and checks.
"""

from .check import Verdict, check, format_value, read_number
from .format import KINDS, Lab, LabFileError, Option, Question, Step, default_lab, parse_lab, read_lab
from .quantities import (
    FUNCTIONS,
    QUANTITIES,
    SERIES,
    ExpressionError,
    Param,
    Quantity,
    evaluate,
    names_in,
    parse_expression,
    quantity_table,
)
from .reproduce import reproduce_snippet
from .runs import LAB_MODES, LabRun, run_values, scenario_of, step_values

__all__ = [
    "FUNCTIONS",
    "KINDS",
    "LAB_MODES",
    "QUANTITIES",
    "SERIES",
    "ExpressionError",
    "Lab",
    "LabFileError",
    "LabRun",
    "Option",
    "Param",
    "Quantity",
    "Question",
    "Step",
    "Verdict",
    "check",
    "default_lab",
    "evaluate",
    "format_value",
    "names_in",
    "parse_expression",
    "parse_lab",
    "quantity_table",
    "read_lab",
    "read_number",
    "reproduce_snippet",
    "run_values",
    "scenario_of",
    "step_values",
]
