"""Pages prepared ahead: a class that opens the link at the same moment gets documents that
were built while the server was idle.

Why: building one dashboard document (the sidebar, the first tab's figures, the first run)
and serializing it for the browser's pull costs the order of a second of one core, nearly all
of it in Bokeh's and Panel's model construction and serialization (``benchmarks/page_cost.py``
prints it). A class opening the link at once would queue for those seconds one after the
other. Most of that work does not depend on who asks: a page on the link's defaults is the
same for everyone. So each server process keeps :data:`DEFAULT_SIZE` such documents
ready, each with its pull's JSON serialized too, and hands one to the next new session:

1. :class:`PreparedApplication` (a Panel ``Application``) starts a builder thread when the
   server loads. The thread builds a document exactly as for a served page (the app's own
   handler, under a placeholder session context without a request, so an empty URL query),
   serializes it once (``Document.to_json``), and queues it. It builds only while no new
   page has been asked for and no session has asked for a run during :data:`QUIET_S` seconds,
   and this process's other threads ran or waited to run for less than :data:`IDLE_CPU` of the
   last :data:`IDLE_PROBE_S` seconds (the pulls and first callbacks of pages taken just before
   are done; read from Linux's per-thread ``schedstat``, so a machine loaded by others does not
   make a busy process look idle), one document at a time, so it does not compete with a class
   that is opening the link or moving sliders (a build under way then finishes).
2. Bokeh's server creates a session's document through the factory installed here
   (:func:`app.server.internals.install_document_factory`): the oldest prepared document, or a new
   empty one when none is left (then the page is built as before, in the request).
3. ``initialize_document`` of a prepared document only *adopts* it for its session: Panel's
   ``init_doc`` claims it for the event loop's thread and records the session, the
   session's URL prefix is set, the
   Panel ``Location`` takes the request's URL (silently: the browser sends its own on load)
   and :meth:`app.page.dashboard.Dashboard.adopt` applies the link's query, as a new page would.
4. The first pull answers with the JSON serialized ahead unless the document has changed
   since (:func:`app.server.internals.serve_json_once`): a link with its own query changes it, and
   is then serialized in the pull as before.

5. The builder also makes the process's full garbage collections, in idle time: once the pool
   is full (and every :data:`COLLECT_EVERY_S` seconds of quiet) it collects everything and
   moves what is alive out of the collector's sight (:func:`collect_all`, ``gc.freeze``), so
   Python's own full collections no longer scan the prepared pages and sessions on the event
   loop while a class opens the link.

A prepared page is the same page: same objects, same callbacks, same data; only the time of
its construction differs. ``--prepared-pages 0`` turns this off.
"""

from __future__ import annotations

import collections
import contextlib
import gc
import logging
import os
import threading
import time
import uuid

from bokeh.document import Document
from panel.io.application import Application
from panel.io.document import init_doc
from panel.io.state import set_curdoc

from . import internals
from .activity import last_activity, note_activity
from .session import dashboard_of

__all__ = ["COLLECT_EVERY_S", "DEFAULT_SIZE", "IDLE_CPU", "IDLE_PROBE_S", "QUIET_S", "PagePool",
           "PreparedApplication", "collect_all", "dashboard_applications", "no_building",
           "on_ready_change", "stats"]

log = logging.getLogger(__name__)

#: Prepared documents kept ready per server process when none is said (the serve command's
#: ``--prepared-pages`` default, ``auto``, sizes it from the memory budget: 20 to 64, each page
#: holding about 5 MiB; :func:`app.server.serve.auto_prepared_pages`).
DEFAULT_SIZE = 20

#: Seconds without a new page and without a student's run before the builder starts: long
#: enough that a class moving sliders every few seconds does not see builds in its short pauses
#: slow its runs down (``benchmarks/deploy_load.py`` measures it).
QUIET_S = 5.0
#: The builder starts a page only when the other threads of this process (the event loop,
#: Panel's callback threads, the engine's) ran or waited for a core for less than this share of
#: the last :data:`IDLE_PROBE_S` seconds.
IDLE_CPU = 0.3
IDLE_PROBE_S = 0.5
#: Least seconds between two of the builder's full collections (:func:`collect_all`).
COLLECT_EVERY_S = 20.0


#: The pools of this process (one per served application).
_POOLS: list = []
#: Functions called with this process's count of ready pages when it changes (any thread).
_READY_LISTENERS: list = []


def on_ready_change(fn) -> None:
    """Call ``fn(ready)`` (from any thread) whenever the count of this process's ready prepared
    pages changes: a page was taken or built (a router's worker reports it, :mod:`app.server.worker`)."""
    _READY_LISTENERS.append(fn)


def _ready_changed() -> None:
    ready = sum(len(p) for p in _POOLS)
    for fn in list(_READY_LISTENERS):
        try:
            fn(ready)
        except Exception:  # a listener's failure never stops a page
            log.exception("dashboard: a prepared-pages listener failed")


def collect_all() -> None:
    """A full garbage collection of every object, then every object still alive moved out of
    the collector's sight (``gc.freeze``). Why: prepared pages and open sessions are millions of
    long-lived objects, and Python's full collections, which scan all of them and find almost
    nothing, grew to a second on the event loop (a class opening the link then waited for it);
    frozen, they are not scanned. The builder calls this when the process is idle (after each
    page it prepares, and every :data:`COLLECT_EVERY_S` seconds of quiet), so the cycles of
    sessions that ended meanwhile are collected then. New objects are collected as usual."""
    gc.unfreeze()
    gc.collect()
    gc.freeze()


@contextlib.contextmanager
def no_building():
    """No prepared page is being built in this process while inside (waits for one under way)."""
    with contextlib.ExitStack() as stack:
        for p in list(_POOLS):
            stack.enter_context(p.building)
        yield


def stats() -> dict:
    """This process's prepared pages: ``size`` kept, ``ready`` now, ``built``, ``taken`` by new sessions and
    ``missed`` (new sessions that found none ready and were built in their request), and of the
    prepared pages' first pulls, ``json_reused`` (the JSON taken ahead) and ``json_fresh``; and
    ``quiet_s``, the seconds of quiet its builder waits for (``--prepare-after``; 0 with no pool)."""
    out = {"size": 0, "ready": 0, "built": 0, "taken": 0, "missed": 0, "json_reused": 0, "json_fresh": 0}
    for p in _POOLS:
        for k in out:
            out[k] += len(p) if k == "ready" else getattr(p, k)
    out["quiet_s"] = max((p.quiet_s for p in _POOLS), default=0.0)
    return out


def _cpu_demand_s(exclude: int) -> float | None:
    """Seconds the threads of this process but the one ``exclude`` (a native thread id) have run
    on a core or waited in the run queue for one (Linux ``/proc/self/task/*/schedstat``), or
    ``None`` without it. A thread waiting for the GIL sleeps, so it does not count twice."""
    try:
        tids = os.listdir("/proc/self/task")
    except OSError:
        return None
    total = 0
    for tid in tids:
        if tid == str(exclude):
            continue
        try:
            with open(f"/proc/self/task/{tid}/schedstat") as f:
                ran, waited = f.read().split()[:2]
            total += int(ran) + int(waited)
        except (OSError, ValueError):  # a thread that ended meanwhile
            continue
    return total / 1e9


class PagePool:
    """Documents built ahead by one thread, taken by new sessions (oldest first).

    ``build()`` returns a ready document (any thread); ``size`` documents are kept ready.
    :meth:`take` never blocks: it returns ``None`` when none is ready. ``freeze``: the builder
    makes the process's full collections in idle time (:func:`collect_all`; a server's pool,
    not a test's).
    """

    def __init__(self, build, size: int, quiet_s: float = QUIET_S, freeze: bool = False):
        self._build = build
        self.size = max(0, int(size))
        self.quiet_s = quiet_s
        self.freeze = freeze
        self._ready: collections.deque = collections.deque()
        self._wake = threading.Event()
        self._stop = threading.Event()
        #: Held while a document is being built. ``gc.get_objects()`` (the metrics' document
        #: count) must not run meanwhile: it can see a tuple the builder is still filling, and
        #: CPython then fails that build ("SystemError: ... bad argument to internal function").
        self.building = threading.Lock()
        self._thread: threading.Thread | None = None
        self.taken = self.missed = self.built = self.json_reused = self.json_fresh = 0
        _POOLS.append(self)

    def pulled(self, reused: bool) -> None:
        """A prepared page's first pull: answered with its JSON taken ahead (``reused``), or
        serialized afresh because the page changed (a link with its own query)."""
        if reused:
            self.json_reused += 1
        else:
            self.json_fresh += 1

    def __len__(self) -> int:
        return len(self._ready)

    def take(self) -> Document | None:
        """The oldest prepared document, or ``None`` (and the builder waits for a quiet moment)."""
        note_activity()  # this builder and the other workers' builders wait for a quiet moment
        try:
            doc = self._ready.popleft()[0]
        except IndexError:
            self.missed += 1
            return None
        self.taken += 1
        self._wake.set()
        _ready_changed()
        return doc

    def start(self) -> None:
        """Start the builder thread (idempotent; nothing with ``size`` 0)."""
        if self.size and self._thread is None:
            self._thread = threading.Thread(target=self._run, name="inscore-prepared-pages", daemon=True)
            self._thread.start()

    def stop(self, timeout: float = 1.0) -> None:
        """Stop the builder: it exits after the document it is building (a daemon thread, so
        a stopping server does not wait for it longer than ``timeout``)."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout)

    def _process_idle(self) -> bool:
        """Whether the other threads of this process wanted a core (ran, or waited in the run
        queue) for less than :data:`IDLE_CPU` of the next :data:`IDLE_PROBE_S` seconds; without
        ``/proc``, whether the process used less than that share of a core."""
        me = threading.get_native_id()
        d0, c0, t0 = _cpu_demand_s(me), time.process_time(), time.monotonic()
        if self._stop.wait(IDLE_PROBE_S):
            return False
        d1, wall = _cpu_demand_s(me), time.monotonic() - t0
        used = d1 - d0 if d0 is not None and d1 is not None else time.process_time() - c0
        return used < IDLE_CPU * wall

    def _quiet(self) -> bool:
        """Whether no new page and no student's change came for ``quiet_s`` and the process is
        idle (waits up to ``quiet_s`` + :data:`IDLE_PROBE_S`)."""
        wait = last_activity() + self.quiet_s - time.monotonic()
        if wait > 0:
            self._stop.wait(wait)
            return False
        return self._process_idle()

    def _run(self) -> None:
        # Not niced: a low-priority thread that holds the GIL when the OS parks it would stall
        # the event loop (priority inversion).
        collected = time.monotonic()
        while not self._stop.is_set():
            if len(self._ready) >= self.size:
                self._wake.wait(5.0)
                self._wake.clear()
                if (self.freeze and gc.get_freeze_count() and time.monotonic() - collected > COLLECT_EVERY_S
                        and self._quiet()):
                    with self.building:  # (the sessions that ended meanwhile)
                        collect_all()
                    collected = time.monotonic()
                continue
            # quiet: no new page and no student's change for quiet_s (a build holds the GIL
            # much of the time, and would slow down the runs of a class moving sliders)
            if not self._quiet():
                continue
            try:
                with self.building:
                    page = self._build()
                    if self.freeze and (len(self._ready) + 1 >= self.size
                                        or time.monotonic() - collected > COLLECT_EVERY_S):
                        collect_all()  # the pages built, and what the sessions left: out of sight,
                        collected = time.monotonic()  # before the pool is seen full
                    self._ready.append(page)
                    del page
                self.built += 1
                _ready_changed()
            except Exception:  # the next page is then built in its request, as without the pool
                log.exception("dashboard: preparing a page failed")
                self._stop.wait(30.0)


class PreparedApplication(Application):
    """Panel's ``Application`` for the dashboard, with :class:`PagePool` documents.

    ``handlers``: those of the application :func:`panel.io.application.build_applications`
    made for the dashboard; ``size``: prepared documents to keep (0: none, plain Panel).
    """

    def __init__(self, *handlers, size: int = DEFAULT_SIZE, quiet_s: float = QUIET_S, **kwargs):
        super().__init__(*handlers, **kwargs)
        self.pool = PagePool(self._prepare, size, quiet_s, freeze=True)
        self._server_context = None
        self._prepared: dict[int, tuple] = {}  # id(doc) -> (doc, placeholder context)

    def on_server_loaded(self, server_context) -> None:
        """Bokeh: the server is up; start preparing pages for it."""
        super().on_server_loaded(server_context)
        # (not on a Bokeh the document factory was not verified on: each page built in its request)
        if self.pool.size and internals.install_document_factory(self.document):
            self._server_context = server_context
            self.pool.start()

    def on_server_unloaded(self, server_context) -> None:
        """Bokeh: the server stops; so does the builder (not waited for: the serve command's
        process exits next, and a page half built is dropped with it)."""
        self.pool.stop(timeout=0.0)
        super().on_server_unloaded(server_context)

    def document(self) -> Document:
        """A new session's document: a prepared one when ready, else a new empty one."""
        doc = self.pool.take()
        return doc if doc is not None else Document()

    def _prepare(self):
        """Builder thread: one document as a served page on an empty query, and its JSON."""
        doc = Document()
        ctx = internals.placeholder_session(doc, self._server_context, f"prepared-{uuid.uuid4().hex}")
        super().initialize_document(doc)  # Panel's: the app's handler, claimed for this thread
        if dashboard_of(doc) is None:  # the app failed (its alert page): never prepare that
            raise RuntimeError("the prepared page has no dashboard")
        internals.patch_css_as_the_page_will(doc)  # else the page's GET changes it: JSON stale
        internals.serve_json_once(doc, doc.to_json(), self.pool.pulled)
        self._prepared[id(doc)] = (doc, ctx)
        return doc, ctx

    def initialize_document(self, doc) -> None:
        """Bokeh: fill a new session's document; a prepared one is adopted instead."""
        entry = self._prepared.pop(id(doc), None)
        if entry is None or entry[0] is not doc:
            super().initialize_document(doc)
            return
        init_doc(doc)  # Panel's per-session start: this thread (the loop's), the session's info
        internals.set_session_prefix(self, doc)
        with set_curdoc(doc):
            dash = dashboard_of(doc)
            dash.adopt(doc.session_context.request)


def dashboard_applications(app, serve_kwargs: dict, size: int = DEFAULT_SIZE,
                           quiet_s: float = QUIET_S) -> dict:
    """``{"/": application}`` for :func:`panel.serve`: the function ``app`` as Panel's own
    ``serve`` builds it, keeping ``size`` prepared pages, built after ``quiet_s`` seconds of
    quiet (``--prepare-after``).

    Like ``panel.serve`` (``get_server``), no ``server_id`` is given to Panel's handler: with
    one, Panel appends every session's document to a per-server list it never shortens (each
    closed session's document then stays in memory; ``tests/test_deploy_memory.py`` checks it).
    """
    from panel.io.application import build_applications

    base = build_applications({"/": app}, title=serve_kwargs.get("title"))["/"]
    return {"/": PreparedApplication(*base.handlers, size=size, quiet_s=quiet_s)}
