"""A stand-in for the router's worker process, for tests of :mod:`app.server.router` without
processes: a socket pair in place of the worker's channel, a process that never ends."""

from __future__ import annotations

import socket

__all__ = ["FakeWorker"]


class _Proc:
    pid = 0

    def poll(self):
        return None


class FakeWorker:
    """What the router reads of a worker: its index, its channel (the router's end of a socket
    pair; ``peer`` is the worker's), its process, whether it is ready and its prepared pages."""

    def __init__(self, index: int):
        self.index = index
        self.chan, self.peer = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self.chan.setblocking(False)
        self.proc = _Proc()
        self.ready = True
        self.building: list = []
        self.prepared = 0

    def handed(self) -> int:
        """Connections handed to this worker so far (read and closed)."""
        n = 0
        self.peer.setblocking(False)
        while True:
            try:
                _, fds, _, _ = socket.recv_fds(self.peer, 4096, 8)
            except BlockingIOError:
                return n
            for fd in fds:
                socket.socket(fileno=fd).close()
                n += 1
