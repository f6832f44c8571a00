"""The one way the tests and benchmarks start a server and wait for it: :class:`ServerProcess`.

It starts ``inscore dashboard`` (the command the Docker image's CMD runs; or another
checkout's ``python -m app``, or any command that serves ``/liveness``, such as ``panel
serve``) on a free loopback port, waits (bounded) until ``/liveness`` answers, and stops it
by its PID. Beside it: HTTP helpers (:func:`http_get`, :func:`login_cookies`) and what the
deployment tests read of a running server (its worker processes, which process holds a
connection, a ``docker stop``).
"""

from __future__ import annotations

import http.cookiejar
import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.parse
import urllib.request
import uuid
from collections.abc import Sequence
from http.cookies import SimpleCookie
from pathlib import Path

__all__ = ["INSCORE", "NO_PAGES_AHEAD", "ONE_PROCESS", "ROOT", "ServerProcess", "connection_holder",
           "free_port", "http_get", "login_cookies", "serve_module", "stop_as_docker_does",
           "worker_processes"]

ROOT = Path(__file__).resolve().parents[2]
INSCORE = Path(sys.executable).with_name("inscore")

#: Flags of a test server without pages built ahead (a page built ahead costs about a page's CPU
#: whether or not a session takes it), for a test that does not test the pool.
NO_PAGES_AHEAD = ("--prepared-pages", "0")
#: Flags of a test server for a test of one worker's behaviour (origin checks, compression, bad
#: input, the engine fault, the healthcheck): one process, so no router, and no pages built
#: ahead; it costs a fraction of a default server's start. The router's own paths are tested on
#: servers of the default processes.
ONE_PROCESS = ("--num-procs", "1", *NO_PAGES_AHEAD)

#: Variables of the environment that change a server's security; a test server starts without
#: them unless the test gives them.
_SECURITY_ENV = ("BOKEH_SECRET_KEY", "INSCORE_PASSWORD", "INSCORE_COOKIE_SECRET",
                 "INSCORE_ALLOW_WEBSOCKET_ORIGIN", "BOKEH_SIGN_SESSIONS")


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def form_request(conn, method: str, path: str, headers: dict | None = None,
                 form: dict | None = None) -> tuple[int, str, SimpleCookie, bytes]:
    """One request on ``conn`` (an ``http.client`` connection), ``form`` sent url-encoded; no
    redirect followed: (status, Location, the answer's Set-Cookie, body)."""
    hdrs = dict(headers or {})
    body = None
    if form is not None:
        body = urllib.parse.urlencode(form).encode()
        hdrs["Content-Type"] = "application/x-www-form-urlencoded"
    conn.request(method, path, body=body, headers=hdrs)
    r = conn.getresponse()
    jar = SimpleCookie()
    for value in r.headers.get_all("Set-Cookie") or []:
        jar.load(value)
    return r.status, r.headers.get("Location", ""), jar, r.read()


def http_get(url: str, headers: dict | None = None, timeout: float = 10.0,
             opener: urllib.request.OpenerDirector | None = None) -> tuple[int, bytes]:
    """``GET url``: (status, body), also for error statuses; bounded by ``timeout``."""
    req = urllib.request.Request(url, headers=headers or {})
    try:
        with (opener.open if opener else urllib.request.urlopen)(req, timeout=timeout) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()


def login_cookies(base_url: str, password: str, user: str = "student") -> dict:
    """Log in on Panel's basic-auth page; the cookies a browser would then send."""
    jar = http.cookiejar.CookieJar()
    opener = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(jar))
    data = urllib.parse.urlencode({"username": user, "password": password}).encode()
    with opener.open(urllib.request.Request(base_url.rstrip("/") + "/login", data=data), timeout=10):
        pass
    return {c.name: c.value for c in jar}


def serve_module(repo: Path) -> str:
    """The module that runs checkout ``repo``'s dashboard server: ``app`` (``python -m app``),
    or ``app.server.serve`` in a checkout from before app's packages."""
    return "app" if (Path(repo) / "app" / "__main__.py").exists() else "app.server.serve"


class ServerProcess:
    """A server in a child process on 127.0.0.1; a context manager.

    Parameters
    ----------
    *args : str
        Extra flags of the command.
    env : dict, optional
        Adds to (or, with value ``None``, removes from) the environment; the security settings
        of the caller's environment are removed first.
    port : int, optional
        The port (default: a free one).
    metrics : bool
        Add ``--metrics`` (``/inscore-metrics``, :meth:`read_metrics`).
    startup_timeout : float
        Seconds to wait for ``/liveness``.
    repo : path, optional
        Serve another checkout's ``app`` and ``inscore`` (``python -m app``, or ``python -m
        app.server.serve`` in a checkout from before app's packages, with that directory first
        on ``PYTHONPATH``), e.g. a ``git worktree`` of an older commit for before/after figures.
    prepared : int or None
        The pages each worker keeps built ahead (``INSCORE_PREPARED_PAGES``, unless ``env`` or
        ``--prepared-pages`` says otherwise); ``None``: the server's default. A test server
        keeps 2 by default: an idle server would otherwise build pages nobody opens, taking the
        cores from the test's own clients.
    command : sequence of str, optional
        Another serving command instead of ``inscore dashboard`` (e.g. ``panel serve APP
        --liveness``); it is given ``--port`` and ``--address`` too.

    The server's output goes to a temporary file (:meth:`log`), removed at :meth:`stop` unless
    ``INSCORE_KEEP_TEST_LOGS`` is set. It is stopped by PID: SIGTERM, then SIGKILL after 10 s.
    """

    def __init__(self, *args: str, env: dict | None = None, port: int | None = None,
                 metrics: bool = True, startup_timeout: float = 240.0, repo: Path | str | None = None,
                 prepared: int | None = 2, command: Sequence[str] | None = None):
        self.port = port or free_port()
        self.args = list(args)
        self.repo = Path(repo).resolve() if repo is not None else None
        self.metrics = metrics
        self.command = list(command) if command is not None else None
        self.env = dict(os.environ)
        for k in _SECURITY_ENV:
            self.env.pop(k, None)
        for k, v in (env or {}).items():
            if v is None:
                self.env.pop(k, None)
            else:
                self.env[k] = str(v)
        self.env["PYTHONUNBUFFERED"] = "1"
        if prepared is not None and "--prepared-pages" not in self.args:
            self.env.setdefault("INSCORE_PREPARED_PAGES", str(prepared))
        if self.repo is not None:
            self.env["PYTHONPATH"] = os.pathsep.join([str(self.repo), self.env.get("PYTHONPATH", "")]).rstrip(
                os.pathsep)
        self.startup_timeout = startup_timeout
        self.proc: subprocess.Popen | None = None
        self.log_path = Path(os.environ.get("TMPDIR", "/tmp")) / f"inscore-serve-{uuid.uuid4().hex[:8]}.log"

    @property
    def url(self) -> str:
        """The server's base URL."""
        return f"http://127.0.0.1:{self.port}/"

    def start(self) -> ServerProcess:
        """Start the server and wait (bounded) until ``/liveness`` answers."""
        if self.command is not None:
            serve = self.command
        elif self.repo is None:
            serve = [str(INSCORE), "dashboard"]
        else:
            serve = [sys.executable, "-m", serve_module(self.repo)]
        cmd = [*serve, "--port", str(self.port), "--address", "127.0.0.1", *self.args]
        if self.metrics:
            cmd.append("--metrics")
        self._log = open(self.log_path, "wb")  # closed in stop()
        self.proc = subprocess.Popen(cmd, cwd=self.repo or ROOT, env=self.env, stdout=self._log,
                                     stderr=subprocess.STDOUT)
        deadline = time.monotonic() + self.startup_timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}:\n{self.log()}")
            try:
                if http_get(self.url + "liveness", timeout=2)[0] == 200:
                    return self
            except OSError:
                pass
            time.sleep(0.2)
        self.stop()
        raise RuntimeError(f"server did not answer /liveness in {self.startup_timeout} s:\n{self.log()}")

    def stop(self) -> None:
        """Stop the server by its PID (SIGTERM, then SIGKILL after 10 s)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        if getattr(self, "_log", None) is not None:
            self._log.close()
            self._log = None
            self._kept_log = self.log()  # kept for the test's messages; the file goes
            if not os.environ.get("INSCORE_KEEP_TEST_LOGS"):  # set it to keep the files (debugging)
                self.log_path.unlink(missing_ok=True)

    def log(self) -> str:
        """What the server printed so far (after :meth:`stop`: all it printed)."""
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return getattr(self, "_kept_log", "")

    def alive(self) -> bool:
        """Whether the process still runs."""
        return self.proc is not None and self.proc.poll() is None

    def read_metrics(self, documents: bool = True) -> dict:
        """``/inscore-metrics``: sessions, documents (unless not ``documents``: the cheap
        snapshot, to poll), rss_bytes, prepared pages."""
        status, body = http_get(self.url + "inscore-metrics" + ("" if documents else "?documents=0"))
        assert status == 200, (status, body[:200])
        return json.loads(body)

    def __enter__(self) -> ServerProcess:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def worker_processes(server: ServerProcess) -> list[tuple[int, int]]:
    """(pid, private loopback port) of each worker of a ``--num-procs N`` server (``app.server.router``)."""
    import psutil

    out = []
    for p in psutil.Process(server.proc.pid).children():
        try:
            ports = [c.laddr.port for c in p.net_connections("tcp") if c.status == psutil.CONN_LISTEN]
        except psutil.NoSuchProcess:  # a worker that has just died (the router starts it again)
            continue
        if ports:
            out.append((p.pid, ports[0]))
    return sorted(out)


def stop_as_docker_does(server: ServerProcess) -> int:
    """``docker stop``: SIGTERM, then (not sent here) SIGKILL after its 10 s grace period. Returns
    the exit code, and asserts that the server exited within the grace period and that none of
    its workers (``app.server.router``) is left."""
    import psutil

    workers = [pid for pid, _ in worker_processes(server)]
    server.proc.send_signal(signal.SIGTERM)
    try:
        code = server.proc.wait(10)
    except subprocess.TimeoutExpired:
        raise AssertionError("the server did not exit within docker stop's 10 s after SIGTERM") from None
    assert [pid for pid in workers if psutil.pid_exists(pid)] == [], "workers left after SIGTERM"
    return code


def connection_holder(server: ServerProcess, client) -> int | None:
    """The pid of the server process that holds ``client``'s websocket connection (a
    :class:`support.client.BokehClient`)."""
    import psutil

    local_port = client.ws.local_address[1]
    root = psutil.Process(server.proc.pid)
    for p in [root, *root.children()]:
        if any(c.raddr and c.raddr.port == local_port for c in p.net_connections("tcp")):
            return p.pid
    return None
