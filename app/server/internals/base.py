"""What every part of :mod:`app.server.internals` shares: the versions it was read against and the
error it raises when an internal is gone."""

from __future__ import annotations

__all__ = ["CHECKED_AGAINST", "InternalsChanged"]

#: The library versions every internal of :mod:`app.server.internals` was read against (``pip show``),
#: and is tested on.
CHECKED_AGAINST = {"bokeh": "3.9.2", "panel": "1.9.6", "tornado": "6.6.2"}


class InternalsChanged(RuntimeError):
    """A private attribute :mod:`app.server.internals` relies on is gone: the library changed."""

    def __init__(self, what: str):
        versions = ", ".join(f"{k} {v}" for k, v in CHECKED_AGAINST.items())
        super().__init__(f"{what} (app/server/internals/ was checked against {versions}; read the new "
                         "version's source and update app/server/internals/)")
