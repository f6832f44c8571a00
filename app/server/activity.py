"""The server's activity clock: when a student last asked for a run or a new page, in this
process or in any worker of the same server.

:mod:`app.server.pool` builds its prepared pages only while the whole server is quiet, not
while another worker serves a student on the same cores. The workers of one server
(:mod:`app.server.router`) share the clock through an 8-byte file that the router makes with
:func:`create_shared_file` and unlinks at once (nothing is left behind, even after a SIGKILL):
the workers inherit its descriptor, named ``/dev/fd/N`` in :data:`ACTIVITY_FILE_ENV`, and map
it. The time is ``time.monotonic()``, which is system-wide on Linux. A single process (no
router) keeps its own clock. No Panel or Bokeh here.
"""

from __future__ import annotations

import logging
import mmap
import os
import struct
import tempfile
import threading
import time

__all__ = ["ACTIVITY_FILE_ENV", "create_shared_file", "last_activity", "note_activity"]

log = logging.getLogger(__name__)

#: Environment variable naming the workers' shared activity file (set by the router).
ACTIVITY_FILE_ENV = "INSCORE_ACTIVITY_FILE"

#: When a session of this process last asked for a run (``time.monotonic()``).
_ACTIVITY = [0.0]
_shared: list = []  # [the workers' shared activity map, or None], once looked up
_shared_lock = threading.Lock()


def create_shared_file() -> int:
    """Make the workers' shared activity file and name it in :data:`ACTIVITY_FILE_ENV` of this
    process's environment (the workers inherit both); returns its descriptor, which the caller
    closes when the server stops and passes to each worker (``pass_fds``).

    The file is unlinked at once and lives only as the open descriptor (``/dev/fd/N``): nothing
    is left in ``/dev/shm``, even after a SIGKILL.
    """
    shm = "/dev/shm" if os.path.isdir("/dev/shm") else None
    fd, path = tempfile.mkstemp(prefix="inscore-activity-", dir=shm)
    os.unlink(path)
    os.write(fd, bytes(8))
    os.environ[ACTIVITY_FILE_ENV] = f"/dev/fd/{fd}"
    return fd


def _shared_activity() -> mmap.mmap | None:
    """The 8-byte activity file all workers of one server map, or None (a single process)."""
    if not _shared:
        with _shared_lock:
            if not _shared:
                mm = None
                path = os.environ.get(ACTIVITY_FILE_ENV)
                if path:
                    try:
                        with open(path, "r+b") as f:
                            mm = mmap.mmap(f.fileno(), 8)
                    except (OSError, ValueError):
                        log.warning("dashboard: no shared activity file %s; each worker judges its own", path)
                _shared.append(mm)
    return _shared[0]


def note_activity() -> None:
    """A student's run or a new page, now: this process's and (with several workers) the
    whole server's last activity."""
    now = time.monotonic()
    _ACTIVITY[0] = now
    mm = _shared_activity()
    if mm is not None:
        struct.pack_into("d", mm, 0, now)


def last_activity() -> float:
    """``time.monotonic()`` of the last run a session asked for or the last new page, in this
    process or any other worker of the same server (0: none)."""
    mm = _shared_activity()
    other = struct.unpack_from("d", mm, 0)[0] if mm is not None else 0.0
    return max(_ACTIVITY[0], other)
