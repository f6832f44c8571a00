"""The class password over HTTPS only, behind a trusted proxy: the login page is refused over
plain HTTP with one sentence, shown (and its form taken) on a request a trusted proxy received
over HTTPS, and a forged ``X-Forwarded-Proto`` from an untrusted peer is refused. One
one-process server on loopback (``--trusted-proxy 127.0.0.1``); the untrusted peer is
127.0.0.2. About 10 s."""

from __future__ import annotations

import http.client
import urllib.parse

import pytest
from support.client import BokehClient, run
from support.server import ONE_PROCESS, ServerProcess, form_request

PASSWORD = "lab2-class"
SECRET = "s3cret-for-tests-only-0123456789abcdef"
STUDENT = "198.51.100.7"
SENTENCE = b"This server asks for the class password, but this connection is not encrypted"


@pytest.fixture(scope="module")
def server():
    env = {"INSCORE_PASSWORD": PASSWORD, "BOKEH_SECRET_KEY": SECRET, "INSCORE_TRUSTED_PROXY": "127.0.0.1"}
    with ServerProcess(*ONE_PROCESS, env=env) as s:
        yield s


def request(server: ServerProcess, method: str, path: str, headers: dict | None = None,
            body: dict | None = None, source: str = "127.0.0.1") -> tuple[int, dict, bytes]:
    """One request from ``source`` (a loopback address): (status, headers, body); no redirect followed."""
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=30, source_address=(source, 0))
    try:
        status, location, cookies, data = form_request(conn, method, path, headers, body)
        return status, {"location": location, "cookies": cookies}, data
    finally:
        conn.close()


def via_proxy(proto: str) -> dict:
    """The headers nginx (deploy/nginx.conf) adds for a student at :data:`STUDENT`."""
    return {"X-Forwarded-For": STUDENT, "X-Real-IP": STUDENT, "X-Forwarded-Proto": proto,
            "Host": "class.example.org"}


def test_the_page_over_plain_http_through_the_proxy_gets_the_sentence(server):
    status, meta, _ = request(server, "GET", "/", via_proxy("http"))
    assert status == 302 and "/login" in meta["location"]  # no cookie: to the login page
    status, _, body = request(server, "GET", urllib.parse.urljoin("/", meta["location"]), via_proxy("http"))
    assert status == 403 and SENTENCE in body
    assert b"open https://class.example.org/ or ask the teacher" in body
    assert b"<form" not in body and b"password\"" not in body  # no login form
    status, meta, body = request(server, "POST", "/login", via_proxy("http"),
                                 {"username": "s", "password": PASSWORD})
    assert status == 403 and SENTENCE in body and "user" not in meta["cookies"]  # the form is not taken
    assert "refused the login page to 198.51.100.7 through 127.0.0.1 over plain HTTP" in server.log()


def test_a_forged_forwarded_proto_from_an_untrusted_peer_is_refused(server):
    forged = {"X-Forwarded-Proto": "https", "X-Forwarded-For": STUDENT}
    status, _, body = request(server, "GET", "/login", forged, source="127.0.0.2")
    assert status == 403 and SENTENCE in body
    status, meta, _ = request(server, "POST", "/login", forged, {"username": "s", "password": PASSWORD},
                              source="127.0.0.2")
    assert status == 403 and "user" not in meta["cookies"]


def test_the_login_over_https_at_the_trusted_proxy_opens_the_page(server):
    status, _, body = request(server, "GET", "/login", via_proxy("https"))
    assert status == 200 and b"password" in body.lower() and SENTENCE not in body
    form = {"username": "s", "password": PASSWORD}
    status, meta, _ = request(server, "POST", "/login", via_proxy("https"), form)
    assert status == 302 and "user" in meta["cookies"]
    import panel.auth

    if hasattr(panel.auth, "cookie_options"):  # Panel sets its login cookies Secure on an https request
        assert meta["cookies"]["user"]["secure"]
    cookies = {k: v.value for k, v in meta["cookies"].items()}

    async def go():
        async with BokehClient(server.url, cookies=cookies) as c:
            await c.pull()
            return len(c.models)
    assert run(go(), 60) > 0


def test_a_browser_on_this_machine_may_log_in_over_plain_http(server):
    status, _, body = request(server, "GET", "/login")  # --plain-http-password loopback (the default)
    assert status == 200 and SENTENCE not in body
