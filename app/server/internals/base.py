"""What every part of :mod:`app.server.internals` shares: the versions each patch was verified
against, the gate that applies a patch only on those versions, and the error raised when an
internal is gone."""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, version

__all__ = ["CHECKED_AGAINST", "DISABLE_ENV", "TESTED", "InternalsChanged", "apply_patch", "installed",
           "patch_enabled", "verified"]

log = logging.getLogger("app.server.internals")

#: The versions of the libraries CI tests: those ``constraints/py3.11.txt`` and
#: ``constraints/py3.13.txt`` hold (``constraints/py3.12.txt`` holds the 3.13 ones).
TESTED = {"bokeh": ("3.9.2", "3.10.2"), "panel": ("1.9.6", "1.10.2"), "tornado": ("6.6.2",)}

_BOTH = {"bokeh": TESTED["bokeh"], "panel": TESTED["panel"]}

#: Each patch of a library's behaviour (by name) and the library versions it was read against
#: and tested on: it is applied only when every library named has one of its versions
#: installed (:func:`apply_patch`). ``docs/internals.md`` gives each one's reason.
CHECKED_AGAINST: dict[str, dict[str, tuple[str, ...]]] = {
    # sessions.py
    "tracebacks": {"bokeh": TESTED["bokeh"]},
    "pull_connects": {"bokeh": ("3.9.2",), "panel": ("1.9.6",)},  # Panel 1.10 does it itself
    "stranded_writes": {"panel": TESTED["panel"]},
    # pages.py
    "prepared_pages": dict(_BOTH),
    "json_ahead": {"bokeh": TESTED["bokeh"]},
    "css_once": {"panel": TESTED["panel"]},
    # properties.py
    "set_values_only": {"bokeh": TESTED["bokeh"]},
    "class_answers": {"bokeh": ("3.9.2",)},  # Bokeh 3.10 keeps two of its three answers per class
    # bokehjs.js (in the browser)
    "bokehjs.stylesheet": {"bokeh": TESTED["bokeh"]},
    "bokehjs.layout": {"bokeh": TESTED["bokeh"]},
    "bokehjs.css_values": {"bokeh": TESTED["bokeh"]},
    "bokehjs.tex": {"bokeh": TESTED["bokeh"]},
}

#: The environment variable that switches named patches off (comma-separated names of
#: :data:`CHECKED_AGAINST`, or ``all``): for ``benchmarks/page_cost.py``'s with/without figures.
DISABLE_ENV = "INSCORE_INTERNALS_OFF"

_said: set[str] = set()


def installed(lib: str) -> str | None:
    """The installed version of distribution ``lib`` (None: not installed)."""
    try:
        return version(lib)
    except PackageNotFoundError:
        return None


def verified(name: str) -> bool:
    """Whether patch ``name`` was verified against every installed library it touches."""
    return all(installed(lib) in versions for lib, versions in CHECKED_AGAINST[name].items())


def _disabled() -> set[str]:
    return {n.strip() for n in os.environ.get(DISABLE_ENV, "").split(",") if n.strip()}


def _skip(name: str, why: str) -> None:
    if name not in _said:  # one line per patch and process
        _said.add(name)
        log.warning("inscore: internals patch %r not applied: %s; the page works without it", name, why)


def patch_enabled(name: str) -> bool:
    """Whether patch ``name`` applies here: verified on the installed versions
    (:func:`verified`) and not switched off by :data:`DISABLE_ENV`; otherwise logs one line
    (once per process) and answers False."""
    if name not in CHECKED_AGAINST:
        raise KeyError(f"not a patch of app.server.internals: {name!r}")
    off = _disabled()
    if name in off or "all" in off:
        _skip(name, f"switched off by {DISABLE_ENV}")
        return False
    if not verified(name):
        have = ", ".join(f"{lib} {installed(lib)}" for lib in CHECKED_AGAINST[name])
        checked = "; ".join(f"{lib} {' or '.join(v)}" for lib, v in CHECKED_AGAINST[name].items())
        _skip(name, f"it was verified against {checked}; installed: {have}")
        return False
    return True


def apply_patch(name: str, install: Callable[[], object]) -> bool:
    """Run ``install()`` (a patch's installer) if patch ``name`` applies here
    (:func:`patch_enabled`); an :class:`InternalsChanged` it raises is logged in one line and
    the patch skipped. Returns whether it was applied."""
    if not patch_enabled(name):
        return False
    try:
        install()
    except InternalsChanged as exc:
        _skip(name, str(exc))
        return False
    return True


class InternalsChanged(RuntimeError):
    """A private attribute :mod:`app.server.internals` relies on is gone: the library changed."""

    def __init__(self, what: str):
        versions = ", ".join(f"{k} {' / '.join(v)}" for k, v in TESTED.items())
        super().__init__(f"{what} (app/server/internals/ was checked against {versions}; read the new "
                         "version's source and update app/server/internals/)")
