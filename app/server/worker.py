"""The worker side of :mod:`app.server.router`: a worker is a complete ``inscore dashboard`` server
started by the router with ``--worker-fd FD``, one end of an ``AF_UNIX``/``SOCK_SEQPACKET``
socket pair. Over it the worker reports ``r`` (ready), ``s <session id> <address>`` (a session
was created for a client at that address, before its page is written), ``g <address>``/``p
<address>`` (a page request from that address was answered with the page / without it), ``d
<address> <session id>`` (a page was shown: ``document_ready``), ``k <count>`` (its prepared pages
ready now, :mod:`app.server.pool`), and receives the client
connections the router hands over (``socket.send_fds``) with ``[address, port, once]``: a
connection marked ``once`` (all but websocket upgrades) serves one request, without keep-alive,
so that every request, a page's above all, comes through the router, which admits pages
(:mod:`app.server.router`). The address a worker reports is the client's as the router sees it
(:func:`app.server.proxy.client_address`): the connection's peer, or the client a peer named by
``--trusted-proxy`` forwards.
"""

from __future__ import annotations

import copy
import json
import socket

from .proxy import TrustedProxies, client_address, lower_headers

__all__ = ["page_log_function", "report_sessions", "serve_handed_connections", "worker_channel"]


def worker_channel(fd: int) -> socket.socket:
    """The worker's end of its socket pair to the router (file descriptor ``fd``)."""
    return socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET, fileno=fd)


def _client(request, trusted: TrustedProxies) -> bytes:
    """The client's address of ``request`` (Tornado's, or Bokeh's proxy of it) as the router
    sees it, for a report."""
    peer = str(getattr(request, "remote_ip", None) or "")
    headers = getattr(request, "headers", None) or {}
    who = client_address(peer, lower_headers(headers), trusted) if trusted else peer
    return who.encode("ascii", "replace")


def report_sessions(fd: int, trusted: TrustedProxies | None = None) -> socket.socket:
    """A worker's socket pair to the router: it reports each new session (before its page is
    written) so that the session's websocket is handed to this process; the client's address
    is the one a proxy in ``trusted`` forwards, if any."""
    import panel as pn

    chan = worker_channel(fd)

    def send(msg: bytes) -> None:
        try:
            chan.send(msg)
        except OSError:  # the router is gone; the loop stops on its own (serve_handed_connections)
            pass

    def report(session_context):  # Panel runs it with the new session's document as curdoc
        sid = session_context.id.encode("ascii")
        address = _client(session_context.request, trusted)
        send(b"s " + sid + b" " + address)
        pn.state.onload(lambda: send(b"d " + address + b" " + sid))  # runs on the page's document_ready

    pn.state.on_session_created(report)
    from .pool import on_ready_change

    on_ready_change(lambda ready: send(b"k %d" % ready))
    return chan


def page_log_function(chan: socket.socket, prefix: str = "", trusted: TrustedProxies | None = None):
    """Tornado's ``log_function`` setting for a worker: logs each request as Tornado does and
    reports each page request's answer with the client's address (the one a proxy in
    ``trusted`` forwards, if any): ``g`` (the page was sent) or ``p`` (a redirect, an error:
    that page's place in the router is free at once)."""
    import logging

    from tornado.log import access_log

    page = prefix + "/"

    def log_function(handler) -> None:
        status, req = handler.get_status(), handler.request
        if req.method == "GET" and req.path == page:
            try:
                who = _client(req, trusted)
                chan.send((b"g " if status == 200 else b"p ") + who)
            except OSError:
                pass
        level = logging.INFO if status < 400 else logging.WARNING if status < 500 else logging.ERROR
        access_log.log(level, "%d %s %s (%s) %.2fms", status, req.method, req.uri, req.remote_ip,
                       1000.0 * req.request_time())

    return log_function


def serve_handed_connections(server, chan: socket.socket) -> None:
    """Serve the connections the router hands over on the Bokeh ``server``'s own Tornado
    ``HTTPServer`` (so every setting applies); stop the server's loop when the router is gone.
    Then report ``r`` (ready) to the router."""
    from tornado.ioloop import IOLoop
    from tornado.iostream import IOStream

    from .internals import http_server

    http = http_server(server)
    # One request per handed-over connection but a websocket's (Tornado would answer its upgrade
    # "Connection: close"): a kept-alive one would bring its next requests, a page's too,
    # straight here, past the router's admission and limits. A connection keeps the parameters
    # it was started with.
    kept_alive = http.conn_params
    once = copy.copy(kept_alive)
    once.no_keep_alive = True

    def on_message(fd, events):
        try:
            msg, fds, _flags, _addr = socket.recv_fds(chan, 4096, 8)
        except BlockingIOError:
            return
        except OSError:
            msg, fds = b"", []
        if not msg and not fds:  # the router exited: so does this worker
            server.io_loop.remove_handler(fd)
            server.io_loop.stop()
            return
        info = json.loads(msg or b'["", 0]')
        address = tuple(info[:2])
        for conn_fd in fds:
            sock = socket.socket(fileno=conn_fd)
            sock.setblocking(False)
            http.conn_params = once if len(info) > 2 and info[2] else kept_alive
            try:
                http.handle_stream(IOStream(sock, max_buffer_size=http.max_buffer_size), address)
            finally:
                http.conn_params = kept_alive

    # The socket stays blocking: it is read only when the loop says it is readable, and a
    # session's report must not be dropped.
    server.io_loop.add_handler(chan.fileno(), on_message, IOLoop.READ)
    chan.send(b"r")
