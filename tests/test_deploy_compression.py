"""Compression: pages and static files are gzipped for a client that asks, the long cache
headers of static files stay, and the websocket negotiates permessage-deflate; with
``--no-compression`` nothing is; nginx's gzip is on."""

from __future__ import annotations

import gzip
import re

import pytest
from support.client import BokehClient, run
from support.server import ONE_PROCESS, ServerProcess, http_get

pytestmark = pytest.mark.slow

GZ = {"Accept-Encoding": "gzip"}


def _get(url, headers):
    import urllib.request

    with urllib.request.urlopen(urllib.request.Request(url, headers=headers), timeout=30) as r:
        return r.status, dict(r.headers), r.read()


def _static_js(page: bytes) -> str:
    return re.search(rb'src="([^"]*static/js/bokeh\.min\.js[^"]*)"', page).group(1).decode()


@pytest.fixture(scope="module")
def server():
    with ServerProcess(*ONE_PROCESS) as s:  # the worker compresses; the router passes sockets on
        yield s


def test_page_and_static_js_are_gzipped(server):
    status, headers, page = _get(server.url, GZ)
    assert status == 200 and headers.get("Content-Encoding") == "gzip"
    text = gzip.decompress(page)
    assert b'"token"' in text
    js = server.url + _static_js(text).lstrip("./")
    plain_status, plain = http_get(js, headers={"Accept-Encoding": "identity"})
    assert plain_status == 200
    for _ in range(2):  # compressed once, then served from memory: the same bytes
        status, headers, body = _get(js, GZ)
        assert status == 200 and headers.get("Content-Encoding") == "gzip"
        assert gzip.decompress(body) == plain
        assert len(body) < len(plain) / 2
        assert "max-age" in headers.get("Cache-Control", "") and "Accept-Encoding" in headers.get("Vary", "")


def test_websocket_negotiates_permessage_deflate(server):
    async def go():
        async with BokehClient(server.url) as c:
            await c.pull()
            return c.ws.response.headers.get("Sec-WebSocket-Extensions", "")

    assert "permessage-deflate" in run(go(), timeout=120)


def test_no_compression_flag_turns_both_off():
    from app.server import serve

    on = serve.server_kwargs(serve.resolve_settings([], env={}))
    assert on["transforms"] and on["websocket_compression_level"] is not None
    for argv, env in ((["--no-compression"], {}), ([], {"INSCORE_COMPRESSION": "0"})):
        off = serve.server_kwargs(serve.resolve_settings(argv, env=env))
        assert "transforms" not in off and "websocket_compression_level" not in off
        assert "compress_response" not in off


def test_nginx_gzips_text_and_still_forwards_the_websocket():
    from support.server import ROOT

    conf = (ROOT / "deploy" / "nginx.conf").read_text()
    lines = [line.split("#")[0].strip() for line in conf.splitlines()]
    assert "gzip on;" in lines and "gzip_proxied any;" in lines and "gzip_vary on;" in lines
    types = next(line for line in lines if line.startswith("gzip_types")).split()
    for t in ("text/css", "application/javascript", "application/json"):
        assert t in types
    assert "proxy_set_header Upgrade $http_upgrade;" in lines
    assert "proxy_set_header Connection $connection_upgrade;" in lines
    assert "proxy_http_version 1.1;" in lines
