"""The inscore dashboard (Panel + Bokeh), in four layers, each importing only the ones before it:

1. :mod:`app.server` -- the class server: settings and flags, the router and its workers,
   prepared pages, compression, the compute pool, the per-session hooks, and
   :mod:`app.server.internals` (the only place a library's private name appears);
2. :mod:`app.figures` -- the Bokeh figures: their specs, the run figures, downsampling;
3. :mod:`app.views` -- the tabs, one module each (Explore a package), and what they share;
4. :mod:`app.page` -- one session's page: :class:`~app.page.dashboard.Dashboard`, the sidebar,
   the URL, the runs, the layout.

:mod:`app.dashboard` is the composition root that serves (4)'s page with (1)'s server
(``inscore dashboard``, ``python -m app``, ``panel serve app/dashboard.py``).

``from app import Dashboard, create_app`` works (e.g. in a notebook); the names are loaded on
first use, so ``import app`` alone (the serve command's ``--help``, the router) loads no Panel.
"""

from __future__ import annotations

__all__ = ["Dashboard", "create_app"]


def __getattr__(name: str):
    """``Dashboard`` and ``create_app`` of :mod:`app.page.dashboard`, imported on first use."""
    if name in __all__:
        from app.page import dashboard

        return getattr(dashboard, name)
    raise AttributeError(f"module 'app' has no attribute {name!r}")
