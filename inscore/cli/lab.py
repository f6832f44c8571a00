"""``inscore lab [FILE]``: read a lab file as the dashboard does, and show what it asks.

It prints the lab's steps and questions, or the parser's one sentence naming the line and the
field of what is wrong (exit code 2): a teacher checks a lab file before serving it with
``inscore dashboard --lab FILE``. With ``--answers`` it also runs each step's scenario (and
each prediction's change) and prints every question's expected value, so a teacher sees that
every answer computes and what it is. Without FILE: the shipped lab.
"""

from __future__ import annotations

import argparse

from ..lab import default_lab, evaluate, read_lab, run_values, step_values
from ..model.errors import InscoreValueError

__all__ = ["add_parser", "main"]


def add_parser(sub) -> None:
    """Add ``inscore lab`` to the ``inscore`` command's subparsers."""
    p = sub.add_parser("lab", help="check a lab file (the dashboard's --lab) and show its questions",
                       description="Read a lab file as `inscore dashboard --lab FILE` does and list its "
                                   "steps and questions; a bad file is refused with its line and field.")
    p.add_argument("file", nargs="?", default=None, help="the lab file (default: the shipped TTK5 lab 2)")
    p.add_argument("--answers", action="store_true",
                   help="run each step's scenario and print every question's expected value")
    p.set_defaults(func=main)


def main(ns: argparse.Namespace) -> int:
    """Print the lab (and with ``--answers`` the expected values); 0, or 2 for a bad file (raised
    as :class:`inscore.lab.LabFileError`, which the ``inscore`` command prints)."""
    lab = default_lab() if ns.file is None else read_lab(ns.file)
    print(f"{lab.source}: {lab.title!r}, {len(lab.steps)} steps, "
          f"{sum(len(s.questions) for s in lab.steps)} questions")
    bad = 0
    for s in lab.steps:
        tab = f" (tab {s.tab!r})" if s.tab else ""
        print(f"\nline {s.line}: step {s.id!r}: {s.title}{tab}")
        if s.scenario:
            print("  scenario: " + ", ".join(f"{k} = {v!r}" for k, v in s.scenario.items()))
        run = run_values(step_values(s.scenario)) if ns.answers and s.questions else None
        for q in s.questions:
            line = f"  line {q.line}: {q.kind} {q.id!r}"
            if q.kind == "choice":
                right = [o.text for o in q.options if o.correct]
                print(f"{line}: right: {'; '.join(right)}")
                continue
            if run is None:
                print(f"{line}: answer = {q.answer}")
                continue
            before, target = None, run
            if q.kind == "prediction":
                before, target = run, run_values(step_values(s.scenario, q.change))
            assert q.answer is not None  # a numeric or prediction question has one (parse_lab)
            try:
                value = evaluate(q.answer, target, before=before)
            except InscoreValueError as exc:
                bad += 1
                print(f"{line}: answer = {q.answer}: cannot be computed: {exc}")
                continue
            if q.options and value not in [o.text for o in q.options]:
                bad += 1
                print(f"{line}: answer = {q.answer}: gives {value!r}, not one of its options")
                continue
            print(f"{line}: {value:.6g}" if isinstance(value, float) else f"{line}: {value!r}")
    if bad:
        print(f"\n{bad} answer(s) cannot be computed on their step's run.")
    return 1 if bad else 0

