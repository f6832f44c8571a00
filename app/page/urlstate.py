"""The URL query <-> the dashboard's parameters (a contract: keys never change, only extend).

Every field of :data:`inscore.fields.FIELDS` is a key (``?h=0.005&mode=compare&outage=true&
outage_window=10,20``), plus what the Explore tab can load beyond the controls
(:data:`URL_EXTRAS`): the filter's own ``Q=q1,q2,q3,q4`` and ``R=r1,r2`` and further outage
windows ``more_outages=70-80,90-95``. Query keys that are not ours are kept. The grade selects
are keys too (``?sensor=tactical&aiding=gnss``): the dashboard expands a grade into its values
(:func:`app.page.grades.with_grades`), and explicit field keys of the same link win.

Panel's ``pn.state.location.sync(obj)`` writes parameters to the query and reads them back,
but without validation (a bad link must open the page with one sentence per bad value) or
the short number format, and with no place for the extras; the page's
:class:`app.page.links.Link` therefore reads and writes ``pn.state.location.search`` itself,
through these functions and the same validation as the controls. It reads the values as
typed (strings), not Panel's ``query_params``, which silently drops a value that starts with
``[`` or ``{`` and is not JSON. A refused value is quoted short
(:func:`app.views.messages.quote`) and shown as text.
"""

from __future__ import annotations

from typing import Any

import inscore
from inscore import InscoreValueError
from inscore.fields import FIELDS

from ..views.messages import not_allowed
from .controls import coerce

__all__ = ["URL_EXTRAS", "URL_PARAMS", "parse_extras", "parse_pair", "read_query", "url_query"]

#: The URL keys of the controls, in order (the fields' names).
URL_PARAMS = tuple(FIELDS)
#: URL keys beyond the controls: what ``load()`` may bring that has no control.
URL_EXTRAS = ("Q", "R", "more_outages")
_DURATION_MAX = FIELDS["duration"].bounds[1]


def parse_pair(raw: Any) -> tuple[float, float]:
    """``"40,60"``, ``[40, 60]`` or ``"[40, 60]"`` -> ``(40.0, 60.0)`` (InscoreValueError otherwise)."""
    parts = raw.strip("[]() ").split(",") if isinstance(raw, str) else raw
    try:
        a, b = parts
        return float(a), float(b)
    except (TypeError, ValueError):
        raise InscoreValueError(not_allowed(FIELDS["outage_window"].label, raw, "give start,end in s."),
                                "outage_window") from None


def _g(x: float) -> str:
    return f"{x:.6g}"


def url_query(values: dict[str, Any], base: inscore.Scenario | None = None,
              tuning_base: inscore.Tuning | None = None) -> dict[str, str]:
    """The URL query for parameter ``values`` (short, readable numbers; a default that 6 digits
    cannot hold, like the lab's frequency 1/(2 pi) Hz, in full), plus the extras of ``load()``:
    the tuning's own ``Q``/``R`` and the outage windows after the first (``more_outages``)."""
    out = {}
    for k in URL_PARAMS:
        v = values[k]
        if isinstance(v, bool):
            out[k] = "true" if v else "false"
        elif isinstance(v, float):
            out[k] = _g(v)
            if float(out[k]) != v and v == FIELDS[k].default:
                out[k] = repr(v)
        elif isinstance(v, tuple):
            out[k] = ",".join(_g(x) for x in v)
        else:
            out[k] = str(v)
    if tuning_base is not None:
        for k in ("Q", "R"):
            if getattr(tuning_base, k) is not None:
                out[k] = ",".join(_g(x) for x in getattr(tuning_base, k))
    more = values.get("more_outages") or ()
    if more:
        out["more_outages"] = ",".join(f"{_g(a)}-{_g(b)}" for a, b in more)
    return out


def parse_extras(query: dict[str, str]) -> tuple[dict[str, Any], list[str]]:
    """The URL's ``Q``, ``R`` and ``more_outages``, checked by the engine: ``({field: value}, errors)``."""
    good: dict[str, Any] = {}
    errors = []
    for key, n, what in (("Q", 4, "q1,q2,q3,q4 of the filter"), ("R", 2, "r1,r2 of the filter")):
        if key not in query:
            continue
        raw = str(query[key])
        try:
            vals = tuple(float(x) for x in raw.split(","))
            if len(vals) != n:
                raise ValueError
            inscore.Tuning(**{key: vals})  # the engine's validation
            good[key] = vals
        except InscoreValueError as exc:
            errors.append(f"{key}: {exc}")
        except (TypeError, ValueError):
            errors.append(not_allowed(key, raw, f"give {n} numbers ({what}), comma-separated."))
    if "more_outages" in query:
        raw = str(query["more_outages"])
        try:
            wins = tuple(tuple(float(x) for x in w.split("-")) for w in raw.split(",") if w)
            if not all(len(w) == 2 and 0 <= w[0] < w[1] <= _DURATION_MAX for w in wins):
                raise ValueError
            good["more_outages"] = wins
        except (TypeError, ValueError):
            errors.append(not_allowed("more_outages", raw, f"give start-end windows in s, comma-separated, "
                                      f"with 0 <= start < end <= {_DURATION_MAX:g}."))
    return good, errors


def read_query(query: dict[str, str]) -> tuple[dict[str, Any], dict[str, Any], list[str]]:
    """``(values, extras, errors)`` of a URL query: the values that pass validation, the
    extras (:func:`parse_extras`) and one sentence per value that does not."""
    errors, good = [], {}
    for name in URL_PARAMS:
        if name not in query:
            continue
        raw = query[name]
        try:
            if FIELDS[name].kind == "range":
                raw = parse_pair(raw)
            good[name] = coerce(name, raw)
        except InscoreValueError as exc:
            errors.append(str(exc))
        except Exception:  # whatever a link holds, the page opens
            errors.append(not_allowed(FIELDS[name].label, raw, "it could not be read."))
    extras, bad = parse_extras(query)
    return good, extras, errors + bad
