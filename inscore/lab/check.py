"""Checking a student's answer against the engine's value for the student's own run.

* **numeric**: right when within the question's tolerance of ``evaluate(question.answer, run)``
  (relative: ``|a - e| <= tol |e|``; absolute: ``|a - e| <= tol``);
* **prediction**: checked after the change's run: right when the option the student chose
  before the change is ``evaluate(question.answer, after_run, before=before_run)`` (or, for a
  prediction without options, the number is within the tolerance of it);
* **choice**: right when the chosen option has ``correct = true``; its feedback is the message.

:func:`check` returns a :class:`Verdict` with what the page needs: whether it is right, the
expected value (for the worked answer the page shows on request) and one plain-text message
that never gives the expected value away before the student has it right (the hint after the
second wrong answer, and the worked answer, are the page's to show).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, cast

from ..model.errors import InscoreValueError
from .format import Question
from .quantities import evaluate

__all__ = ["Verdict", "check", "format_value", "read_number"]


@dataclass(frozen=True)
class Verdict:
    """The result of checking one answer: ``correct``; ``expected``, the run's value (a number
    or an option's text; ``None`` when the question cannot be checked on this run); ``message``,
    one or two plain-text sentences for the student."""

    correct: bool
    expected: float | str | None
    message: str


_NUMBER = re.compile(r"[+-]?(\d+([.,]\d*)?|[.,]\d+)([eE][+-]?\d+)?")


def read_number(answer: Any) -> float | None:
    """A student's number: an int or float, or a string such as ``"0.05"``, ``" 5e-2 "``,
    ``"0,05"`` (a decimal comma), ``"-1.2E3"``; ``None`` for anything else (units, words)."""
    if isinstance(answer, bool):
        return None
    if isinstance(answer, int | float):
        v = float(answer)
    elif isinstance(answer, str):
        s = answer.strip().replace("\u2212", "-")  # the typographic minus
        if not _NUMBER.fullmatch(s):
            return None
        v = float(s.replace(",", "."))
    else:
        return None
    return v if math.isfinite(v) else None


def format_value(v: float | str) -> str:
    """The expected value as a student reads it: 4 significant digits (``0.05398``, ``1.2e-05``)."""
    if isinstance(v, str):
        return v
    return f"{v:.4g}"


def _within(a: float, e: float, tol: float, kind: str) -> bool:
    if not math.isfinite(e):
        return False
    return abs(a - e) <= (tol if kind == "absolute" else tol * abs(e))


def _tolerance(q: Question) -> str:
    return f"{100 * q.tolerance:g} %" if q.tolerance_kind == "relative" else f"{q.tolerance:g}"


def _numeric(q: Question, answer: Any, expected: float, after: str) -> Verdict:
    if isinstance(expected, str):
        return Verdict(False, None, f"This question cannot be checked: its answer gives {expected!r}, "
                                    "not a number (a mistake in the lab file).")
    a = read_number(answer)
    if a is None:
        return Verdict(False, expected,
                       f"Give a number (for example 0.05 or 5e-2), not {str(answer)[:30]!r}.")
    if not math.isfinite(expected):
        return Verdict(False, expected, "This run has no value for this question (not a number): change the "
                                        "run as the step says and try again.")
    if _within(a, expected, q.tolerance, q.tolerance_kind):
        return Verdict(True, expected, f"Right{after}: the run's value is {format_value(expected)}, and "
                                       f"{format_value(a)} is within {_tolerance(q)} of it.")
    side = "too high" if a > expected else "too low"
    return Verdict(False, expected, f"Not yet: {format_value(a)} is {side} (more than {_tolerance(q)} from "
                                    "the run's value).")


def _option(q: Question, answer: Any):
    """The option a student chose: its index (an int) or its text (case and spaces ignored)."""
    if isinstance(answer, int) and not isinstance(answer, bool):
        return q.options[answer] if 0 <= answer < len(q.options) else None
    if isinstance(answer, str):
        want = " ".join(answer.split()).casefold()
        for o in q.options:
            if " ".join(o.text.split()).casefold() == want:
                return o
    return None


def check(question: Question, answer: Any, run: Any, before: Any = None) -> Verdict:
    """Check ``answer`` to ``question`` on the student's ``run``.

    Parameters
    ----------
    question : Question
    answer
        A numeric question's number (a float, or the text the student typed); a prediction's or
        choice's option (its index or its text); a prediction without options, a number.
    run
        The student's run (see :func:`inscore.lab.evaluate`); for a prediction, the run *after*
        its change.
    before : optional
        For a prediction: the run before its change (required).

    Returns
    -------
    Verdict
        A question whose answer cannot be computed on this run (an outage the run lacks, a
        time after its end) is not right, with ``expected`` None and the reason as its message.
    """
    if question.kind == "choice":
        o = _option(question, answer)
        right = next((x.text for x in question.options if x.correct), None)
        if o is None:
            return Verdict(False, right, "Choose one of the options.")
        default = "Right." if o.correct else "Not this one."
        return Verdict(o.correct, right, o.feedback or default)
    if question.kind == "prediction" and before is None:
        raise InscoreValueError("a prediction is checked after its change: give before = the run before "
                                "the change.", "before")
    try:
        expected = evaluate(question.answer or "", run, before=before)
    except InscoreValueError as exc:
        return Verdict(False, None, f"This question cannot be checked on this run: {exc}")
    if question.kind == "numeric":  # parse_lab made sure its answer is a number
        return _numeric(question, answer, cast(float, expected), "")
    if not question.options:  # a prediction of a number
        return _numeric(question, answer, cast(float, expected), " prediction")
    texts = [o.text for o in question.options]
    if not isinstance(expected, str) or expected not in texts:
        return Verdict(False, None, f"This prediction cannot be checked: its answer gives "
                                    f"{format_value(expected)!r}, which is not one of its options (a "
                                    "mistake in the lab file).")
    o = _option(question, answer)
    if o is None:
        return Verdict(False, expected, "Choose one of the options.")
    if o.text == expected:
        return Verdict(True, expected,
                       f"Your prediction {o.text!r} was right: the run after the change says so.")
    return Verdict(False, expected, f"The run after the change says {expected!r}, not {o.text!r}: "
                                    "compare the two runs to see why.")
