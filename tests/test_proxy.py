"""Who the client is behind a trusted reverse proxy, and whether it came over HTTPS
(:mod:`app.server.proxy`); the settings that name the proxies and the password's plain-HTTP
rule; the router's page admission per forwarded client address. No server; about 1 s."""

from __future__ import annotations

import html
import socket

import pytest
from support.workers import FakeWorker

from app.server import proxy as P
from app.server import router as R
from app.server import serve
from app.server.login import refusal_page

NGINX = "127.0.0.1"
TRUSTED = P.TrustedProxies("127.0.0.1,::1,172.16.0.0/12")


def test_trusted_proxies_parse_addresses_and_networks():
    t = P.TrustedProxies(" 10.1.2.3 , 172.16.0.0/12,::1,")
    assert "10.1.2.3" in t and "172.20.0.5" in t and "::1" in t
    assert "10.1.2.4" not in t and "192.168.0.1" not in t and "not an address" not in t
    assert "::ffff:172.20.0.5" in t  # an IPv4-mapped peer of a dual-stack socket
    assert str(t) == "10.1.2.3,172.16.0.0/12,::1"
    assert not P.TrustedProxies("") and not P.TrustedProxies(" , ")
    with pytest.raises(ValueError, match="'nginx' is neither an IP address nor a network"):
        P.TrustedProxies("127.0.0.1,nginx")


def test_headers_of_a_raw_head_and_of_a_mapping_agree():
    head = (b"GET / HTTP/1.1\r\nHost: x\r\nX-Forwarded-For: 1.1.1.1\r\nx-forwarded-for: 2.2.2.2\r\n"
            b"X-Real-IP:  3.3.3.3 \r\n\r\nbody: no")
    got = P.head_headers(head)
    assert got["x-forwarded-for"] == "1.1.1.1,2.2.2.2" and got["x-real-ip"] == "3.3.3.3"
    assert "body" not in got
    assert P.lower_headers({"X-Real-IP": "3.3.3.3", "X-Forwarded-For": ["1.1.1.1", "2.2.2.2"]}) == {
        "x-real-ip": "3.3.3.3", "x-forwarded-for": "1.1.1.1,2.2.2.2"}


@pytest.mark.parametrize("peer, headers, expected", [
    # no forwarding: the peer
    (NGINX, {}, "127.0.0.1"),
    ("10.0.0.9", {"x-forwarded-for": "10.0.0.1"}, "10.0.0.9"),  # an untrusted peer's header is ignored
    ("::ffff:10.0.0.9", {"x-real-ip": "10.0.0.1"}, "10.0.0.9"),
    # nginx: $proxy_add_x_forwarded_for appends its own peer; a forged left part is skipped
    (NGINX, {"x-forwarded-for": "6.6.6.6, 198.51.100.7", "x-real-ip": "198.51.100.7"}, "198.51.100.7"),
    # a chain of trusted proxies: the nearest address that is not one
    (NGINX, {"x-forwarded-for": "198.51.100.7, 172.18.0.3"}, "198.51.100.7"),
    (NGINX, {"x-forwarded-for": "172.18.0.3"}, "172.18.0.3"),  # only proxies: the farthest
    (NGINX, {"x-forwarded-for": "bad value, 198.51.100.7"}, "198.51.100.7"),
    (NGINX, {"x-forwarded-for": "198.51.100.7, evil with spaces"}, "127.0.0.1"),  # stops at a non-address
    (NGINX, {"x-real-ip": "198.51.100.8"}, "198.51.100.8"),
    # X-Real-IP (nginx's own peer) first: a student inside a trusted range cannot push a forged entry
    (NGINX, {"x-forwarded-for": "6.6.6.6, 172.18.0.9", "x-real-ip": "172.18.0.9"}, "6.6.6.6"),
    (NGINX, {"x-forwarded-for": "6.6.6.6, 10.1.2.3", "x-real-ip": "10.1.2.3"}, "10.1.2.3"),
    (NGINX, {"x-real-ip": "a b c"}, "127.0.0.1"),
    (NGINX, {"x-forwarded-for": "[2001:db8::1]:443"}, "2001:db8::1"),
    (NGINX, {"x-forwarded-for": "198.51.100.7:5555"}, "198.51.100.7"),
])
def test_client_address(peer, headers, expected):
    assert P.client_address(peer, headers, TRUSTED) == expected


def test_client_address_without_trusted_proxies_is_the_peer():
    assert P.client_address(NGINX, {"x-forwarded-for": "198.51.100.7"}, P.TrustedProxies()) == NGINX


@pytest.mark.parametrize("peer, protocol, headers, expected", [
    (NGINX, "http", {"x-forwarded-proto": "https"}, True),
    (NGINX, "http", {"x-forwarded-proto": "HTTPS"}, True),
    (NGINX, "http", {"x-forwarded-proto": "http"}, False),
    (NGINX, "http", {"x-forwarded-proto": "https, http"}, False),  # the nearest proxy saw http
    (NGINX, "http", {}, False),
    ("10.0.0.9", "http", {"x-forwarded-proto": "https"}, False),  # forged by an untrusted peer
    ("10.0.0.9", "https", {}, True),  # the server's own TLS
])
def test_is_encrypted(peer, protocol, headers, expected):
    assert P.is_encrypted(peer, protocol, headers, TRUSTED) is expected


@pytest.mark.parametrize("mode, peer, headers, trusted, expected", [
    ("loopback", "127.0.0.1", {}, P.TrustedProxies(), True),  # a browser on this machine
    ("loopback", "::1", {}, P.TrustedProxies(), True),
    ("loopback", "192.0.2.5", {}, P.TrustedProxies(), False),  # a student on the network
    ("loopback", "127.0.0.1", {"x-forwarded-for": "192.0.2.5"}, P.TrustedProxies(), False),  # a local relay
    ("loopback", "127.0.0.1", {"x-forwarded-proto": "http"}, P.TrustedProxies(), False),
    ("loopback", "127.0.0.1", {"x-forwarded-for": "192.0.2.5", "x-forwarded-proto": "http"}, TRUSTED, False),
    ("loopback", "127.0.0.1", {"x-forwarded-for": "127.0.0.1", "x-forwarded-proto": "http"}, TRUSTED, True),
    ("loopback", "127.0.0.1", {"x-forwarded-for": "192.0.2.5", "x-forwarded-proto": "https"}, TRUSTED, True),
    ("loopback", "192.0.2.5", {"x-forwarded-proto": "https"}, TRUSTED, False),  # forged
    ("refuse", "127.0.0.1", {}, P.TrustedProxies(), False),
    ("refuse", "127.0.0.1", {"x-forwarded-proto": "https"}, TRUSTED, True),
    ("allow", "192.0.2.5", {}, P.TrustedProxies(), True),
])
def test_password_allowed(mode, peer, headers, trusted, expected):
    assert P.password_allowed(mode, peer, "http", headers, trusted) is expected


def test_refusal_page_escapes_the_host_and_names_https():
    page = refusal_page("class.example.org", "/ins")
    assert "open https://class.example.org/ins/ or ask the teacher" in page
    assert 'name="viewport"' in page and '<html lang="en">' in page
    bad = refusal_page('"><script>alert(1)</script>')
    assert "<script>" not in bad and "open this page's address with https://" in html.unescape(bad)


# -- the settings ---------------------------------------------------------------------------------

def test_settings_default_to_no_trusted_proxy_and_loopback_plain_http():
    s = serve.resolve_settings([], env={})
    assert not s.trusted_proxy and s.plain_http_password == "loopback"
    env = {"INSCORE_TRUSTED_PROXY": "10.0.0.0/8", "INSCORE_PLAIN_HTTP_PASSWORD": "Refuse"}
    s = serve.resolve_settings(["--trusted-proxy", "127.0.0.1"], env=env)
    assert str(s.trusted_proxy) == "127.0.0.1" and s.plain_http_password == "refuse"


@pytest.mark.parametrize("argv, words", [
    (["--trusted-proxy", "nginx"], ["trusted-proxy", "'nginx' is neither an IP address"]),
    (["--plain-http-password", "yes"], ["plain-http-password", "loopback, refuse, allow"]),
])
def test_bad_proxy_settings_name_the_setting(argv, words):
    with pytest.raises(serve.SettingsError) as e:
        serve.resolve_settings(argv, env={})
    for w in words:
        assert w in str(e.value)


# -- the router's admission per forwarded client address ------------------------------------------

@pytest.fixture
def router():
    r = R.Router("127.0.0.1", 0, 2, ["true"], trusted=P.TrustedProxies("127.0.0.1"))
    r.workers = [FakeWorker(0), FakeWorker(1)]
    yield r
    r.listener.close()


def _page_via(r: R.Router, peer: str, forwarded: str | None) -> socket.socket:
    """A page request from TCP peer ``peer``, forwarding client ``forwarded`` (as nginx does)."""
    head = b"GET / HTTP/1.1\r\nHost: x\r\n"
    if forwarded:
        head += f"X-Real-IP: {forwarded}\r\nX-Forwarded-For: {forwarded}\r\n".encode()
    head += b"\r\n"
    client, conn = socket.socketpair()
    client.send(head)
    conn.setblocking(False)
    r._track(conn, peer)
    r._peek(conn)
    return client


def test_the_router_admits_pages_per_forwarded_client(router):
    import collections

    def slots():
        return collections.Counter(slot.addr for w in router.workers for slot in w.building)

    for _ in range(6):
        _page_via(router, NGINX, "198.51.100.1")  # one student opens six tabs through the proxy
    assert slots() == {"198.51.100.1": R.PAGES_PER_WORKER}  # a new address: one worker's places
    assert router.n_held == 4 and list(router.held) == ["198.51.100.1"]
    _page_via(router, NGINX, "198.51.100.2")  # another student, same proxy: not behind the first
    _page_via(router, "10.0.0.9", "198.51.100.2")  # a forged header from an untrusted peer: its own
    assert slots() == {"198.51.100.1": 2, "198.51.100.2": 1, "10.0.0.9": 1}
    assert router.n_held == 4 and list(router.held) == ["198.51.100.1"]
    assert router.pending == {}  # (the connections' own limits are per peer, and these are done)
