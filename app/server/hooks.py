"""The serve command's test hooks: ``/inscore-metrics`` (``--metrics``) and the engine fault
hook (``INSCORE_FAULT_FILE``). Both are off unless asked for; see :mod:`app.server.serve`."""

from __future__ import annotations

import contextlib
import gc
import json
import os
import sys

__all__ = ["install_fault_hook", "metrics_handler", "metrics_snapshot"]


def metrics_snapshot(server=None, documents: bool = True) -> dict:
    """Counts for the memory tests: open sessions, live Bokeh documents, resident memory, pid,
    the prepared pages (:func:`app.server.pool.stats`), the memory budget's ``memory``
    (:meth:`inscore.caches.MemoryBudget.snapshot`), and ``stranded_patches_sent``
    (:data:`app.server.internals.STRANDED_SENT`: patches Panel had left unsent, sent).

    ``documents`` counts every :class:`bokeh.document.Document` still alive in the process
    after a garbage collection, but the prepared pages waiting for a session, so it catches
    documents that a closed session left behind. That count is the costly part: it waits for
    a prepared page under way, then a full garbage collection and a walk of every object hold
    the event loop (for most of a second with the prepared pages, a stall the open sessions'
    changes would count as their own). ``documents=False`` leaves it out (no ``documents``
    key): the cheap snapshot, for polling. The full snapshot also hands the allocator's free
    pages back to the system (glibc's ``malloc_trim``) before it reads the resident memory, so
    that ``rss_bytes`` counts live memory, not the arenas' slack, which varies from run to run
    by more than a memory test's margin.
    """
    from bokeh.document import Document

    pool = sys.modules.get("app.server.pool")
    if documents:
        with pool.no_building() if pool is not None else contextlib.nullcontext():
            if gc.get_freeze_count():
                pool.collect_all()  # (the frozen objects too: pool.collect_all)
            else:
                gc.collect()
            prepared = pool.stats() if pool is not None else {}
            # type(), not isinstance(): a dead weakref proxy among the objects raises on isinstance
            live = sum(1 for o in gc.get_objects() if issubclass(type(o), Document))
            count = live - prepared.get("ready", 0)
            _trim_heap()
    else:
        prepared = pool.stats() if pool is not None else {}
    sessions = len(server.get_sessions()) if server is not None else 0
    try:
        import psutil

        rss = psutil.Process().memory_info().rss
    except ImportError:  # psutil is a test extra; fall back on /proc
        with open("/proc/self/statm") as f:
            rss = int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    from inscore.caches import MEMORY

    from .internals import STRANDED_SENT

    out = {"sessions": sessions, "rss_bytes": rss, "pid": os.getpid(), "prepared": prepared,
           "stranded_patches_sent": STRANDED_SENT[0], "memory": MEMORY.snapshot()}
    if documents:
        out["documents"] = count
    return out



def _trim_heap() -> None:
    """glibc's ``malloc_trim(0)``: free memory of every arena back to the system (nothing where
    the C library is not glibc)."""
    import ctypes
    import ctypes.util

    with contextlib.suppress(OSError, AttributeError, TypeError):
        ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim(0)


def metrics_handler(server_ref: list):
    """The Tornado handler of ``/inscore-metrics`` (``server_ref[0]`` is the Bokeh server);
    ``?documents=0`` answers the cheap snapshot (:func:`metrics_snapshot`), any other value
    or none the full one."""
    from tornado.web import RequestHandler

    class MetricsHandler(RequestHandler):
        def get(self):
            documents = self.get_argument("documents", "1") != "0"
            self.set_header("Content-Type", "application/json")
            self.set_header("Cache-Control", "no-store")
            self.write(json.dumps(metrics_snapshot(server_ref[0] if server_ref else None, documents)))

    return MetricsHandler


def install_fault_hook(path: str) -> None:
    """Test hook (``INSCORE_FAULT_FILE=PATH``): while the file PATH exists, the engine's
    :func:`inscore.simulate` and :func:`inscore.run_filter` raise ``RuntimeError``, as an
    engine bug would. Installed before the dashboard is imported, so both ``import inscore``
    and ``from inscore import simulate`` see it. Never set it in production."""
    import functools

    import inscore

    for name in ("simulate", "run_filter", "run_monte_carlo"):
        original = getattr(inscore, name)
        if getattr(original, "_inscore_fault_hook", False):
            continue

        @functools.wraps(original)
        def faulty(*args, _original=original, _name=name, **kwargs):
            if os.path.exists(path):
                raise RuntimeError(f"injected engine fault in inscore.{_name} ({path} exists)")
            return _original(*args, **kwargs)

        faulty._inscore_fault_hook = True
        setattr(inscore, name, faulty)
