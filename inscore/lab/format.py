r"""The lab file: Markdown steps, each opened by a TOML front matter, and its parser.

A lab is one plain text file. Its first front matter (between two ``+++`` lines) is the lab's
own (``title``, optionally ``id``), and the Markdown after it the lab's introduction; every
further front matter opens a step, and the Markdown after it (up to the next ``+++`` line) is
that step's text::

    +++
    title = "Lab 2: INS and Kalman filter"
    +++
    An introduction (Markdown).

    +++
    id = "task4"
    title = "Task 4: the direct filter"
    tab = "Estimates"                  # the full tab this step links to (a tab title)
    figures = ["estimates.est_x"]      # figures shown in place ("<tab>.<figure>")
    controls = ["q1", "T1"]            # the controls shown beside the step (field names)
    [scenario]                         # fields of inscore.fields.FIELDS the step's button sets
    mode = "direct"
    seed = 1

    [[question]]
    id = "sigma_x"
    kind = "numeric"                   # numeric | prediction | choice
    ask = "Read the filter's steady-state sigma of position (m)."
    answer = "sigma('x', 'steady')"    # an expression over the run (inscore.lab.quantities)
    tolerance = 0.05                   # relative unless tolerance_kind = "absolute"
    hint = "..."
    worked = "..."
    +++
    The step's text (Markdown).

The keys (anything else is refused):

* the lab: ``title`` (required), ``id`` (letters, digits, ``-``, ``_``; default from the title);
* a step: ``id`` (required, unique), ``title`` (required), ``tab``, ``figures``, ``controls``,
  ``scenario`` (a table), ``question`` (an array of tables);
* a question: ``id`` (required, unique in its step), ``kind`` (required), ``ask`` (required),
  ``answer``, ``tolerance``, ``tolerance_kind``, ``options``, ``option``, ``change``, ``hint``,
  ``worked``. A **numeric** question needs ``answer`` and ``tolerance``. A **prediction** needs
  ``answer`` and ``change`` (the fields set after the student has predicted, checked like
  ``scenario``); with ``options`` (a list of at least two strings) its answer gives one of them,
  without them it is a number and needs ``tolerance``. A **choice** has ``[[question.option]]``
  tables (``text``, ``correct``, ``feedback``), at least two, at least one correct, and no
  ``answer``;
* an option: ``text`` (required), ``correct`` (true or false, default false), ``feedback``.

Every ``scenario`` and ``change`` value is checked with the parameter table's own rule
(:func:`inscore.fields.check_value`: the field's bounds or choices; ``mode`` may also be
"compare"), and the step's scenario -- the lab's values with the step's set, what the step's
button sets -- must make a valid :class:`~inscore.Scenario` with and without each change.
Every answer must parse and name only known quantities (:func:`~inscore.lab.parse_expression`;
``before(...)`` only in a prediction). Given ``tabs=`` (the dashboard's tab titles) a ``tab``
must be one of them (case does not matter, nor the part of a title in brackets: "Estimates"
is "Estimates (Fig. 6-9)"); given ``figures=`` every figure name must be one of them, otherwise
a name must look like ``word.word``.

A bad file is refused with :class:`LabFileError`: one sentence naming the file, the line and
the field, e.g. ``lab.md line 14: step 'task4', question 'sigma_x': tolerance = 'five' is not
allowed: give a number > 0.``

The texts (``ask``, ``hint``, ``worked``, ``feedback``, the steps' Markdown) come from the
teacher's file: a page shows them as Markdown with raw HTML escaped or sanitized, never as markup.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

from ..fields import FIELDS, check_value
from ..model.errors import InscoreValueError
from .quantities import ExpressionError, parse_expression
from .runs import LAB_MODES, scenario_of, step_values

__all__ = ["KINDS", "MAX_BYTES", "Lab", "LabFileError", "Option", "Question", "Step", "default_lab",
           "parse_lab", "read_lab"]

#: The question kinds.
KINDS = ("numeric", "prediction", "choice")
#: The largest lab file read (bytes).
MAX_BYTES = 1_000_000
#: The shipped lab (package data of :mod:`inscore.lab`).
DEFAULT_LAB = "ttk5-lab2.md"

_LAB_KEYS = ("title", "id")
_STEP_KEYS = ("id", "title", "tab", "figures", "controls", "scenario", "question")
_QUESTION_KEYS = ("id", "kind", "ask", "answer", "tolerance", "tolerance_kind", "options", "option",
                  "change", "hint", "worked")
_OPTION_KEYS = ("text", "correct", "feedback")
_ID = re.compile(r"[A-Za-z0-9_-]{1,40}")
_FIGURE = re.compile(r"[a-z0-9_-]+\.[a-z0-9_-]+", re.IGNORECASE)


class LabFileError(InscoreValueError):
    """A lab file that is refused: the message is one sentence naming the file, the line and
    the field; :attr:`line` is the line (1-based; 0 when the file cannot be read) and
    :attr:`field` the key (``"tolerance"``, ``"scenario.T1"``, ``"toml"``...)."""

    def __init__(self, message: str, line: int, field: str):
        super().__init__(message, field)
        self.line = line
        self.field = field


@dataclass(frozen=True)
class Option:
    """An option of a question: a choice's (``correct``, ``feedback``), or a prediction's
    (``correct`` False and no feedback: the run decides)."""

    text: str
    correct: bool = False
    feedback: str = ""


@dataclass(frozen=True)
class Question:
    """One question of a step (see the module docstring for the kinds).

    ``answer`` is the expression of the expected value (numeric, prediction; ``None`` for a
    choice), ``tolerance`` a fraction of it (``tolerance_kind`` "relative") or in its unit
    ("absolute"); ``change`` the fields a prediction sets after the student has predicted;
    ``ask``, ``hint``, ``worked`` are Markdown; ``line`` is where the question starts."""

    id: str
    kind: str
    ask: str
    answer: str | None = None
    tolerance: float = 0.0
    tolerance_kind: str = "relative"
    options: tuple[Option, ...] = ()
    change: dict = field(default_factory=dict)
    hint: str = ""
    worked: str = ""
    line: int = 0


@dataclass(frozen=True)
class Step:
    """One step of the lab: its text (Markdown), the tab it links to, its figures and
    controls, the field values its button sets (``scenario``, only the fields it names; the
    others are the lab's values: :func:`inscore.lab.step_values`), its questions, and the line
    of the file where it starts."""

    id: str
    title: str
    text: str
    tab: str | None = None
    figures: tuple[str, ...] = ()
    controls: tuple[str, ...] = ()
    scenario: dict = field(default_factory=dict)
    questions: tuple[Question, ...] = ()
    line: int = 0


@dataclass(frozen=True)
class Lab:
    """A parsed lab: its title, steps, where it came from (``source``: the file name), its
    ``id`` (for keeping a student's progress apart from another lab's) and its introduction
    (``text``, Markdown)."""

    title: str
    steps: tuple[Step, ...]
    source: str
    id: str = ""
    text: str = ""

    def step(self, step_id: str) -> Step:
        """The step with id ``step_id`` (``KeyError`` when there is none)."""
        for s in self.steps:
            if s.id == step_id:
                return s
        raise KeyError(step_id)

    def to_dict(self) -> dict[str, Any]:
        """The lab as plain JSON-able values (the page's copy of it): every field, options and
        questions as lists of dicts, the scenario's pairs as lists."""
        def plain(v):
            if isinstance(v, tuple):
                return [plain(x) for x in v]
            if isinstance(v, dict):
                return {k: plain(x) for k, x in v.items()}
            if hasattr(v, "__dataclass_fields__"):
                return {k: plain(getattr(v, k)) for k in v.__dataclass_fields__}
            return v
        return plain(self)


# --------------------------------------------------------------------------- splitting
@dataclass
class _Block:
    start: int                      # the line of the opening +++
    toml: list[str]                 # the front matter's lines
    body: list[str] = field(default_factory=list)


def _split(text: str, source: str) -> list[_Block]:
    """The front matters and the Markdown after each; a ``+++`` line inside a fenced code block
    of the Markdown does not count."""
    blocks: list[_Block] = []
    inside, fence = False, None
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if inside:
            if line == "+++":
                inside = False
            else:
                blocks[-1].toml.append(raw)
            continue
        if fence is None and line == "+++":
            blocks.append(_Block(start=n, toml=[]))
            inside = True
            continue
        m = re.match(r"(`{3,}|~{3,})", line)
        if m:
            fence = None if fence is not None and line.startswith(fence) else (fence or m.group(1))
        if not blocks:
            if line:
                raise LabFileError(f"{source} line {n}: a lab file begins with its own front matter "
                                   "(a +++ line, title = \"...\", a +++ line).", n, "+++")
            continue
        blocks[-1].body.append(raw)
    if inside:
        b = blocks[-1]
        raise LabFileError(f"{source} line {b.start}: this front matter is never closed: end it with a "
                           "+++ line.", b.start, "+++")
    if not blocks:
        raise LabFileError(f"{source} line 1: the file is empty: a lab begins with a front matter "
                           "(a +++ line, title = \"...\", a +++ line).", 1, "+++")
    return blocks


def _markdown(lines: list[str]) -> str:
    return "\n".join(lines).strip("\n").rstrip()


# --------------------------------------------------------------------------- where each key is
_HEADER = re.compile(r"\s*(\[\[?)\s*([A-Za-z0-9_.\- \"']+?)\s*\]\]?\s*(#.*)?$")
_NAME = r"(?:[A-Za-z0-9_-]+|\"[^\"]*\"|'[^']*')"
_KEY = re.compile(rf"\s*({_NAME})((?:\s*\.\s*{_NAME})*)\s*=")


def _bare(k: str) -> str:
    k = k.strip()
    return k[1:-1] if len(k) >= 2 and k[0] == k[-1] and k[0] in "\"'" else k


def _locate(lines: list[str], first: int) -> dict[tuple, int]:
    """``{key path: line}`` of a front matter whose first line is file line ``first``: tables
    (``("scenario",)``, ``("question", 0)``, ``("question", 0, "option", 1)``) and keys
    (``("question", 0, "tolerance")``). A line-based reading: enough to name a line."""
    where: dict[tuple, int] = {}
    table: tuple = ()
    counts: dict[tuple, int] = {}
    in_string: str | None = None
    for i, raw in enumerate(lines):
        n = first + i
        if in_string is not None:
            if raw.count(in_string) % 2 == 1:
                in_string = None
            continue
        m = _HEADER.match(raw)
        if m and not _KEY.match(raw):
            parts = tuple(_bare(p) for p in m.group(2).split("."))
            if m.group(1) == "[[":
                # an array of tables: count it within its parent (the current question)
                parent = _resolve(parts[:-1], counts)
                key = parent + (parts[-1],)
                counts[key] = counts.get(key, -1) + 1
                table = key + (counts[key],)
            else:
                table = _resolve(parts, counts)
            where.setdefault(table, n)
        else:
            k = _KEY.match(raw)
            if k:
                path = table + tuple(_bare(p) for p in ([k.group(1)] + k.group(2).split(".")[1:]))
                where.setdefault(path, n)
        for quote in ('"""', "'''"):
            if raw.count(quote) % 2 == 1:
                in_string = quote
                break
    return where


def _resolve(parts: tuple, counts: dict[tuple, int]) -> tuple:
    """A table path with the current index after each array-of-tables name in it."""
    out: tuple = ()
    for p in parts:
        out = out + (p,)
        if out in counts:
            out = out + (counts[out],)
    return out


# --------------------------------------------------------------------------- the parser
class _Parser:
    def __init__(self, source: str, tabs, figures):
        self.source = source
        self.tabs = None if tabs is None else tuple(str(t) for t in tabs)
        self.figures = None if figures is None else frozenset(str(f) for f in figures)
        self.where: dict[tuple, int] = {}
        self.first = 1
        self.sid: str | None = None  # the step and question being read (for the messages)
        self.qid: str | None = None

    @property
    def context(self) -> str:
        """``"step 'a', question 'b': "``, as far as known."""
        if self.sid is None:
            return ""
        q = f", question {self.qid!r}" if self.qid is not None else ""
        return f"step {self.sid!r}{q}: "

    # -- errors
    def line(self, path: tuple) -> int:
        while path:
            if path in self.where:
                return self.where[path]
            path = path[:-1]
        return self.first

    def fail(self, path: tuple, name: str, message: str) -> LabFileError:
        n = self.line(path)
        return LabFileError(f"{self.source} line {n}: {self.context}{message}", n, name)

    def refuse(self, path: tuple, name: str, value: Any, rule: str) -> LabFileError:
        shown = repr(value) if not isinstance(value, dict | list) else _short(value)
        return self.fail(path, name, f"{name} = {shown} is not allowed: {rule}.")

    # -- typed values
    def keys(self, d: dict, allowed: tuple, path: tuple, what: str, hint: str = "") -> None:
        for k in d:
            if k not in allowed:
                close = difflib.get_close_matches(k, allowed, n=1)
                tip = f" (did you mean {close[0]!r}?)" if close else hint
                raise self.fail(path + (k,), k, f"unknown key {k!r}{tip}: {what}'s keys are "
                                f"{', '.join(allowed)}.")

    def text(self, d: dict, key: str, path: tuple, required: bool = False, default: str = "") -> str:
        if key not in d:
            if required:
                raise self.fail(path, key, f"{key} is missing: give {key} = \"...\".")
            return default
        v = d[key]
        if not isinstance(v, str):
            raise self.refuse(path + (key,), key, v, "give a string in quotes")
        if required and not v.strip():
            raise self.refuse(path + (key,), key, v, "it must not be empty")
        return v.strip()

    def ident(self, d: dict, key: str, path: tuple, required: bool = True) -> str:
        v = self.text(d, key, path, required=required)
        if v and not _ID.fullmatch(v):
            raise self.refuse(path + (key,), key, v, "use 1 to 40 letters, digits, '-' or '_'")
        return v

    def strings(self, d: dict, key: str, path: tuple) -> tuple[str, ...]:
        v = d.get(key, [])
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise self.refuse(path + (key,), key, v, 'give a list of strings, e.g. ["a", "b"]')
        return tuple(x.strip() for x in v)

    def values(self, d: Any, key: str, path: tuple) -> dict[str, Any]:
        """A ``scenario`` or ``change`` table, each value checked by the parameter table."""
        if not isinstance(d, dict):
            raise self.refuse(path, key, d, f"give a table of fields ([{key}] or {key} = {{ T1 = 5.0 }})")
        out = {}
        for name, v in d.items():
            if name not in FIELDS:
                close = difflib.get_close_matches(name, list(FIELDS), n=1)
                tip = f" (did you mean {close[0]!r}?)" if close else \
                    " (a step's own keys go above its [scenario])" if name in _STEP_KEYS else ""
                raise self.fail(path + (name,), f"{key}.{name}",
                                f"{key} has an unknown field {name!r}{tip}: the fields are those of "
                                "inscore.fields.FIELDS (h, T1, T2, q1..q4, r1, r2, mode, seed, ...).")
            try:
                out[name] = check_value(name, v, choices=LAB_MODES if name == "mode" else None)
            except InscoreValueError as exc:
                raise self.fail(path + (name,), f"{key}.{name}", f"{key}: {exc}") from None
        return out

    def combination(self, scenario: dict, change: dict, path: tuple, key: str) -> None:
        try:
            scenario_of(step_values(scenario, change))
        except InscoreValueError as exc:
            raise self.fail(path, key, f"{key}: {exc}") from None

    # -- the blocks
    def front_matter(self, block: _Block) -> dict:
        self.first = block.start + 1
        self.where = _locate(block.toml, self.first)
        try:
            return tomllib.loads("\n".join(block.toml))
        except tomllib.TOMLDecodeError as exc:
            msg = str(exc)
            m = re.search(r"\(at line (\d+), column \d+\)", msg)
            if m:
                n = self.first + int(m.group(1)) - 1
            else:  # "at end of document": the front matter's closing +++
                n = block.start + len(block.toml) + 1
            msg = re.sub(r"\s*\(at (line \d+, column \d+|end of document)\)", "", msg).rstrip(".")
            raise LabFileError(f"{self.source} line {n}: {self.context}the front matter is not valid TOML: "
                               f"{msg[:1].lower() + msg[1:]}.", n, "toml") from None

    def lab(self, blocks: list[_Block]) -> Lab:
        head = self.front_matter(blocks[0])
        self.keys(head, _LAB_KEYS, (), "the lab",
                  " (the first front matter is the lab's own: its title; the steps follow)")
        title = self.text(head, "title", (), required=True)
        lab_id = self.ident(head, "id", (), required=False) or _slug(title)
        steps: list[Step] = []
        seen: dict[str, int] = {}
        for block in blocks[1:]:
            self.sid = self.qid = None
            step = self.step(block)
            if step.id in seen:
                self.sid = self.qid = None  # (self.where is still this step's)
                raise self.fail(("id",), "id", f"step id {step.id!r} is used twice (first at line "
                                f"{seen[step.id]}): give each step its own id.")
            seen[step.id] = step.line
            steps.append(step)
        if not steps:
            raise LabFileError(f"{self.source} line {blocks[0].start}: the lab has no step: each step is a "
                               "front matter (+++ ... +++) after the lab's own.", blocks[0].start, "step")
        return Lab(title=title, steps=tuple(steps), source=self.source, id=lab_id,
                   text=_markdown(blocks[0].body))

    def step(self, block: _Block) -> Step:
        d = self.front_matter(block)
        sid = d.get("id")
        self.sid = sid.strip() if isinstance(sid, str) and sid.strip() else None
        self.keys(d, _STEP_KEYS, (), "a step")
        sid = self.ident(d, "id", ())
        self.sid = sid
        title = self.text(d, "title", (), required=True)
        tab = self.tab(d)
        figures = self.strings(d, "figures", ())
        for f in figures:
            if self.figures is not None and f not in self.figures:
                close = difflib.get_close_matches(f, sorted(self.figures), n=1)
                tip = f" (did you mean {close[0]!r}?)" if close else ""
                raise self.refuse(("figures",), "figures", f, f"it is not a figure of the dashboard{tip}")
            if self.figures is None and not _FIGURE.fullmatch(f):
                raise self.refuse(("figures",), "figures", f, "name a figure as \"<tab>.<figure>\"")
        controls = self.strings(d, "controls", ())
        for c in controls:
            if c not in FIELDS:
                close = difflib.get_close_matches(c, list(FIELDS), n=1)
                tip = f" (did you mean {close[0]!r}?)" if close else ""
                raise self.refuse(("controls",), "controls", c,
                                  f"it is not a field of inscore.fields.FIELDS{tip}")
        scenario = self.values(d.get("scenario", {}), "scenario", ("scenario",))
        self.combination(scenario, {}, ("scenario",), "scenario")
        raw = d.get("question", [])
        if not isinstance(raw, list) or not all(isinstance(q, dict) for q in raw):
            raise self.refuse(("question",), "question", raw, "write each question as a [[question]] table")
        questions: list[Question] = []
        ids: set[str] = set()
        for qi, q in enumerate(raw):
            question = self.question(q, ("question", qi), scenario)
            if question.id in ids:
                raise self.fail(("question", qi, "id"), "id", f"question id {question.id!r} is used twice in "
                                "this step: give each question its own id.")
            ids.add(question.id)
            questions.append(question)
            self.qid = None
        return Step(id=sid, title=title, text=_markdown(block.body), tab=tab, figures=figures,
                    controls=controls, scenario=scenario, questions=tuple(questions), line=block.start)

    def tab(self, d: dict) -> str | None:
        if "tab" not in d:
            return None
        tab = self.text(d, "tab", (), required=True)
        if self.tabs is None:
            return tab
        want = tab.casefold()
        for title in self.tabs:
            if want in (title.casefold(), title.split(" (")[0].strip().casefold()):
                return title
        raise self.refuse(("tab",), "tab", tab, "it is not a tab of the dashboard: choose one of "
                          + ", ".join(repr(t) for t in self.tabs))

    def question(self, q: dict, path: tuple, scenario: dict) -> Question:
        qid = q.get("id")
        self.qid = qid.strip() if isinstance(qid, str) and qid.strip() else f"#{path[1] + 1}"
        self.keys(q, _QUESTION_KEYS, path, "a question")
        qid = self.ident(q, "id", path)
        self.qid = qid
        kind = self.text(q, "kind", path, required=True)
        if kind not in KINDS:
            raise self.refuse(path + ("kind",), "kind", kind, "choose 'numeric', 'prediction' or 'choice'")
        ask = self.text(q, "ask", path, required=True)
        hint, worked = self.text(q, "hint", path), self.text(q, "worked", path)
        answer = None
        options: tuple[Option, ...] = ()
        if kind == "choice":
            for k in ("answer", "tolerance", "tolerance_kind", "change", "options"):
                if k in q:
                    rule = ("give the options as [[question.option]] tables (text, correct, feedback)"
                            if k == "options" else "a choice is checked by its options' correct = true")
                    raise self.refuse(path + (k,), k, q[k], rule)
            options = self.choice_options(q, path)
        else:
            if "option" in q:
                raise self.refuse(path + ("option",), "option", q["option"],
                                  "only a choice has [[question.option]] tables; a prediction lists "
                                  "options = [\"...\", \"...\"]")
            answer = self.text(q, "answer", path)
            if not answer:
                raise self.fail(path, "answer", f"a {kind} question needs answer = \"<expression>\", e.g. "
                                "answer = \"sigma('x', 'steady')\".")
            try:
                parse_expression(answer, allow_before=kind == "prediction")
            except ExpressionError as exc:
                raise self.fail(path + ("answer",), "answer", f"answer = {answer!r} is not allowed: "
                                f"{_lower(str(exc))}") from None
        change: dict = {}
        if kind == "prediction":
            if "change" not in q or not q["change"]:
                raise self.fail(path, "change", "a prediction needs change = { <field> = <value> }: what is "
                                "set after the student has predicted.")
            change = self.values(q["change"], "change", path + ("change",))
            self.combination(scenario, change, path + ("change",), "change")
            if "options" in q:
                opts = self.strings(q, "options", path)
                if len(opts) < 2 or len(set(opts)) != len(opts) or not all(opts):
                    raise self.refuse(path + ("options",), "options", list(opts),
                                      "give at least two different, non-empty options")
                options = tuple(Option(text=o) for o in opts)
        elif "change" in q:
            raise self.refuse(path + ("change",), "change", q["change"], "only a prediction has a change")
        elif "options" in q:
            raise self.refuse(path + ("options",), "options", q["options"],
                              "a numeric question has no options (a choice has [[question.option]] tables)")
        tolerance, tolerance_kind = 0.0, "relative"
        numeric = kind == "numeric" or (kind == "prediction" and not options)
        if numeric:
            tolerance_kind = self.text(q, "tolerance_kind", path, default="relative")
            if tolerance_kind not in ("relative", "absolute"):
                raise self.refuse(path + ("tolerance_kind",), "tolerance_kind", tolerance_kind,
                                  "choose 'relative' or 'absolute'")
            if "tolerance" not in q:
                what = "numeric question" if kind == "numeric" else "prediction without options"
                raise self.fail(path, "tolerance", f"a {what} needs tolerance = <a number > 0> "
                                "(relative: 0.05 is 5 %).")
            tolerance = q["tolerance"]
            if isinstance(tolerance, bool) or not isinstance(tolerance, int | float) or \
                    not (math.isfinite(tolerance) and tolerance > 0):
                raise self.refuse(path + ("tolerance",), "tolerance", tolerance, "give a number > 0")
            if tolerance_kind == "relative" and tolerance >= 1:
                raise self.refuse(path + ("tolerance",), "tolerance", tolerance,
                                  "a relative tolerance is a fraction below 1 (0.05 is 5 %); or set "
                                  "tolerance_kind = \"absolute\"")
            tolerance = float(tolerance)
        else:
            for k in ("tolerance", "tolerance_kind"):
                if k in q:
                    raise self.refuse(path + (k,), k, q[k], "a question with options has no tolerance")
        return Question(id=qid, kind=kind, ask=ask, answer=answer, tolerance=tolerance,
                        tolerance_kind=tolerance_kind, options=options, change=change, hint=hint,
                        worked=worked, line=self.line(path))

    def choice_options(self, q: dict, path: tuple) -> tuple[Option, ...]:
        raw = q.get("option", [])
        if not isinstance(raw, list) or not all(isinstance(o, dict) for o in raw):
            raise self.refuse(path + ("option",), "option", raw,
                              "write each option as a [[question.option]] table")
        if len(raw) < 2:
            raise self.fail(path, "option", "a choice needs at least two [[question.option]] tables.")
        out = []
        for oi, o in enumerate(raw):
            opath = path + ("option", oi)
            self.keys(o, _OPTION_KEYS, opath, "an option")
            text = self.text(o, "text", opath, required=True)
            correct = o.get("correct", False)
            if not isinstance(correct, bool):
                raise self.refuse(opath + ("correct",), "correct", correct, "give true or false")
            out.append(Option(text=text, correct=correct, feedback=self.text(o, "feedback", opath)))
        if not any(o.correct for o in out):
            raise self.fail(path, "correct", "a choice needs an option with correct = true.")
        if len({o.text for o in out}) != len(out):
            raise self.fail(path, "text", "two options of this choice have the same text.")
        return tuple(out)


def _lower(s: str) -> str:
    return s[:1].lower() + s[1:] if s[:2] != s[:2].upper() else s


def _short(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def _slug(title: str) -> str:
    s = re.sub(r"[^a-z0-9]+", "-", title.lower()).strip("-")
    return s[:40].strip("-") or "lab"


def parse_lab(text: str, source: str = "<lab>", tabs=None, figures=None) -> Lab:
    """Parse a lab file's text (see the module docstring).

    Parameters
    ----------
    text : str
        The file's contents.
    source : str
        The file's name, for the messages and :attr:`Lab.source`.
    tabs : iterable of str, optional
        The dashboard's tab titles: a step's ``tab`` must be one of them (stored as that title).
    figures : iterable of str, optional
        The dashboard's figure names: a step's ``figures`` must be among them.

    Raises
    ------
    LabFileError
        One sentence naming the line and the field.
    """
    if not isinstance(text, str):
        raise LabFileError(f"{source}: a lab is text, not {type(text).__name__}.", 0, "file")
    blocks = _split(text.removeprefix("\ufeff"), source)  # (a byte-order mark some editors write)
    return _Parser(source, tabs, figures).lab(blocks)


def read_lab(path, tabs=None, figures=None) -> Lab:
    """Read and parse the lab file at ``path`` (UTF-8, at most :data:`MAX_BYTES`); ``tabs`` and
    ``figures`` as :func:`parse_lab`. A file that cannot be read is a :class:`LabFileError` too."""
    p = Path(path)
    source = str(path)
    try:
        size = p.stat().st_size
        if size > MAX_BYTES:
            raise LabFileError(f"{source}: the file has {size:,} bytes, over the limit of {MAX_BYTES:,} "
                               "for a lab.", 0, "file")
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise LabFileError(f"{source}: the file is not UTF-8 text.", 0, "file") from None
    except OSError as exc:
        raise LabFileError(f"{source}: the lab file cannot be read ({exc.strerror or exc}).", 0,
                           "file") from None
    return parse_lab(text, source=source, tabs=tabs, figures=figures)


def _shipped_text() -> str:
    return resources.files("inscore.lab").joinpath("labs", DEFAULT_LAB).read_text(encoding="utf-8")


@lru_cache(maxsize=1)
def _shipped() -> Lab:
    return parse_lab(_shipped_text(), source=DEFAULT_LAB)


def default_lab(tabs=None, figures=None) -> Lab:
    """The shipped lab, ``labs/ttk5-lab2.md`` (TTK5 lab 2, Tasks 1-5 and the course's next
    steps), parsed once per process (the same object every call: do not change its dicts).
    With ``tabs`` or ``figures`` (as :func:`parse_lab`) it is parsed again and checked against them."""
    if tabs is None and figures is None:
        return _shipped()
    return parse_lab(_shipped_text(), source=DEFAULT_LAB, tabs=tabs, figures=figures)
