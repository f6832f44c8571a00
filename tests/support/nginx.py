"""Debian's real nginx with the repository's ``deploy/nginx.conf``, in front of test servers on
loopback (tests/test_deploy_nginx.py), and a browser-equivalent client over HTTPS.

:func:`render_config` rewrites the repository's config for a test: its upstream's replicas
(``server inscore:5006 resolve`` and Docker's resolver) become the test's backends, its ports
80 and 443 the test's, its certificate a throwaway one. Each rewrite must match exactly the
line it expects, so a config that changed shape fails here instead of being tested half.
:class:`NginxProcess` runs nginx as the current user under a temporary prefix (``daemon
off``, its own pid file, logs and temp paths), with an access log that names each request's
route cookie and the upstream that served it, and stops it by its PID. :func:`self_signed`
makes the certificate with ``deploy/self-signed-cert.sh``. :class:`TlsClient` is
:class:`support.client.BokehClient` over HTTPS with cookies kept like a browser's: the route
cookie nginx sets, and the login's.
"""

from __future__ import annotations

import asyncio
import getpass
import http.client
import os
import re
import shutil
import signal
import socket
import ssl
import subprocess
import time
import urllib.parse
from dataclasses import dataclass
from pathlib import Path

import websockets

from support.client import BokehClient, ProtocolError, page_token
from support.server import ROOT, form_request

__all__ = ["NGINX_HINT", "AccessLine", "NginxProcess", "TlsClient", "find_nginx", "https_request",
           "render_config", "self_signed"]

CONF = ROOT / "deploy" / "nginx.conf"
NGINX_HINT = ("nginx not found (looked on PATH and at /usr/sbin/nginx): `bash scripts/install.sh --test` "
              "installs Debian's (apt-get install -y nginx)")
#: The access log's format: route, upstream(s), method, path, status (one request a line).
LOG_FORMAT = "'$inscore_route|$upstream_addr|$request_method|$uri|$status'"


def find_nginx() -> str:
    """The nginx executable; ``FileNotFoundError`` with :data:`NGINX_HINT` if there is none."""
    found = shutil.which("nginx") or ("/usr/sbin/nginx" if os.access("/usr/sbin/nginx", os.X_OK) else None)
    if not found:
        raise FileNotFoundError(NGINX_HINT)
    return found


def self_signed(directory: Path, host: str = "localhost") -> tuple[Path, Path]:
    """(certificate, key) for ``host``, localhost and 127.0.0.1, made by deploy/self-signed-cert.sh."""
    subprocess.run(["bash", str(ROOT / "deploy" / "self-signed-cert.sh"), host, str(directory)],
                   check=True, capture_output=True, timeout=60)
    return directory / "fullchain.pem", directory / "privkey.pem"


def _sub(text: str, pattern: str, repl: str, count: int = 1) -> str:
    new, n = re.subn(pattern, repl, text, flags=re.M)
    if n != count:
        raise AssertionError(f"deploy/nginx.conf: expected {count} line(s) matching {pattern!r}, found {n}")
    return new


def render_config(backends: list[int] | None, http_port: int, https_port: int, cert: Path, key: Path,
                  acme: Path) -> str:
    """deploy/nginx.conf with the test's backends (ports on 127.0.0.1; None: the upstream as
    shipped), ports, certificate and ACME directory."""
    text = CONF.read_text()
    if backends is not None:
        text = _sub(text, r"^    resolver 127\.0\.0\.11 .*;\n", "")
        text = _sub(text, r"^    server inscore:5006 resolve;\n",
                    "".join(f"    server 127.0.0.1:{p};\n" for p in backends))
    text = _sub(text, r"^    listen 80;$", f"    listen 127.0.0.1:{http_port};")
    text = _sub(text, r"^    listen 443 ssl;$", f"    listen 127.0.0.1:{https_port} ssl;")
    text = _sub(text, r"^    ssl_certificate     /etc/nginx/certs/fullchain\.pem;$",
                f"    ssl_certificate {cert};")
    text = _sub(text, r"^    ssl_certificate_key /etc/nginx/certs/privkey\.pem;$",
                f"    ssl_certificate_key {key};")
    text = _sub(text, r"return 301 https://\$host\$request_uri;",
                f"return 301 https://$host:{https_port}$request_uri;")
    return _sub(text, r"root /var/www/acme;", f"root {acme};")


@dataclass
class AccessLine:
    """One request in the test's access log."""

    route: str
    upstream: str
    method: str
    path: str
    status: int


class NginxProcess:
    """nginx with ``server_conf`` (a rendered deploy/nginx.conf) under the temporary ``prefix``;
    a context manager. Started in the foreground (``daemon off``) as the current user, stopped
    by its PID (SIGQUIT: finish the open requests, then SIGKILL after 10 s)."""

    def __init__(self, server_conf: str, prefix: Path, ports: tuple[int, ...]):
        self.nginx = find_nginx()
        self.prefix, self.ports = prefix, ports
        self.conf = prefix / "nginx.conf"
        self.error_log, self.access_log = prefix / "error.log", prefix / "access.log"
        for d in ("tmp/body", "tmp/proxy", "tmp/fastcgi", "tmp/uwsgi", "tmp/scgi"):
            (prefix / d).mkdir(parents=True, exist_ok=True)
        (prefix / "inscore.conf").write_text(server_conf)
        user = f"user {getpass.getuser()};\n" if os.geteuid() == 0 else ""  # workers stay this user
        self.conf.write_text(
            f"{user}worker_processes 1;\npid {prefix}/nginx.pid;\nerror_log {self.error_log} warn;\n"
            "events { worker_connections 4096; }\n"
            "http {\n"
            f"    log_format route {LOG_FORMAT};\n"
            f"    access_log {self.access_log} route;\n"
            f"    client_body_temp_path {prefix}/tmp/body;\n    proxy_temp_path {prefix}/tmp/proxy;\n"
            f"    fastcgi_temp_path {prefix}/tmp/fastcgi;\n    uwsgi_temp_path {prefix}/tmp/uwsgi;\n"
            f"    scgi_temp_path {prefix}/tmp/scgi;\n"
            f"    include {prefix}/inscore.conf;\n"
            "}\n")
        self.proc: subprocess.Popen | None = None

    def _argv(self, *extra: str) -> list[str]:
        return [self.nginx, "-p", f"{self.prefix}/", "-e", str(self.error_log), "-c", str(self.conf), *extra]

    def test_config(self) -> subprocess.CompletedProcess:
        """``nginx -t`` of this configuration (returncode, stderr)."""
        return subprocess.run(self._argv("-t"), capture_output=True, text=True, timeout=30)

    def start(self, timeout: float = 20.0) -> NginxProcess:
        """Start nginx and wait (bounded) until it listens on every port."""
        self.proc = subprocess.Popen(self._argv("-g", "daemon off;"), stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"nginx exited with {self.proc.returncode}: {self.proc.stderr.read()!r}\n"
                                   f"{self.log()}")
            try:
                for port in self.ports:
                    socket.create_connection(("127.0.0.1", port), timeout=1).close()
                return self
            except OSError:
                time.sleep(0.1)
        self.stop()
        raise RuntimeError(f"nginx did not listen on {self.ports} in {timeout} s:\n{self.log()}")

    def stop(self) -> None:
        """Stop nginx by its PID (SIGQUIT, SIGKILL after 10 s)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGQUIT)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        if self.proc is not None and self.proc.stderr is not None:
            self.proc.stderr.close()

    def log(self) -> str:
        """nginx's error log so far."""
        try:
            return self.error_log.read_text(errors="replace")
        except OSError:
            return ""

    def requests(self) -> list[AccessLine]:
        """The access log so far (nginx writes each line when its request ends)."""
        out = []
        for line in self.access_log.read_text().splitlines():
            route, upstream, method, path, status = line.split("|")
            out.append(AccessLine(route, upstream, method, path, int(status)))
        return out

    def __enter__(self) -> NginxProcess:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def https_request(base_url: str, context: ssl.SSLContext, method: str, path: str, cookies: dict,
                  form: dict | None = None, timeout: float = 30.0) -> tuple[int, str, bytes]:
    """One request over HTTPS with ``cookies`` (updated in place from the answer's Set-Cookie, as
    a browser keeps them); (status, Location, body). No redirect is followed."""
    u = urllib.parse.urlsplit(base_url)
    conn = http.client.HTTPSConnection(u.hostname, u.port, context=context, timeout=timeout)
    try:
        headers = {"Cookie": "; ".join(f"{k}={v}" for k, v in cookies.items())} if cookies else {}
        status, location, jar, body = form_request(conn, method, path, headers, form)
        for name, morsel in jar.items():
            if morsel.value:
                cookies[name] = morsel.value
            else:
                cookies.pop(name, None)
        return status, location, body
    finally:
        conn.close()


class TlsClient(BokehClient):
    """:class:`support.client.BokehClient` over HTTPS (``wss://``) with ``context``; it logs in with
    ``password`` (if given) as a browser does (the page, its redirect to the login, the form)
    and keeps every cookie the answers set (:attr:`cookies`: nginx's route cookie among them)."""

    def __init__(self, base_url: str, context: ssl.SSLContext, password: str | None = None, **kw):
        super().__init__(base_url, **kw)
        self.context, self.password = context, password
        self.base_path = urllib.parse.urlsplit(self.base_url).path

    def _get_page(self) -> str:
        status, location, body = https_request(self.base_url, self.context, "GET", self.base_path,
                                               self.cookies, timeout=self.timeout)
        if status == 302 and self.password is not None and "login" in location:
            login = urllib.parse.urljoin(self.base_path, location)
            status, _, _ = https_request(self.base_url, self.context, "POST", login, self.cookies,
                                         {"username": "student", "password": self.password}, self.timeout)
            if status != 302 or "user" not in self.cookies:
                raise ProtocolError(f"login -> {status}, cookies {sorted(self.cookies)}")
            status, location, body = https_request(self.base_url, self.context, "GET", self.base_path,
                                                   self.cookies, timeout=self.timeout)
        if status != 200:
            raise ProtocolError(f"GET {self.base_url} -> {status} {location}")
        return page_token(body)

    async def fetch_token(self) -> str:
        """Log in if asked to, GET the page and read its token."""
        return await asyncio.to_thread(self._get_page)

    async def connect(self) -> TlsClient:
        """Fetch the token (unless given), open the websocket over TLS and wait for the ACK."""
        if self.token is None:
            self.token = await self.fetch_token()
        ws_url = self.base_url.replace("https", "wss", 1) + "ws"
        headers = {"Cookie": "; ".join(f"{k}={v}" for k, v in self.cookies.items())} if self.cookies else None
        self.ws = await asyncio.wait_for(websockets.connect(
            ws_url, subprotocols=["bokeh", self.token], origin=self.origin, additional_headers=headers,
            max_size=64 * 2**20, open_timeout=self.timeout, ping_interval=None, ssl=self.context),
            self.timeout)
        self._reader = asyncio.create_task(self._read_loop())
        await self.wait_for(lambda m: m.msgtype == "ACK", since=0)
        return self
