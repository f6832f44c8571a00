"""One session's values, in one place: :class:`SessionState`.

A ``param`` parameter per field of :data:`inscore.fields.FIELDS` (its bounds are the control's
range) and the three things a link or the Explore tab may bring beyond the controls:
``base`` (the scenario's fields without a control, such as x0 and P0), ``tuning_base`` (the
filter's own Q, R, P0, x0) and ``more_outages`` (the outage windows after the first).

Every writer -- the sidebar, the URL, the Explore tab's ``load``, "Lab values" -- goes through
:meth:`SessionState.change` (:meth:`~SessionState.load` and :meth:`~SessionState.reset` use it):
values already validated (:func:`app.page.controls.coerce`), the grade rule applied
(:func:`app.page.grades.with_grades`), only what differs set, in one ``param`` update under
the state's lock, so a watcher (the dashboard: a run, the sidebar) sees one batch per change,
and two threads' changes never interleave. Every reader takes a :meth:`~SessionState.snapshot`
(a run's inputs) or the :meth:`~SessionState.query` (the URL) under the same lock; a reader
on the document's thread (whose wait would hold every session of the process) does not wait
for it (``wait=False``).

The state holds values only: no Panel object, no run, no thread of its own.
"""

from __future__ import annotations

import contextlib
import threading
from typing import Any

import param
from param.parameterized import discard_events

import inscore
from inscore import InscoreValueError
from inscore.fields import FIELDS

from .controls import coerce, from_field
from .grades import with_grades
from .urlstate import URL_PARAMS, url_query

__all__ = ["EXTRAS", "SessionState"]

#: The state's parameters beyond the fields (what has no control).
EXTRAS = ("base", "tuning_base", "more_outages")

_Fields = param.parameterized_class(
    "SessionFields", {f.name: from_field(f) for f in FIELDS.values()}, bases=param.Parameterized)


class SessionState(_Fields):
    """The values one session runs on (see the module docstring); the lab's by default."""

    base = param.ClassSelector(
        class_=inscore.Scenario, default=inscore.Scenario(), instantiate=False,
        doc="The scenario whose fields without a control (x0, P0, ...) a run keeps (load(), a link).")
    tuning_base = param.ClassSelector(
        class_=inscore.Tuning, default=inscore.Tuning(), instantiate=False,
        doc="The filter's own Q, R, P0 and x0 (load(), a link's Q and R); the scales are fields.")
    more_outages = param.Parameter(default=(), doc=(
        "The outage windows after the first, ((start, end), ...) in s (load(), a link)."))

    def __init__(self, **params):
        super().__init__(**params)
        self.lock = threading.RLock()

    # ------------------------------------------------------------------ readers
    def _read(self) -> tuple[dict[str, Any], inscore.Scenario, inscore.Tuning]:
        values = {k: getattr(self, k) for k in URL_PARAMS}
        values["more_outages"] = self.more_outages
        return values, self.base, self.tuning_base

    def snapshot(self, wait: bool = True) -> tuple[dict[str, Any], inscore.Scenario, inscore.Tuning]:
        """``(values, base, tuning_base)``: the inputs of a run (:func:`app.page.results.compute`),
        taken at once. ``wait=False`` (a reader on the document's thread): while a writer holds
        the lock, the values as they are (that writer's change brings its own run, which shows
        them again)."""
        if self.lock.acquire(blocking=wait):
            try:
                return self._read()
            finally:
                self.lock.release()
        return self._read()

    def values(self, wait: bool = True) -> dict[str, Any]:
        """Every field's value, with ``more_outages`` (see :meth:`snapshot` for ``wait``)."""
        return self.snapshot(wait)[0]

    def query(self, wait: bool = True) -> dict[str, str]:
        """The URL query of the values (:func:`app.page.urlstate.url_query`; ``wait``: as
        :meth:`snapshot`)."""
        return url_query(*self.snapshot(wait))

    # ------------------------------------------------------------------ the one writer
    def change(self, values: dict[str, Any] | None = None, *, quiet: bool = False,
               **extras: Any) -> dict[str, Any]:
        """Set field ``values`` (validated) with the grade rule, and any of :data:`EXTRAS`,
        in one update; only what differs is set. ``quiet``: the watchers are not told (a
        caller that runs and shows the result itself). Returns what changed."""
        unknown = set(extras) - set(EXTRAS)
        if unknown:
            raise TypeError(f"not a parameter of the session: {sorted(unknown)}")
        with self.lock:
            new = with_grades(self.values(), values) if values else {}
            new.update(extras)
            changed = {k: v for k, v in new.items() if getattr(self, k) != v}
            if changed:
                with discard_events(self) if quiet else contextlib.nullcontext():
                    self.param.update(changed)
            return changed

    def reset(self) -> dict[str, Any]:
        """The lab's values, the extras emptied ("Lab values"); returns what changed."""
        defaults = {k: self.param[k].default for k in URL_PARAMS}
        return self.change(defaults, base=inscore.Scenario(), tuning_base=inscore.Tuning(), more_outages=())

    def load(self, scenario: inscore.Scenario, tuning: inscore.Tuning | None = None) -> list[str]:
        """Every value from an engine ``scenario`` and ``tuning`` (the Explore tab): the fields
        with a control, and the rest kept as :data:`EXTRAS`; the compare mode becomes the direct
        filter. Values outside the dashboard's ranges are left as they were; returns one
        sentence for each."""
        tuning = inscore.Tuning() if tuning is None else tuning
        sc = scenario
        fields = {n: getattr(sc, n) for n, f in FIELDS.items() if f.target == "scenario"}
        fields.update(q_scale=tuning.q_scale, r_scale=tuning.r_scale, p0_scale=tuning.p0_scale,
                      outage=bool(sc.outages))
        own = tuning.Q is not None or tuning.R is not None
        fields["tuning"] = "mistuned" if (tuning.q_scale != 1 or tuning.r_scale != 1 or own) else "matched"
        if sc.outages:
            fields["outage_window"] = tuple(sc.outages[0])
        new, errors = {}, []
        for k, v in fields.items():
            try:
                new[k] = coerce(k, v)
            except InscoreValueError as exc:
                errors.append(str(exc))
        with self.lock:
            if self.mode == "compare":
                new["mode"] = "direct"
            self.change(new, base=sc, more_outages=tuple(sc.outages[1:]),
                        tuning_base=inscore.Tuning(Q=tuning.Q, R=tuning.R, P0=tuning.P0, x0=tuning.x0))
        return errors
