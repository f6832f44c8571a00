"""Parsing ``--grid`` and ``--set`` values: ranges, lists and single values of a field."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..model.errors import InscoreValueError
from .fields import FieldInfo, lookup_field

__all__ = ["clean_number", "coerce_value", "parse_grid", "parse_number", "parse_set", "parse_value"]


def clean_number(v: float) -> float:
    """``v`` rounded to 12 significant digits: 0.1 instead of 0.30000000000000004."""
    return float(f"{v:.12g}")


def parse_number(name: str, text: str, where: str) -> float:
    """``text`` as a finite float, or an error naming the field ``name`` and ``where``."""
    try:
        v = float(text)
    except ValueError:
        raise InscoreValueError(f"{where}: {name} value {text!r} is not a number.", name) from None
    if not math.isfinite(v):
        raise InscoreValueError(f"{where}: {name} value {text!r} must be a finite number.", name)
    return v


def parse_value(info: FieldInfo, text: str, where: str) -> float | str:
    """``text`` as a value of the field ``info`` (a number, or one of its choices)."""
    text = text.strip()
    if info.kind is float:
        return parse_number(info.name, text, where)
    if info.choices and text not in info.choices:
        raise InscoreValueError(
            f"{where}: {info.name} = {text!r} is not allowed: choose one of "
            f"{', '.join(map(repr, info.choices))}.", info.name)
    return text


def coerce_value(info: FieldInfo, v: Any, where: str) -> float | str:
    """A Python value (a number or text) checked as a value of the field ``info``."""
    if info.kind is float and not isinstance(v, str):
        try:
            v = repr(float(v))
        except (TypeError, ValueError):
            raise InscoreValueError(f"{where}: {info.name} value {v!r} is not a number.",
                                    info.name) from None
    return parse_value(info, str(v), where)


def parse_grid(spec: str) -> tuple[str, tuple[float | str, ...]]:
    """Parse one ``--grid`` value into ``(field, values)``.

    Forms: ``NAME=START:STOP:COUNT[:log|lin]`` (COUNT values from START to STOP,
    both included, evenly spaced or log-spaced; rounded to 12 significant digits)
    and ``NAME=a,b,c`` (a list; the only form for text fields such as ``profile``).
    Raises :class:`~inscore.InscoreValueError` naming the problem.
    """
    where = f"--grid {spec!r}"
    name, sep, rhs = spec.partition("=")
    name = name.strip()
    if not sep or not name:
        raise InscoreValueError(f"{where}: give NAME=START:STOP:COUNT[:log|lin] or NAME=a,b,c.", None)
    info = lookup_field(name, where)
    rhs = rhs.strip()
    if not rhs:
        raise InscoreValueError(f"{where}: the range of {name} is empty; give at least one value.", name)
    if ":" in rhs:
        if info.kind is not float:
            raise InscoreValueError(
                f"{where}: {name} is a text field; list its values, e.g. {name}="
                f"{','.join(info.choices[:2])}.", name)
        parts = [p.strip() for p in rhs.split(":")]
        if len(parts) not in (3, 4):
            raise InscoreValueError(f"{where}: a range is START:STOP:COUNT[:log|lin].", name)
        start, stop = (parse_number(name, p, where) for p in parts[:2])
        try:
            count = int(parts[2])
        except ValueError:
            raise InscoreValueError(f"{where}: COUNT = {parts[2]!r} must be a whole number >= 1.",
                                    name) from None
        scale = parts[3].lower() if len(parts) == 4 else "lin"
        if scale not in ("log", "lin"):
            raise InscoreValueError(f"{where}: the spacing {parts[3]!r} must be 'log' or 'lin'.", name)
        if count < 1:
            raise InscoreValueError(f"{where}: COUNT = {count} gives an empty range; it must be >= 1.",
                                    name)
        if count > 1 and start == stop:
            raise InscoreValueError(
                f"{where}: START = STOP = {start:g} gives {count} copies of one value; give "
                f"different ends or COUNT = 1.", name)
        if scale == "log":
            if start <= 0 or stop <= 0:
                raise InscoreValueError(
                    f"{where}: a log range needs START and STOP > 0 (got {start:g}, {stop:g}).", name)
            vals = np.logspace(math.log10(start), math.log10(stop), count) if count > 1 else [start]
        else:
            vals = np.linspace(start, stop, count) if count > 1 else [start]
        numbers = [clean_number(float(v)) for v in vals]
        numbers[0] = start
        numbers[-1] = stop if count > 1 else start
        return name, tuple(numbers)
    items = [p.strip() for p in rhs.split(",")]
    if any(not p for p in items):
        raise InscoreValueError(f"{where}: the list has an empty entry.", name)
    values = tuple(parse_value(info, p, where) for p in items)
    if len(set(values)) != len(values):
        raise InscoreValueError(f"{where}: the list repeats a value; give each value once.", name)
    return name, values


def parse_set(spec: str) -> tuple[str, float | str]:
    """Parse one ``--set NAME=VALUE`` (a field fixed for the whole sweep)."""
    where = f"--set {spec!r}"
    name, sep, rhs = spec.partition("=")
    name = name.strip()
    if not sep or not name or not rhs.strip():
        raise InscoreValueError(f"{where}: give NAME=VALUE, e.g. h=0.005.", None)
    return name, parse_value(lookup_field(name, where), rhs, where)
