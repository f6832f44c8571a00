"""The server's compute: one setting sizes it, and each session's runs are latest-wins.

:func:`compute_threads` is the one number: the cores this process may use for engine work,
``min(os.cpu_count(), --num-threads)`` (``inscore dashboard --num-threads``; 0: every core).
The engine runs and tab builds of all sessions share :func:`run_pool` of that many threads,
and the Explore tab runs at most that many sweeps at once (:func:`sweep_slots`). Both are made
on first use; :func:`configure` (the serve command, a test) sets the number and remakes them.

The sessions' own callbacks (Panel's processing of a change from the page, the drawing of a
run) run on the event loop, one at a time: the server runs Panel without a thread pool.

:class:`LatestWins` runs one session's jobs off the event loop: at most one in flight; a job
asked for while one runs replaces any waiting one (the values changed again), and a result
overtaken by a newer request is not delivered; the delivery runs on the event loop, with the
document locked (:func:`on_loop`), where Bokeh models may change.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from .activity import note_activity

__all__ = ["LatestWins", "compute_threads", "configure", "on_loop", "pool_size", "run_pool", "sweep_slots"]

log = logging.getLogger(__name__)

_lock = threading.Lock()
_pool: ThreadPoolExecutor | None = None
_slots: threading.BoundedSemaphore | None = None
_size = 0
_requested = 0  # the last configure()'s nthreads (--num-threads); 0: every core


def compute_threads(nthreads: int | None = None) -> int:
    """Threads for engine work: the core count, limited by ``nthreads`` (default: the number
    :func:`configure` was last given, the serve command's ``--num-threads``; 0: no limit)."""
    cores = os.cpu_count() or 1
    if nthreads is None:
        nthreads = _requested
    return max(1, min(cores, nthreads)) if nthreads else cores


def configure(nthreads: int | None = None) -> int:
    """(Re)size the run pool and the sweep slots from :func:`compute_threads` (``nthreads``:
    the serve command's ``--num-threads``, kept for later calls; None: the last one given);
    returns the size. A running pool finishes its jobs; new jobs go to the new one."""
    global _pool, _slots, _size, _requested
    if nthreads is not None:
        _requested = nthreads
    n = compute_threads(nthreads)
    with _lock:
        old = _pool
        _pool = ThreadPoolExecutor(max_workers=n, thread_name_prefix="inscore-run")
        _slots = threading.BoundedSemaphore(n)
        _size = n
    if old is not None:
        old.shutdown(wait=False)
    return n


def run_pool() -> ThreadPoolExecutor:
    """The thread pool every session's engine runs share (made on first use)."""
    if _pool is None:
        configure()
    return _pool


def sweep_slots() -> threading.BoundedSemaphore:
    """The server-wide limit of Explore sweeps running at once (one thread each)."""
    if _slots is None:
        configure()
    return _slots


def on_loop(doc, fn: Callable[[], None]) -> None:
    """Run ``fn()`` on the event loop with ``doc`` locked, next (``doc.add_next_tick_callback``).

    A coroutine function, since Bokeh 3.10 runs a plain function given to a locked callback on a
    worker thread (``asyncio.to_thread``) and only a coroutine on the loop; Bokeh 3.9 runs both
    on the loop. Raises what ``add_next_tick_callback`` raises (a closed session)."""

    async def callback() -> None:
        fn()

    doc.add_next_tick_callback(callback)


def pool_size() -> int:
    """The size :func:`configure` chose (after first use)."""
    run_pool()
    return _size


class LatestWins:
    """One session's runs: ``work(job)`` on :func:`run_pool`, ``deliver(result)`` on the
    event loop (:func:`on_loop`), and only for the newest request.

    ``doc``: the session's Bokeh document (``None``: run and deliver at once, on the
    caller's thread -- a test, or a page built outside a server). Counters: ``requested``,
    ``delivered``, ``skipped`` (overtaken results and requests replaced before they ran).
    """

    def __init__(self, doc, work: Callable[[Any], Any], deliver: Callable[[Any], None]):
        self.doc = doc
        self._work = work
        self._deliver = deliver
        self._lock = threading.Lock()
        self._gen = 0          # generation of the newest request
        self._waiting = None   # (gen, job) asked for while one ran
        self.running = False
        self.delivered = 0
        self.skipped = 0

    @property
    def generation(self) -> int:
        """The generation of the newest request."""
        return self._gen

    def request(self, job: Any, sync: bool = False) -> None:
        """Ask for ``job`` (a snapshot of the values); ``sync``: run it now on this thread.
        A request off the thread (a student's change) is activity
        (:func:`app.server.activity.note_activity`)."""
        if not sync and self.doc is not None:
            note_activity()
        with self._lock:
            self._gen += 1
            gen = self._gen
            if sync or self.doc is None:
                pass
            elif self.running:
                if self._waiting is not None:
                    self.skipped += 1
                self._waiting = (gen, job)
                return
            else:
                self.running = True
        if sync or self.doc is None:
            self._finish(gen, self._work(job))
            return
        run_pool().submit(self._run, gen, job)

    def _run(self, gen: int, job: Any) -> None:
        """Worker thread: do the job, then run the newest waiting one or hand the result over."""
        try:
            result = self._work(job)
        except BaseException:  # work() reports its own errors; never lose the running flag
            log.exception("scheduler: a job failed")
            result = None
        with self._lock:
            nxt = self._waiting
            self._waiting = None
            if nxt is None:
                self.running = False
        if nxt is not None:
            self.skipped += 1  # overtaken: not delivered
            run_pool().submit(self._run, *nxt)
            return
        try:
            on_loop(self.doc, lambda: self._finish(gen, result))
        except Exception:  # the session has closed
            log.debug("scheduler: the session is gone", exc_info=True)

    def _finish(self, gen: int, result: Any) -> None:
        """Document thread: deliver ``result`` unless a newer request came in meanwhile."""
        with self._lock:
            if gen != self._gen and self.delivered:
                self.skipped += 1
                return
        self.delivered += 1
        self._deliver(result)
