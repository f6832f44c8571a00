"""The composition root: the class server of :mod:`app.server` serving the page of
:mod:`app.page`.

- ``inscore dashboard [FLAGS]`` (the ``inscore.commands`` entry point) and ``python -m app
  [FLAGS]`` (:mod:`app.__main__`; the router starts its workers so) call :func:`main`: the
  server with every setting of :mod:`app.server.serve`, one session's page made by
  :func:`app.page.dashboard.create_app`.
- ``panel serve app/dashboard.py`` serves the same page through Panel's own server: the full
  dashboard with the same fixes of Bokeh and Panel, without the class server's parts (no
  router, no prepared pages, no compression, Panel's defaults for the settings).

Only this module (and :mod:`app`'s lazy names) ties the two together: the server imports
nothing of the page, it is given the page's factory.
"""

from __future__ import annotations

import sys

from app.server import serve

__all__ = ["WORKER_COMMAND", "lab_names", "load_app", "main"]

#: How a worker of the router is started: this same server in a new interpreter.
WORKER_COMMAND = (sys.executable, "-m", "app")


def load_app():
    """The function that makes one session's page: :func:`app.page.dashboard.create_app`
    (imported when a server process is about to serve, not for ``--help`` or
    ``--healthcheck``)."""
    from app.page.dashboard import create_app

    return create_app


def lab_names() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The dashboard's tab titles and figure names, which the lab file's steps are checked
    against at start (:func:`app.views.names.lab_names`: a plain table, no Panel)."""
    from app.views.names import lab_names as names

    return names()


def main(argv: list[str] | None = None) -> int:
    """``inscore dashboard [FLAGS]``: run the server until interrupted; returns the exit code
    (2 for a bad setting or lab file: a step naming a tab or figure the dashboard does not
    have is refused with its line). See :mod:`app.server.serve` for the flags."""
    return serve.main(argv, load_app, WORKER_COMMAND, lab_names=lab_names)


if __name__.startswith("bokeh"):  # pragma: no cover  (panel serve app/dashboard.py)
    serve.prepare_panel()
    serve.session_app(load_app())().servable(title="inscore: INS + Kalman filter")
