"""app.server.upload: the streamed upload endpoint, on a Tornado application that knows sessions as
Bokeh's server does (``get_session(app_path, id)``); the browser test drives it in a real page."""

from __future__ import annotations

import gc
from types import SimpleNamespace

import pytest
from bokeh.protocol.exceptions import ProtocolError
from tornado.testing import AsyncHTTPTestCase
from tornado.web import Application

from app.server.upload import (
    UPLOAD_PATH,
    accept_uploads,
    receiver_of,
    session_of_upload,
    upload_handler,
)

LIMIT = 50_000


class Doc:
    """Stands for a session's Bokeh document (the registry holds it weakly)."""


class Page:
    """Stands for the Allan tab: its bound method receives the uploads."""

    def __init__(self):
        self.got: list[tuple[str, bytes]] = []

    def receive(self, name: str, data: bytes) -> str:
        self.got.append((name, data))
        return f"{name} received ({len(data)} bytes)."


class Sessions(Application):
    """A Tornado application with Bokeh's ``get_session``: sessions by id."""

    def __init__(self, handlers, sessions):
        super().__init__(handlers)
        self.sessions = sessions

    def get_session(self, app_path, session_id):
        if app_path != "/":
            raise ValueError(f"Application {app_path} does not exist on this server")
        if session_id not in self.sessions:
            raise ProtocolError("No such session " + session_id)
        return self.sessions[session_id]


class _Base(AsyncHTTPTestCase):
    several = False

    def get_app(self):
        self.doc, self.other_doc, self.page = Doc(), Doc(), Page()
        accept_uploads(self.doc, self.page.receive)
        sessions = {"good": SimpleNamespace(document=self.doc),
                    "no-tab": SimpleNamespace(document=self.other_doc)}
        return Sessions([(UPLOAD_PATH, upload_handler(LIMIT, several_processes=self.several))], sessions)

    def post(self, body: bytes, session="good", name="still.csv", **kw):
        url = f"{UPLOAD_PATH}?session={session}&name={name}"
        return self.fetch(url, method="POST", body=body, raise_error=False, **kw)


class TestUpload(_Base):
    def test_a_good_upload_reaches_the_page(self):
        r = self.post(b"t,a\n0,1\n", name="Gyroscope%20%3Cb%3E.csv")
        assert r.code == 202
        assert r.body.decode() == "Gyroscope <b>.csv received (8 bytes)."
        assert r.headers["Content-Type"].startswith("text/plain")   # the page shows it as text
        assert self.page.got == [("Gyroscope <b>.csv", b"t,a\n0,1\n")]

    def test_too_big_is_refused_before_the_body_is_read(self):
        r = self.post(b"0" * (LIMIT + 1))
        assert r.code == 413 and "over the upload limit of 0.1 MB" in r.body.decode()
        assert "inscore fit-sensor" in r.body.decode() and self.page.got == []

    def test_a_body_without_length_is_refused(self):
        async def chunks(write):
            await write(b"t,a\n")

        r = self.fetch(f"{UPLOAD_PATH}?session=good&name=x.csv", method="POST", body_producer=chunks,
                       raise_error=False)
        assert r.code == 411 and "Content-Length" in r.body.decode() and self.page.got == []

    def test_a_bad_session_or_no_tab_is_refused(self):
        r = self.post(b"t,a\n0,1\n", session="forged")
        assert r.code == 403 and "session is not known" in r.body.decode()
        r = self.post(b"t,a\n0,1\n", session="")
        assert r.code == 403
        r = self.post(b"t,a\n0,1\n", session="no-tab")
        assert r.code == 409 and "open the Allan deviation tab" in r.body.decode()
        assert self.page.got == []

    def test_another_origin_is_refused(self):
        r = self.post(b"t,a\n0,1\n", headers={"Origin": "http://evil.example"})
        assert r.code == 403 and self.page.got == []
        r = self.post(b"t,a\n0,1\n", headers={"Origin": f"http://127.0.0.1:{self.get_http_port()}"})
        assert r.code == 202

    def test_get_is_not_an_upload(self):
        r = self.fetch(f"{UPLOAD_PATH}?session=good", raise_error=False)
        assert r.code == 405


class TestUploadSeveralProcesses(_Base):
    several = True

    def test_an_unknown_session_may_be_another_workers(self):
        r = self.post(b"t,a\n0,1\n", session="elsewhere")
        assert r.code == 421 and r.headers.get("Connection") == "close"
        assert self.page.got == []
        assert self.post(b"t,a\n0,1\n").code == 202


def test_the_registry_keeps_nothing_alive():
    """The receiver is held weakly: a closed session's document and page are freed."""
    import weakref

    doc, page = Doc(), Page()
    accept_uploads(doc, page.receive)
    assert receiver_of(doc) == page.receive
    ref_doc, ref_page = weakref.ref(doc), weakref.ref(page)
    del doc, page
    gc.collect()
    assert ref_doc() is None and ref_page() is None


@pytest.mark.parametrize("head, sid", [
    (b"POST /inscore-upload?session=abc&name=x.csv HTTP/1.1\r\nHost: h\r\n", "abc"),
    (b"POST /ins/inscore-upload?name=x&session=s%2Fd HTTP/1.1\r\n", "s/d"),
    (b"GET /inscore-upload?session=abc HTTP/1.1\r\n", None),
    (b"POST /other?session=abc HTTP/1.1\r\n", None),
    (b"POST /inscore-upload HTTP/1.1\r\n", None),
])
def test_the_router_finds_an_uploads_session(head, sid):
    assert session_of_upload(head) == sid


class TestUploadReachesTheAllanTab(AsyncHTTPTestCase):
    """The endpoint hands a real recording to the Allan tab's receiver: the tab fits it."""

    def get_app(self):
        from app.views.allan import AllanView

        self.view = AllanView()
        self.view.build(SimpleNamespace(rerun=lambda: None))
        self.doc = Doc()
        accept_uploads(self.doc, self.view.receive_upload)
        return Sessions([(UPLOAD_PATH, upload_handler())], {"s1": SimpleNamespace(document=self.doc)})

    def test_a_real_export_is_fitted_by_the_tab(self):
        from pathlib import Path

        data = (Path(__file__).parent / "data" / "sensor-logger" / "Gyroscope.csv").read_bytes()
        r = self.fetch(f"{UPLOAD_PATH}?session=s1&name=Gyroscope.csv", method="POST", body=data,
                       raise_error=False)
        assert r.code == 202 and "Gyroscope.csv" in r.body.decode()
        up = self.view._upload
        assert up["name"] == "Gyroscope.csv" and up["state"] == "done" and set(up["fits"]) == {"gyro"}
