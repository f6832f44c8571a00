"""Pages prepared ahead (app/server/pool.py): the pool keeps its size and builds only when no page was
asked for a while; a document's first pull reuses the JSON taken ahead only while nothing has
changed; and on a served process a prepared page is the same page as one built in its request,
for a bare link and for a link with its own query (values, data, alert)."""

from __future__ import annotations

import threading
import time

import pytest
from support.client import BokehClient, run
from support.server import ServerProcess

from app.server import internals
from app.server.pool import PagePool


def _wait(pred, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def test_pool_fills_to_its_size_takes_oldest_first_and_refills():
    made = []

    def build():
        made.append(len(made))
        return (f"doc{made[-1]}", None)

    pool = PagePool(build, size=3, quiet_s=0.05)
    assert pool.take() is None and pool.missed == 1  # nothing ready yet: the page is built in its request
    pool.start()
    try:
        _wait(lambda: len(pool) == 3, 10, "three prepared pages")
        time.sleep(0.2)
        assert len(made) == 3  # never more than its size
        assert [pool.take(), pool.take()] == ["doc0", "doc1"]  # oldest first
        assert pool.taken == 2
        _wait(lambda: len(pool) == 3, 10, "the refill")
        assert made == [0, 1, 2, 3, 4]
    finally:
        pool.stop()


def test_pool_waits_for_a_quiet_moment_before_building():
    built = threading.Event()
    pool = PagePool(lambda: (built.set(), None), size=1, quiet_s=0.5)
    pool.take()  # a page was asked for just now
    pool.start()
    try:
        assert not built.wait(0.3), "built while pages were being asked for"
        assert built.wait(5), "never built after the quiet time"
    finally:
        pool.stop()


def test_pool_waits_while_the_process_is_busy():
    built = threading.Event()
    stop = threading.Event()

    def spin():  # this process uses a whole core (a class's pulls, a run)
        while not stop.is_set():
            sum(range(1000))

    pool = PagePool(lambda: (built.set(), None), size=1, quiet_s=0.0)
    busy = threading.Thread(target=spin, daemon=True)
    busy.start()
    pool.start()
    try:
        assert not built.wait(1.5), "built while the process was busy"
        stop.set()
        busy.join(5)
        assert built.wait(5), "never built once the process was idle"
    finally:
        stop.set()
        pool.stop()


def test_a_run_in_another_worker_of_the_server_is_activity_here(tmp_path):
    """The workers of one server share their last activity (app.server.router makes the file): a
    builder waits while a student moves sliders on another worker of the same cores."""
    import os
    import subprocess
    import sys

    from app.server.activity import ACTIVITY_FILE_ENV

    shared = tmp_path / "activity"
    shared.write_bytes(bytes(8))
    env = {**os.environ, ACTIVITY_FILE_ENV: str(shared)}
    code = "from app.server import activity as s; {}"
    before = time.monotonic()
    subprocess.run([sys.executable, "-c", code.format("s.note_activity()")], env=env, check=True, timeout=60)
    out = subprocess.run([sys.executable, "-c", code.format("print(repr(s.last_activity()))")], env=env,
                         check=True, timeout=60, capture_output=True, text=True).stdout
    assert before <= float(out) <= time.monotonic()  # the other process's note, read here
    alone = subprocess.run([sys.executable, "-c", code.format("print(repr(s.last_activity()))")],
                           env={k: v for k, v in env.items() if k != ACTIVITY_FILE_ENV}, check=True,
                           timeout=60, capture_output=True, text=True).stdout
    assert float(alone) == 0.0  # a single process judges its own activity only


def test_size_zero_builds_nothing():
    pool = PagePool(lambda: pytest.fail("built"), size=0)
    pool.start()
    assert pool.take() is None and len(pool) == 0
    pool.stop()


def _doc():
    from bokeh.document import Document
    from bokeh.models import ColumnDataSource

    doc = Document()
    src = ColumnDataSource(data={"x": [1, 2, 3]})
    doc.add_root(src)
    return doc, src


def test_first_pull_uses_the_json_taken_ahead_when_unchanged():
    doc, _ = _doc()
    ahead = doc.to_json()
    internals.serve_json_once(doc, ahead)
    assert doc.to_json() is ahead
    again = doc.to_json()  # a second pull (a reconnect) serializes afresh
    assert again is not ahead and again.content == ahead.content


def test_any_change_even_in_a_hold_drops_the_json_taken_ahead():
    doc, src = _doc()
    internals.serve_json_once(doc, doc.to_json())
    src.data = {"x": [4, 5]}
    fresh = doc.to_json()
    assert [4, 5] in [r["attributes"]["data"]["entries"][0][1] for r in fresh.content["roots"]]

    doc, src = _doc()
    ahead = doc.to_json()
    internals.serve_json_once(doc, ahead)
    doc.hold("combine")  # changes inside a hold have not reached on_change yet
    src.data = {"x": [7]}
    assert doc.to_json() is not ahead
    doc.unhold()


def test_a_change_in_a_hold_panel_drops_before_the_session_connects_still_counts():
    """Panel's hold on a served document without a session drains its events (they are in the
    state); the JSON taken ahead must still be dropped."""
    import panel as pn
    from bokeh.document import Document
    from panel.io.state import set_curdoc

    doc = Document()
    ctx = internals.placeholder_session(doc, None, "prepared-t")
    with set_curdoc(doc):
        slider = pn.widgets.IntSlider(start=0, end=10, value=1)
        slider.server_doc(doc)
        ahead = doc.to_json()
        internals.serve_json_once(doc, ahead)
        with pn.io.hold(doc):
            slider.value = 7
    assert ctx is doc.session_context
    fresh = doc.to_json()
    assert fresh is not ahead and "7" in str(fresh.content)


def _page(url: str, query: str = "") -> dict:
    """What a browser gets: the sidebar's values, the texts (alerts, notes) and the data."""
    async def go():
        async with BokehClient(url, query=query, timeout=120) as c:
            await c.pull()
            side = c.sidebar()
            sizes = sorted(len(str(m.attributes.get("data"))) for m in c.models.values()
                           if m.type == "ColumnDataSource")
            texts = sorted(str(m.attributes["text"]) for m in c.models.values()
                           if isinstance(m.attributes.get("text"), str) and m.attributes["text"])
            ok = await c.change_and_wait_data("r1", 10 ** -3.5, timeout=60)
            c.check_no_traceback()
            return {"sidebar": {k: v for k, v in side.attributes.items() if k not in ("name", "tags")},
                    "sources": sizes, "texts": texts, "moved": ok is not None}
    return run(go())



def test_the_metrics_to_poll_leave_out_the_garbage_collection(monkeypatch):
    """``/inscore-metrics?documents=0`` answers without a garbage collection and without
    waiting for a page under way: the full snapshot's collection holds a worker's loop, which the
    benchmark's and the tests' polls of the prepared pages would pay every time."""
    import gc
    import json
    import weakref

    from tornado.httpclient import AsyncHTTPClient
    from tornado.httpserver import HTTPServer
    from tornado.testing import bind_unused_port
    from tornado.web import Application

    from app.server.hooks import metrics_handler

    collected = []
    monkeypatch.setattr(gc, "collect", lambda *a: collected.append(1) or 0)

    class Gone:
        pass

    gone = Gone()
    dead = weakref.proxy(gone)  # a dead proxy among the objects the full count walks
    del gone

    async def go():
        sock, port = bind_unused_port()
        server = HTTPServer(Application([("/m", metrics_handler([]))]))
        server.add_sockets([sock])
        try:
            out = []
            for query in ("?documents=0", "", "?documents=1"):
                r = await AsyncHTTPClient().fetch(f"http://127.0.0.1:{port}/m{query}")
                out.append((json.loads(r.body), len(collected)))
            return out
        finally:
            server.stop()

    (cheap, n0), (full, n1), (full1, n2) = run(go())
    assert "documents" not in cheap and n0 == 0  # no collection for the cheap one
    assert isinstance(full["documents"], int) and n1 == 1 and "documents" in full1 and n2 == 2
    assert cheap.keys() | {"documents"} == full.keys() and cheap["pid"] == full["pid"]
    assert type(dead) is weakref.ProxyType  # alive as a proxy, dead as a referent, all along

@pytest.mark.slow
def test_a_prepared_page_is_the_page_built_in_its_request():
    links = ["", "h=0.02&T1=5&outage=true&outage_window=10,20", "h=abc&mode=compare"]
    with ServerProcess("--num-procs", "1", "--prepared-pages", "0") as plain:
        want = [_page(plain.url, q) for q in links]
    with ServerProcess("--num-procs", "1", "--prepared-pages", "3", "--prepare-after", "1") as srv:
        _wait(lambda: srv.read_metrics(documents=False)["prepared"]["ready"] == 3, 240,
              "three prepared pages")
        got = [_page(srv.url, q) for q in links]
        prepared = srv.read_metrics(documents=False)["prepared"]
    assert prepared["taken"] == 3 and prepared["missed"] == 0, prepared
    # the bare link's pull is the JSON taken ahead; the links with a query changed the page
    assert prepared["json_reused"] == 1 and prepared["json_fresh"] == 2, prepared
    for q, g, w in zip(links, got, want, strict=True):
        assert g == w, f"link ?{q}: the prepared page differs from the one built in its request"
    assert got[1]["sidebar"]["h"] == 0.02 and got[1]["sidebar"]["T1"] == 5
    assert any("not all usable" in t for t in got[2]["texts"]), got[2]["texts"]  # the link's alert
    assert not any("not all usable" in t for t in got[0]["texts"])
    assert all(g["moved"] for g in got)


FREEZE_SCRIPT = r"""
import gc, sys, time, weakref
sys.path.insert(0, sys.argv[1])
import app.server.pool as P

P.COLLECT_EVERY_S = 0.2

class Page:  # a prepared document: objects in cycles, as Bokeh's models are
    def __init__(self):
        self.me = self
        self.models = [{"owner": self} for _ in range(100)]

pool = P.PagePool(lambda: (Page(), None), size=3, quiet_s=0.05, freeze=True)
pool.start()
deadline = time.monotonic() + 30
while (len(pool) < 3 or not gc.get_freeze_count()) and time.monotonic() < deadline:
    time.sleep(0.05)
assert len(pool) == 3, "the pool did not fill"
assert gc.get_freeze_count() > 0, "the full pool was not frozen"
page = pool.take()
gone = weakref.ref(page)
del page  # the session ended: its document is garbage, in cycles, and was frozen
gc.collect()
assert gone() is not None, "a frozen cycle was collected by an ordinary collection"
while gone() is not None and time.monotonic() < deadline:  # the builder's idle collection
    time.sleep(0.05)
assert gone() is None, "the ended session's document was never collected"
pool.stop()
print("ok")
"""


def test_the_builder_freezes_what_lives_and_collects_ended_sessions_when_idle():
    """A server's pool (``freeze=True``) takes the full collections off the event loop: the
    prepared pages are frozen out of the collector's sight, and a session's document that was
    frozen and then ended is still collected, by the builder in idle time. In a child process:
    ``gc.freeze`` is process-wide."""
    import subprocess
    import sys
    from pathlib import Path

    r = subprocess.run([sys.executable, "-c", FREEZE_SCRIPT, str(Path(__file__).resolve().parents[1])],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-2000:]
