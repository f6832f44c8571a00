"""The interpreter's exit, for a server process that ends with ``os._exit``. Part of
:mod:`app.server.internals`."""

from __future__ import annotations

from .base import InternalsChanged

__all__ = ["check", "run_exit_functions"]


def run_exit_functions() -> None:
    """Run the functions registered with :mod:`atexit` now, last registered first; they are
    then unregistered, so the interpreter's own exit does not run them again.

    A process that leaves by ``os._exit`` (which skips them) runs them first this way: the
    :mod:`atexit` module has no public function for it.

    Internal: CPython's ``atexit._run_exitfuncs``.
    """
    import atexit

    run = getattr(atexit, "_run_exitfuncs", None)
    if not callable(run):
        raise InternalsChanged("atexit._run_exitfuncs is gone")
    run()


def check() -> None:
    """Raise :class:`InternalsChanged` if ``atexit._run_exitfuncs`` is gone."""
    import atexit

    if not callable(getattr(atexit, "_run_exitfuncs", None)):
        raise InternalsChanged("atexit._run_exitfuncs is gone")
