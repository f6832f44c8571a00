"""The sweep's fields and output columns, generated from the parameter table.

A sweep can vary or fix every scalar field of :class:`~inscore.Scenario` and
:class:`~inscore.Tuning` (numbers and choices) and the filter ``mode``: exactly the rows of
:data:`inscore.fields.FIELDS` with those targets, with the table's unit and help.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..fields import FIELDS as PARAMETERS
from ..model.errors import InscoreValueError
from ..model.values import STATE_NAMES

__all__ = ["FIELDS", "MAX_POINTS", "METRIC_COLUMNS", "RUN_COLUMNS", "FieldInfo", "column_kind",
           "lookup_field"]


@dataclass(frozen=True)
class FieldInfo:
    """One sweepable field: where it goes, its type and unit (from :data:`inscore.fields.FIELDS`)."""

    name: str
    target: str
    """"scenario", "tuning" or "run" (the filter mode)."""
    kind: type
    """float or str."""
    unit: str
    choices: tuple[str, ...] = ()
    help: str = ""
    """The parameter table's one-sentence help."""


def _fields() -> dict[str, FieldInfo]:
    """The sweep fields, generated from the parameter table: every scalar Scenario/Tuning field
    (numbers and choices) and the filter ``mode``, in the table's order."""
    out: dict[str, FieldInfo] = {}
    for f in PARAMETERS.values():
        if (f.target in ("scenario", "tuning") and f.kind in ("float", "str")) or f.name == "mode":
            out[f.name] = FieldInfo(f.name, f.target, float if f.kind == "float" else str, f.unit,
                                    tuple(f.choices), f.help)
    return out


#: Every field a sweep can vary or fix, by name.
FIELDS: dict[str, FieldInfo] = _fields()

#: The per-point result columns, after the parameters and ``runs, seed, settle, status, error``.
METRIC_COLUMNS: tuple[str, ...] = (
    ("steps",) + tuple(f"rmse_{s}" for s in STATE_NAMES) + tuple(f"sigma_{s}" for s in STATE_NAMES)
    + ("nees_mean", "nees_inside", "nis_mean", "nis_inside"))

#: The columns between the parameters and the metrics.
RUN_COLUMNS: tuple[str, ...] = ("runs", "seed", "settle", "status", "error")

#: The largest grid a sweep accepts (points).
MAX_POINTS = 1_000_000


def lookup_field(name: str, where: str) -> FieldInfo:
    """The :class:`FieldInfo` of ``name``, or an :class:`~inscore.InscoreValueError` saying
    where the unknown name was given and which names exist."""
    info = FIELDS.get(name)
    if info is None:
        raise InscoreValueError(
            f"{where}: unknown field {name!r}; a sweep can vary or set {', '.join(FIELDS)}.", name)
    return info


def column_kind(column: str) -> str:
    """The type of an output column: ``"float"``, ``"int"`` or ``"str"``."""
    if column in FIELDS:
        return "float" if FIELDS[column].kind is float else "str"
    if column in ("runs", "seed", "steps"):
        return "int"
    if column in ("status", "error"):
        return "str"
    return "float"
