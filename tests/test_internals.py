"""Every private internal of Bokeh, Panel, Tornado and CPython that the app uses (app/server/internals/)
still exists and still does its job on the installed versions; an upgrade that removes one
fails here, by name, instead of silently in a class."""

from __future__ import annotations

from importlib.metadata import version
from pathlib import Path
from types import SimpleNamespace

import pytest

from app.server import internals

ROOT = Path(__file__).resolve().parents[1]


def _pins(path: Path) -> dict[str, str]:
    pins = {}
    for line in path.read_text().splitlines():
        name, sep, ver = line.split("#")[0].strip().partition("==")
        if sep:
            pins[name.strip().lower()] = ver.strip()
    return pins


def test_the_checked_versions_are_the_ones_ci_installs():
    """``TESTED`` holds exactly the bokeh/panel/tornado versions of the constraints files
    (what CI installs on each Python), and each patch names only those."""
    files = sorted((ROOT / "constraints").glob("py3.*.txt"))
    assert len(files) >= 2
    for lib, tested in internals.TESTED.items():
        assert set(tested) == {_pins(f)[lib] for f in files}, lib
    for name, libs in internals.CHECKED_AGAINST.items():
        for lib, versions in libs.items():
            assert versions and set(versions) <= set(internals.TESTED[lib]), (name, lib)


#: The patches that do not apply on a tested Panel, and why (upstream does it there).
NOT_ON = {"1.9.6": set(), "1.10.2": {"pull_connects", "class_answers"}}


def test_every_patch_applies_on_the_installed_versions_but_the_ones_upstream_made_needless():
    unverified = {n for n in internals.CHECKED_AGAINST if not internals.verified(n)}
    assert unverified == NOT_ON[version("panel")]


def test_a_patch_not_verified_on_the_installed_versions_is_skipped_with_one_log_line(monkeypatch, caplog):
    from app.server.internals import base

    monkeypatch.setitem(base.CHECKED_AGAINST, "tracebacks", {"bokeh": ("0.0.1",)})
    monkeypatch.setattr(base, "_said", set())
    ran = []
    with caplog.at_level("WARNING", logger="app.server.internals"):
        assert base.apply_patch("tracebacks", lambda: ran.append(1)) is False
        assert base.apply_patch("tracebacks", lambda: ran.append(1)) is False
    assert ran == []
    lines = [r.getMessage() for r in caplog.records if r.name == "app.server.internals"]
    assert len(lines) == 1 and "'tracebacks' not applied" in lines[0] and "bokeh 0.0.1" in lines[0]
    assert f"installed: bokeh {version('bokeh')}" in lines[0]


def test_a_patch_whose_internal_is_gone_is_skipped_and_one_switched_off_is_not_applied(monkeypatch, caplog):
    from app.server.internals import base

    monkeypatch.setattr(base, "_said", set())

    def gone():
        raise internals.InternalsChanged("panel.something is gone")

    with caplog.at_level("WARNING", logger="app.server.internals"):
        assert base.apply_patch("css_once", gone) is False
        monkeypatch.setenv(internals.DISABLE_ENV, "css_once, json_ahead")
        ran = []
        assert base.apply_patch("json_ahead", lambda: ran.append(1)) is False and ran == []
        assert base.apply_patch("tracebacks", lambda: ran.append(1)) is True and ran == [1]
    text = "\n".join(r.getMessage() for r in caplog.records)
    assert "panel.something is gone" in text and f"switched off by {internals.DISABLE_ENV}" in text
    with pytest.raises(KeyError):
        base.patch_enabled("no such patch")


def test_check_finds_every_internal():
    internals.check()


def test_http_server_of_a_bokeh_server():
    from bokeh.server.server import Server
    from tornado.httpserver import HTTPServer
    from tornado.ioloop import IOLoop

    loop = IOLoop()
    server = Server({"/": lambda doc: None}, io_loop=loop, port=0, address="127.0.0.1")
    try:
        http = internals.http_server(server)
        assert isinstance(http, HTTPServer)
        assert callable(http.handle_stream) and hasattr(http, "max_buffer_size")  # used by app.server.router
    finally:
        server.stop()
        loop.close(all_fds=True)
    with pytest.raises(internals.InternalsChanged, match="checked against bokeh"):
        internals.http_server(object())


class _FakeSocket:
    """A websocket handler as Bokeh's ``ServerConnection`` holds one (never written to here)."""


def _connection():
    from bokeh.document import Document
    from bokeh.protocol import Protocol
    from bokeh.server.connection import ServerConnection
    from bokeh.server.session import ServerSession

    session = ServerSession("s1", Document(), io_loop=None)
    sock = _FakeSocket()
    conn = ServerConnection(Protocol(), sock, application_context=None, session=session)
    return session, sock, conn


def test_no_traceback_reaches_a_client():
    _session, _sock, conn = _connection()
    request = conn.protocol.create("PULL-DOC-REQ")
    internals.hide_tracebacks_from_clients()
    internals.hide_tracebacks_from_clients()  # idempotent
    try:
        raise ValueError("a bad value from the browser")
    except ValueError:
        original = type(conn).error.__wrapped__(conn, request, "ValueError('a bad value')")
        msg = conn.error(request, "ValueError('a bad value')")
    # Bokeh's own answer carries the traceback (the reason for the patch) ...
    assert "Traceback" in (original.content.get("traceback") or "")
    # ... the patched one a sentence only.
    assert msg.content == {"text": internals.REFUSED_TEXT, "traceback": None}
    assert msg.header["reqid"] == request.header["msgid"]


@pytest.mark.skipif(not internals.verified("pull_connects"), reason="Panel 1.10 keeps such changes itself")
def test_a_pulled_document_counts_as_connected_for_panel():
    import asyncio

    from bokeh.server.session import ServerSession
    from panel.io.state import state

    session, _sock, conn = _connection()
    request = conn.protocol.create("PULL-DOC-REQ")
    internals.connected_from_the_pull()
    wrapper = ServerSession._handle_pull
    internals.connected_from_the_pull()  # idempotent: one wrapper
    assert ServerSession._handle_pull is wrapper
    assert not state._connected.get(session.document)
    reply = asyncio.run(session._handle_pull(request, conn))
    assert reply.msgtype == "PULL-DOC-REPLY"  # Bokeh's own reply, inside its document lock
    assert state._connected.get(session.document) is True  # Panel now sends later changes


class _QueueSocket:
    """A socket for Panel's queued writer (its handler records each message)."""


class _QueueConnection:
    """A connection whose protocol makes a message of the events."""

    def __init__(self):
        self.protocol = SimpleNamespace(create=lambda kind, events: (kind, *events))
        self._socket = _QueueSocket()


def _strand(fixed: bool) -> list:
    """Panel's queued writer, in the order that strands a patch: writer A is awaiting the flush
    of patch 1; the flush completes, and in the same loop turn patch 2 is queued (writer B
    starts after A's wake-up). A then deletes the block; B must still write patch 2."""
    import asyncio

    from bokeh.document import Document
    from panel.io import document as pd

    written, held = [], []

    def handler(conn, msg=None):
        written.append(msg)
        fut = asyncio.get_running_loop().create_future()
        if len(written) == 1:
            held.append(fut)  # patch 1's flush: completed by the test
        else:
            fut.set_result(None)
        return [fut]

    doc = Document()
    conn = _QueueConnection()
    saved = pd._dispatch_msgs
    if not fixed:
        pd._dispatch_msgs = getattr(saved, "__wrapped__", saved)  # Panel's own writer
    pd.extra_socket_handlers[_QueueSocket] = handler

    async def scenario():
        pd.schedule_write_events(doc, [conn], ["patch 1"])
        await asyncio.sleep(0.01)          # writer A has written patch 1 and awaits its flush
        held[0].set_result(None)           # the flush completes: A's wake-up is queued ...
        pd.schedule_write_events(doc, [conn], ["patch 2"])  # ... then writer B's start
        await asyncio.sleep(0.05)

    try:
        asyncio.run(scenario())
    finally:
        pd._dispatch_msgs = saved
        del pd.extra_socket_handlers[_QueueSocket]
        getattr(pd, "_WRITE_EVENTS", getattr(pd, "_WRITE_MSGS", {})).pop(doc, None)
        pd._WRITE_BLOCK.pop(doc, None)
    return written


def test_a_patch_queued_while_another_writer_ends_is_sent():
    internals.send_stranded_patches()
    internals.send_stranded_patches()  # idempotent: one wrapper
    from panel.io import document as pd

    assert not getattr(pd._dispatch_msgs.__wrapped__, "_inscore_stranded", False)
    assert _strand(fixed=False) == [("PATCH-DOC", "patch 1")]  # Panel's own: patch 2 waits
    before = internals.STRANDED_SENT[0]
    assert _strand(fixed=True) == [("PATCH-DOC", "patch 1"), ("PATCH-DOC", "patch 2")]
    assert internals.STRANDED_SENT[0] == before + 1


def test_document_factory_is_installed_and_removed():
    from bokeh.document import Document
    from bokeh.server import contexts

    made = []

    def factory():
        made.append(Document())
        return made[-1]

    internals.install_document_factory(factory)
    try:
        assert contexts.Document() is made[0]  # what create_session_if_needed calls
        internals.install_document_factory(factory)  # again: replaces ours, never raises
    finally:
        internals.install_document_factory(None)
    assert contexts.Document is Document


def test_a_placeholder_session_makes_a_served_document_with_an_empty_query():
    from bokeh.document import Document
    from panel.io.state import set_curdoc, state

    doc = Document()
    ctx = internals.placeholder_session(doc, None, "prepared-x")
    assert doc.session_context is ctx and ctx.id == "prepared-x"
    assert ctx.request.arguments == {} and ctx.request.cookies == {}
    with set_curdoc(doc):
        assert state.location.query_params == {}
        assert state.session_args == {}


def test_take_request_location_reads_the_link_without_telling_the_browser():
    from bokeh.document import Document
    from bokeh.server.contexts import _RequestProxy
    from panel.io.state import set_curdoc, state
    from tornado.httputil import HTTPHeaders, HTTPServerRequest, RequestStartLine

    doc = Document()
    internals.placeholder_session(doc, None, "prepared-z")
    with set_curdoc(doc):
        loc = state.location
        seen = []
        loc.param.watch(lambda e: seen.append(e.name), ["search", "href"])
        req = HTTPServerRequest(start_line=RequestStartLine("GET", "/?h=0.02&T1=5", "HTTP/1.1"),
                                headers=HTTPHeaders({"Host": "x:1"}))
        internals.take_request_location(loc, _RequestProxy(req))
    assert loc.query_params == {"h": 0.02, "T1": 5}
    assert seen == []  # no event: the Bokeh model (and a JSON taken ahead) is left as it was


def test_set_session_prefix_uses_panels_own():
    from bokeh.document import Document
    from panel.io.application import Application

    doc = Document()
    internals.placeholder_session(doc, None, "prepared-y")
    internals.set_session_prefix(Application(), doc)  # no server context: nothing to set, no error
    with pytest.raises(internals.InternalsChanged, match="_set_session_prefix"):
        internals.set_session_prefix(object(), doc)


def test_run_exit_functions_runs_them_once_before_an_os_exit():
    """``run_exit_functions``: the ``atexit`` functions run when asked, and not again at the
    exit (a server leaves by ``os._exit``, which skips them). In a child process: running
    them here would run pytest's own."""
    import subprocess
    import sys

    code = ("import atexit, os; from app.server.internals import run_exit_functions; "
            "atexit.register(print, 'exit function', flush=True); run_exit_functions(); "
            "print('after', flush=True); run_exit_functions()")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         check=True).stdout
    assert out.split() == ["exit", "function", "after"]  # once, though the process exits after


def test_the_page_template_carries_the_bokehjs_patches_after_bokeh():
    """``app/server/internals/bokehjs.js`` goes in the dashboard page's postamble: after ``bokeh.min.js`` (the
    resources block), before the document is drawn (the body's script)."""
    from app.page.layout import PAGE_TEMPLATE

    script = internals.bokehjs_patches()
    assert script.startswith("<script>") and "PlotView" in script and "InlineStyleSheet" in script
    assert script in PAGE_TEMPLATE
    assert PAGE_TEMPLATE.index("{% block postamble %}") < PAGE_TEMPLATE.index(script)


def test_the_page_handler_skips_the_stylesheet_patch_of_an_unchanged_prepared_page(monkeypatch):
    """``skip_repeated_css_patch``: Panel's GET patches no stylesheet of a page prepared ahead
    (already patched) that has not changed, patches one that changed since or asks for another
    URL, and every other page as before."""
    import panel as pn
    from bokeh.document import Document
    from bokeh.models import ImportedStyleSheet
    from panel.io import server
    from panel.io.resources import LOCAL_DIST

    walked = []
    original = server.patch_model_css
    monkeypatch.setattr(server, "patch_model_css", lambda root, dist_url: (walked.append(root.document),
                                                                          original(root, dist_url=dist_url)))
    internals.skip_repeated_css_patch()
    internals.skip_repeated_css_patch()  # idempotent: one wrapper
    assert server.patch_model_css.inscore_skips_repeats

    def page(prepared: bool) -> Document:
        doc = Document()
        doc.column = pn.Column(pn.widgets.TextInput(label="a"))
        doc.column.server_doc(doc)
        if prepared:
            internals.patch_css_as_the_page_will(doc)
            internals.serve_json_once(doc, doc.to_json())
        walked.clear()
        return doc

    def sheets(doc) -> set[str]:
        return {s.url for r in doc.roots for s in r.select({"type": ImportedStyleSheet})}

    doc = page(prepared=True)
    before = sheets(doc)
    assert before and all(u.startswith(LOCAL_DIST) for u in before)
    for root in doc.roots:
        server.patch_model_css(root, dist_url=LOCAL_DIST)
    assert walked == [] and sheets(doc) == before          # unchanged, same URL: skipped
    for root in doc.roots:
        server.patch_model_css(root, dist_url="/course/" + LOCAL_DIST)
    assert walked and all(u.startswith("/course/") for u in sheets(doc))  # another URL: patched
    doc = page(prepared=True)
    doc.column.append(pn.widgets.TextInput(label="b"))      # changed since
    for root in doc.roots:
        server.patch_model_css(root, dist_url=LOCAL_DIST)
    assert walked                                           # patched again
    doc = page(prepared=False)                              # a page built in its request
    for root in doc.roots:
        server.patch_model_css(root, dist_url=LOCAL_DIST)
    assert walked


@pytest.fixture(scope="module")
def page_models() -> list:
    """Every Bokeh model of a dashboard page in a document: the first tab's, then those of a
    tab of figures, of equations and of widgets (Explore) as each is shown, with the smoother
    overlay on (its renderers and legend entries made). Built once for the module's tests: each
    compares a replacement with Bokeh's own on the same models."""
    from bokeh.document import Document
    from panel.io.state import set_curdoc

    from app.page.dashboard import Dashboard

    doc, seen = Document(), {}
    with set_curdoc(doc):
        d = Dashboard()
        d.__panel__().server_doc(doc)
        titles = [v.title for v in d.views]
        for title in (titles[0], titles[1], "Model", "Explore"):
            d.open_tab(title)
            seen.update({m.id: m for m in doc.models})
        d.open_tab(titles[0])
        d.set("smooth", True)
        seen.update({m.id: m for m in doc.models})
    return list(seen.values())


def _same(a, b) -> bool:
    import numpy as np

    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return type(a) is type(b) and a.dtype == b.dtype and np.array_equal(a, b)
    if isinstance(a, dict) and isinstance(b, dict):
        return list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a is b or (type(a) is type(b) and a == b)


def test_serializing_set_values_only_gives_bokehs_result_for_every_model_of_a_page(page_models):
    """``serialize_set_values_only``: every model of a dashboard page serializes to the same
    properties, in the same order, with the same values, as with Bokeh's own method; a
    required property left unset still raises; ``include_defaults=True`` is Bokeh's."""
    from bokeh.core.has_props import HasProps
    from bokeh.core.property.descriptors import UnsetValueError
    from bokeh.models import Slider

    internals.serialize_set_values_only()
    internals.serialize_set_values_only()  # idempotent: one wrapper
    patched = HasProps.query_properties_with_values
    assert patched.inscore_set_values_only
    original = patched.__wrapped__
    assert not getattr(original, "inscore_set_values_only", False)

    def serialized(prop) -> bool:
        return prop.serialized

    models = page_models
    assert len({type(m) for m in models}) > 40, "too few kinds of model to compare"
    for m in models:  # the patched first: Bokeh's may fill in defaults as it reads them
        fast = patched(m, serialized, include_defaults=False)
        assert _same(fast, original(m, serialized, include_defaults=False)), type(m).__name__
    m = models[0]
    assert _same(patched(m, serialized), original(m, serialized))
    slider = Slider(start=0, end=1)  # ``value`` is required and unset
    for query in (patched, original):
        with pytest.raises(UnsetValueError):
            query(slider, serialized, include_defaults=False)
    assert "value" not in patched(slider, serialized, include_defaults=False, include_undefined=True)


def test_no_stylesheet_of_the_page_sets_a_bokeh_visual_css_variable():
    """``app/server/internals/bokehjs.js`` (3) answers every visual's CSS variable
    (``--bk-<prefix><name>``, e.g. ``--bk-major-label-text-color``) with "not set" without
    asking the browser: that is right only while no stylesheet the page can load defines a
    ``--bk-`` variable: Bokeh's and Panel's static files and everything in ``app/``."""
    import re
    from pathlib import Path

    import bokeh
    import panel

    import app

    defines = re.compile(rb"--bk-[\w-]+\s*:")
    roots = [Path(bokeh.__file__).parent / "server" / "static", Path(panel.__file__).parent / "dist",
             Path(app.__file__).parent]
    kinds = (".css", ".js", ".py", ".html")
    files = [f for r in roots for f in r.rglob("*") if f.is_file() and f.suffix in kinds]
    assert len(files) > 50
    assert [str(f) for f in files if defines.search(f.read_bytes())] == []
    assert defines.search(b"<style>:host { --bk-major-label-text-color: red; }</style>")  # (it finds one)


def _per_class_models():
    from bokeh.core.has_props import HasProps
    from bokeh.core.properties import Int, Nullable, Override

    class InscoreStableDefault(HasProps):
        xs = Nullable(Int, default=None)

    class InscoreUnstableOverride(InscoreStableDefault):
        xs = Override(default=lambda: 1)

    return InscoreStableDefault, InscoreUnstableOverride


_StableDefault, _UnstableOverride = _per_class_models()


@pytest.mark.skipif(not internals.verified("class_answers"), reason="Bokeh 3.10 keeps them itself")
def test_the_per_class_answers_are_bokehs_for_every_model_and_property_of_a_page(page_models):
    """``remember_class_answers``: for every model of a dashboard page and each of its properties,
    ``has_unstable_default`` answers as Bokeh's own (asked twice: the remembered answer too);
    each class's ``_overridden_defaults()`` is Bokeh's merge; ``themed_values()`` is the theme's
    dict on a model with a theme and ``None`` without one, or once the theme is taken off."""
    from bokeh.core.has_props import HasProps
    from bokeh.core.property.descriptors import PropertyDescriptor
    from bokeh.models import Line

    internals.remember_class_answers()
    internals.remember_class_answers()  # idempotent: one wrapper each
    unstable = PropertyDescriptor.has_unstable_default
    assert unstable.inscore_per_class and not getattr(unstable.__wrapped__, "inscore_per_class", False)
    overridden = HasProps._overridden_defaults.__func__
    models = page_models
    asked = 0
    for m in models:
        for name in m.properties(_with_props=True):
            d = m.lookup(name)
            if type(d).has_unstable_default is not unstable:  # (an alias's own method)
                continue
            assert d.has_unstable_default(m) == unstable.__wrapped__(d, m) == d.has_unstable_default(m), \
                (type(m).__name__, name)
            asked += 1
    assert asked > 5000
    for cls in {type(m) for m in models}:
        assert cls._overridden_defaults() == overridden.__wrapped__(cls), cls.__name__
    assert any(type(m)._overridden_defaults() for m in models)  # (some classes override defaults)
    base, sub = _StableDefault(), _UnstableOverride()  # one descriptor, two classes' answers
    d = base.lookup("xs")
    assert sub.lookup("xs") is d
    assert (d.has_unstable_default(base), d.has_unstable_default(sub)) == (False, True)
    assert (d.has_unstable_default(base), d.has_unstable_default(sub)) == (False, True)
    line = Line()
    assert line.themed_values() is None is HasProps.themed_values.__wrapped__(line)
    theme = {"line_color": "red"}
    line.apply_theme(theme)
    assert line.themed_values() is theme is HasProps.themed_values.__wrapped__(line)
    assert line.line_color == "red"
    line.apply_theme({})
    assert line.themed_values() is None and line.line_color == "black"
