"""Who may open a session: a page from a foreign Origin gets 403 on the websocket; with
``BOKEH_SECRET_KEY`` set a forged (unsigned or re-signed) token is refused; with
``INSCORE_PASSWORD`` set the page needs the login. Loopback only.
"""

from __future__ import annotations

import base64
import json

import pytest
import websockets
from support.client import BokehClient, run
from support.server import NO_PAGES_AHEAD, ONE_PROCESS, ServerProcess, http_get, login_cookies

SECRET = "s3cret-for-tests-only-0123456789abcdef"


def _ws_status(exc: BaseException) -> int | None:
    resp = getattr(exc, "response", None)
    return getattr(resp, "status_code", None)


@pytest.fixture(scope="module")
def open_server():
    with ServerProcess(*ONE_PROCESS) as s:  # the origin check is the worker's
        yield s


@pytest.fixture(scope="module")
def signed_server():
    with ServerProcess(*NO_PAGES_AHEAD, env={"BOKEH_SECRET_KEY": SECRET}) as s:  # the router reads tokens
        yield s


def test_same_origin_connects(open_server):
    async def go():
        async with BokehClient(open_server.url) as c:
            await c.pull()
            return len(c.models)
    assert run(go(), 60) > 0


@pytest.mark.parametrize("origin", ["http://evil.example.com", "http://127.0.0.1:1",
                                    "http://localhost.evil.example.com:5006", "null"])
def test_foreign_origin_gets_403(open_server, origin):
    async def go():
        c = BokehClient(open_server.url, origin=origin)
        with pytest.raises(websockets.InvalidStatus) as e:
            await c.connect()
        return _ws_status(e.value)
    assert run(go(), 60) == 403
    assert open_server.alive()


def _forge(token: str, session_id: str) -> str:
    """The token with its payload's session id replaced (signature kept or dropped)."""
    payload = token.split(".")[0]
    data = json.loads(base64.urlsafe_b64decode(payload + "=" * (-len(payload) % 4)))
    data["session_id"] = session_id
    raw = base64.urlsafe_b64encode(json.dumps(data).encode()).decode().rstrip("=")
    return raw if "." not in token else raw + "." + token.split(".", 1)[1]


def test_signed_server_accepts_its_own_token(signed_server):
    async def go():
        async with BokehClient(signed_server.url) as c:
            await c.pull()
            return c.token
    token = run(go(), 60)
    assert "." in token  # signed: payload.signature


def test_forged_tokens_are_refused_with_a_secret(signed_server):
    from bokeh.util.token import generate_jwt_token, generate_session_id

    async def attempt(token: str):
        c = BokehClient(signed_server.url, token=token)
        try:
            await c.connect()
            await c.pull()
        except (websockets.InvalidStatus, websockets.ConnectionClosed, AssertionError, TimeoutError) as e:
            return type(e).__name__
        finally:
            await c.close()
        return "accepted"

    async def go():
        real = await BokehClient(signed_server.url).fetch_token()
        unsigned = generate_jwt_token(generate_session_id(signed=False), signed=False)
        wrong_key = generate_jwt_token(generate_session_id(secret_key=b"x" * 40, signed=True),
                                       secret_key=b"x" * 40, signed=True)
        swapped = _forge(real, "attacker-chosen-session-id-0123456789abcdef")
        return [await attempt(t) for t in (unsigned, wrong_key, swapped, "garbage")]

    results = run(go(), 90)
    print("forged tokens:", results)
    assert "accepted" not in results, results
    assert signed_server.alive()


def test_signed_server_refuses_a_forged_session_id_in_the_url(signed_server):
    status, _ = http_get(signed_server.url + "?bokeh-session-id=forged-id-0123456789")
    assert status == 403


def test_password_protects_the_page_but_not_liveness():
    password = {"INSCORE_PASSWORD": "lab2-class", "BOKEH_SECRET_KEY": SECRET}
    with ServerProcess(*NO_PAGES_AHEAD, env=password) as s:  # the router's page slots see the login
        status, body = http_get(s.url)
        assert b'"token"' not in body  # the login page, no session
        assert b"password" in body.lower()
        assert http_get(s.url + "liveness")[0] == 200
        assert login_cookies(s.url, "wrong").get("user") is None
        cookies = login_cookies(s.url, "lab2-class")
        assert cookies.get("user")

        async def go():
            async with BokehClient(s.url, cookies=cookies) as c:
                await c.pull()
                return len(c.models)
        assert run(go(), 60) > 0
