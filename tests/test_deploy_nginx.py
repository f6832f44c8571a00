"""The repository's nginx config, on Debian's real nginx, in front of two inscore servers on
loopback: a class of 60 behind one address (all of them 127.0.0.1, as behind a school's NAT)
logs in over HTTPS, opens the page and moves a slider, and every session's page and websocket
land on one backend while the class spreads over both (nginx's route cookie, not the client
address). The backends run as the compose file's replicas do: the class password, nginx as
their trusted proxy, the login page never over plain HTTP. Also: ``nginx -t`` on the config,
plain HTTP redirected to HTTPS, the compose file's replicas and TLS. About 60 s.

Needs Debian's nginx (``bash scripts/install.sh --test`` installs it); without it the test
fails saying so.
"""

from __future__ import annotations

import asyncio
import collections
import http.client
import json
import random
import ssl
import subprocess
import time

import pytest
import yaml
from support.client import run
from support.nginx import (
    NGINX_HINT,
    NginxProcess,
    TlsClient,
    find_nginx,
    https_request,
    render_config,
    self_signed,
)
from support.server import ROOT, ServerProcess, free_port, http_get

from benchmarks.load import StudentLog, move_sliders

pytestmark = pytest.mark.slow

PASSWORD = "lab2-class"
SECRET = "s3cret-for-tests-only-0123456789abcdef"
STUDENTS = 60


@pytest.fixture(scope="module")
def tls(tmp_path_factory):
    d = tmp_path_factory.mktemp("tls")
    cert, key = self_signed(d / "certs")
    return cert, key, ssl.create_default_context(cafile=str(cert))


@pytest.fixture(scope="module")
def stack(tmp_path_factory, tls):
    """nginx (HTTP and HTTPS ports) in front of two one-process backends."""
    try:
        find_nginx()
    except FileNotFoundError:
        pytest.fail(NGINX_HINT)
    cert, key, _ = tls
    http_port, https_port = free_port(), free_port()
    env = {"INSCORE_PASSWORD": PASSWORD, "BOKEH_SECRET_KEY": SECRET, "INSCORE_TRUSTED_PROXY": "127.0.0.1",
           "INSCORE_PLAIN_HTTP_PASSWORD": "refuse",
           "INSCORE_ALLOW_WEBSOCKET_ORIGIN": f"127.0.0.1:{https_port}"}
    backends = [ServerProcess("--num-procs", "1", env=env, prepared=4) for _ in range(2)]
    try:
        for b in backends:
            b.start()
        prefix = tmp_path_factory.mktemp("nginx")
        (prefix / "acme").mkdir()
        conf = render_config([b.port for b in backends], http_port, https_port, cert, key, prefix / "acme")
        nginx = NginxProcess(conf, prefix, (http_port, https_port))
        checked = nginx.test_config()
        assert checked.returncode == 0, checked.stderr
        with nginx:
            yield {"nginx": nginx, "backends": backends, "http": http_port,
                   "url": f"https://127.0.0.1:{https_port}/", "checked": checked}
    finally:
        for b in backends:
            b.stop()


def test_nginx_accepts_the_config(stack):
    assert "syntax is ok" in stack["checked"].stderr and "test is successful" in stack["checked"].stderr


def test_plain_http_is_redirected_to_https_but_the_health_check(stack):
    assert http_get(f"http://127.0.0.1:{stack['http']}/liveness")[0] == 200
    conn = http.client.HTTPConnection("127.0.0.1", stack["http"], timeout=10)
    try:
        conn.request("GET", "/?x=1")
        r = conn.getresponse()
        assert r.status == 301 and r.headers["Location"] == stack["url"] + "?x=1"
    finally:
        conn.close()


def test_the_backends_refuse_the_password_over_plain_http(stack):
    b = stack["backends"][0]
    status, body = http_get(b.url + "login")  # plain HTTP, straight to the backend (not through nginx)
    assert status == 403 and b"this connection is not encrypted" in body


def test_a_class_behind_one_address_spreads_over_the_backends_and_each_session_stays_on_one(stack, tls):
    _, _, context = tls
    url, nginx, backends = stack["url"], stack["nginx"], stack["backends"]
    log = StudentLog()

    async def go():
        sem = asyncio.Semaphore(8)

        async def student(i: int):
            c = TlsClient(url, context, password=PASSWORD, timeout=60)
            async with sem:
                t0 = time.perf_counter()
                try:
                    await c.connect()
                    await c.pull()
                except Exception as e:  # counted: the class must have none
                    log.errors.append(f"student {i}: {e!r}"[:300])
                    await c.close()
                    return None
                log.connect.append(time.perf_counter() - t0)
            return c

        clients = await asyncio.gather(*(student(i) for i in range(STUDENTS)))
        live = [c for c in clients if c is not None]
        counts = [b.read_metrics(documents=False)["sessions"] for b in backends]  # every session still open
        try:
            await asyncio.gather(*(move_sliders(c, random.Random(i), 1, (0.0, 0.5), log, timeout=30)
                                   for i, c in enumerate(live)))
            for c in live:
                c.check_no_traceback()
        finally:
            await asyncio.gather(*(c.close() for c in live))
        return live, counts

    t0 = time.perf_counter()
    clients, counts = run(go(), 240)
    wall = time.perf_counter() - t0
    print(f"\n{STUDENTS} students through nginx (TLS, login): {wall:.1f} s; sessions per backend {counts}; "
          f"connect p50 {sorted(log.connect)[len(log.connect) // 2]:.2f} s; changes {len(log.latencies)}")
    assert log.errors == [] and len(clients) == STUDENTS and len(log.latencies) == STUDENTS
    # One session per student in all (a websocket on the other backend would have made another
    # there), spread over both backends although every student comes from the same address.
    assert sum(counts) == STUDENTS, counts
    assert min(counts) >= STUDENTS // 6, counts
    # Each student's requests (the login, the page, the websocket) carried one route cookie, and
    # nginx sent every request of that route to one backend.
    deadline = time.monotonic() + 10
    while True:  # nginx writes a websocket's line when it closes
        lines = nginx.requests()
        routes = {c.cookies["inscore_route"] for c in clients}
        upgrades = {ln.route for ln in lines if ln.path == "/ws" and ln.status == 101}
        if routes <= upgrades or time.monotonic() > deadline:
            break
        time.sleep(0.2)
    assert len(routes) == STUDENTS and routes <= upgrades
    upstreams = collections.defaultdict(set)
    for ln in lines:
        if ln.route in routes:
            upstreams[ln.route].add(ln.upstream)
    assert all(len(u) == 1 for u in upstreams.values()), {r: u for r, u in upstreams.items() if len(u) > 1}
    per_backend = collections.Counter(next(iter(u)) for u in upstreams.values())
    assert sorted(per_backend.values()) == sorted(counts), (per_backend, counts)


def test_a_forged_or_missing_route_cookie_gets_a_new_one(stack, tls):
    _, _, context = tls
    cookies = {"inscore_route": "not-a-route"}
    https_request(stack["url"], context, "GET", "/liveness", cookies)
    assert len(cookies["inscore_route"]) == 32 and cookies["inscore_route"] != "not-a-route"
    kept = dict(cookies)
    https_request(stack["url"], context, "GET", "/liveness", cookies)
    assert cookies == kept  # a well-formed one is kept (no new Set-Cookie)


# -- the compose file: replicas behind nginx, TLS -------------------------------------------------

def test_the_compose_file_scales_the_server_behind_nginx_with_tls():
    compose = yaml.safe_load((ROOT / "deploy" / "docker-compose.yml").read_text())
    inscore, proxy = compose["services"]["inscore"], compose["services"]["proxy"]
    assert "container_name" not in inscore and "ports" not in inscore  # --scale needs both absent
    assert set(proxy["ports"]) == {"80:80", "443:443"}
    assert "./certs:/etc/nginx/certs:ro" in proxy["volumes"]
    major, minor, patch = (int(x) for x in (proxy["image"].split(":")[1].split("-")[0] + ".0").split(".")[:3])
    assert (major, minor, patch) >= (1, 27, 3), proxy["image"]  # `resolve` in an open-source upstream
    env = inscore["environment"]
    subnet = compose["networks"]["inscore"]["ipam"]["config"][0]["subnet"]
    assert env["INSCORE_TRUSTED_PROXY"] == subnet and env["INSCORE_PLAIN_HTTP_PASSWORD"] == "refuse"
    assert inscore["networks"] == proxy["networks"] == ["inscore"]


def test_the_shipped_upstream_needs_nginx_1_27_3(tmp_path, tls):
    """The config as shipped (``server inscore:5006 resolve``) is for nginx >= 1.27.3; an older
    nginx, such as Debian 12's, refuses it naming the directive, and takes it with the servers
    listed instead (the test above; docs/deploy.md says so)."""
    try:
        nginx = find_nginx()
    except FileNotFoundError:
        pytest.fail(NGINX_HINT)
    version = subprocess.run([nginx, "-v"], capture_output=True, text=True).stderr.strip()
    cert, key, _ = tls
    conf = render_config(None, free_port(), free_port(), cert, key, tmp_path)
    checked = NginxProcess(conf, tmp_path, ()).test_config()
    numbers = tuple(int(x) for x in version.split("/")[-1].split(".")[:3])
    print(json.dumps({"nginx": version, "shipped upstream accepted": checked.returncode == 0}))
    if numbers < (1, 27, 3):
        assert checked.returncode != 0 and "resolve" in checked.stderr, checked.stderr
    else:
        assert checked.returncode == 0, checked.stderr
