"""app.views.messages: every message the page shows is escaped text, whatever came from outside.

Each builder, and each place that shows a message (the dashboard's alert for a link, a control
or Panel's refusal; the status and note lines; the Allan tab's upload output; the Explore tab's
status), is given every payload of :mod:`support.payloads`: the markup holds only the app's own
tags (``b``, ``code``, ``pre``, no attribute), shows the value as typed, and quotes a 100 kB
value in a short prefix that says it was cut. The browser's side: tests/browser/test_payloads_browser.py.
"""

from __future__ import annotations

import html
import urllib.parse
from html.parser import HTMLParser
from types import SimpleNamespace

import panel as pn
import pytest
from panel.io.location import Location
from support.payloads import BIG, PAYLOADS

import inscore
from app.page.controls import coerce
from app.page.dashboard import Dashboard
from app.page.urlstate import read_query
from app.views import messages
from app.views.allan import UPLOAD_LIMIT_BYTES, AllanView
from app.views.explore import ExploreView
from app.views.messages import (
    QUOTE_LIMIT,
    TEXT_LIMIT,
    Markup,
    MessagePane,
    alert,
    alert_pane,
    bind_pane,
    clip,
    code,
    escape,
    message_pane,
    not_allowed,
    pre,
    quote,
    strong,
)
from inscore.fields import FIELDS

ALL = (*PAYLOADS, BIG)
#: The only tags the app's messages hold (its own emphasis), never with an attribute.
OWN_TAGS = {"b", "code", "pre"}
URL_KEYS = (*FIELDS, "Q", "R", "more_outages")


class _Markup(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, list]] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, attrs))

    handle_startendtag = handle_starttag

    def handle_data(self, data):
        self.text.append(data)


def shown(markup: str) -> str:
    """The text ``markup`` shows; fails if it holds a tag that is not the app's own or any
    attribute (a handler, a link, an image source)."""
    p = _Markup()
    p.feed(markup)
    p.close()
    bad = [(t, a) for t, a in p.tags if t not in OWN_TAGS or a]
    assert not bad, f"markup from outside: {bad} in {markup[:200]!r}"
    return "".join(p.text)


@pytest.mark.parametrize("p", ALL, ids=lambda p: f"{p.id}-{p.kind}")
def test_every_builder_escapes_every_payload_and_shows_it_as_typed(p):
    v = p.value
    for build in (escape, strong, code, pre, alert, lambda x: messages.html("app: ", x, strong(x))):
        out = build(v)
        assert isinstance(out, Markup)
        assert v in shown(out)  # as typed: an entity stays an entity, a bracket a bracket
    assert html.unescape(escape(v)) == v and "<" not in escape(v) and ">" not in escape(v)
    assert escape(escape(v)) == escape(v)  # Markup is kept, never escaped twice


@pytest.mark.parametrize("p", ALL, ids=lambda p: f"{p.id}-{p.kind}")
def test_sentences_quote_a_short_prefix_and_say_when_it_was_cut(p):
    q = quote(p.value)
    assert len(q) <= QUOTE_LIMIT + 60
    assert (len(p.value) > QUOTE_LIMIT) == ("(the first 40 of" in q)
    assert repr(p.value[:QUOTE_LIMIT]) in q
    s = not_allowed("mode", p.value, "choose one of 'direct'.")
    assert s.startswith("mode = ") and s.endswith("is not allowed: choose one of 'direct'.")
    assert p.visible in shown(alert(s))
    assert len(clip(p.value)) <= TEXT_LIMIT + 60 and clip("short") == "short"
    assert len(quote(list(p.value))) <= QUOTE_LIMIT + 60  # a list from the wire: its repr, cut


def test_quote_of_a_100_kB_value_names_its_length():
    assert quote(BIG.value).endswith(f"(the first {QUOTE_LIMIT} of {len(BIG.value):,} characters)")
    assert quote("x" * 100, limit=5) == "'xxxxx'... (the first 5 of 100 characters)"


def test_the_message_pane_shows_markup_as_it_is_and_anything_else_escaped():
    pane = message_pane("", name="note")
    assert isinstance(pane.pane, pn.pane.HTML) and not isinstance(pane.pane, pn.pane.Markdown)
    assert pane.pane.disable_math and "inscore-note" in pane.pane.css_classes
    for p in ALL:
        pane.object = p.value  # a plain string set by mistake: shown as text
        assert shown(pane.pane.object) == p.value
    pane.object = strong("bold")
    assert pane.pane.object == "<b>bold</b>"
    a = alert_pane()
    assert not a.pane.visible and {"alert", "alert-danger"} <= set(a.pane.css_classes)
    a.visible = True
    assert a.pane.visible


@pytest.mark.parametrize("name", list(FIELDS))
def test_every_refusal_of_a_control_is_short_and_escaped(name):
    for p in (BIG, *PAYLOADS):
        try:
            coerce(name, p.value)
        except inscore.InscoreValueError as exc:
            text = shown(alert(str(exc)))
            assert len(text) < 500, text[:200]
            assert f"{FIELDS[name].label} = " in text
        else:
            pytest.fail(f"{name} took {p.value[:40]!r}")


def test_every_url_key_refusal_is_short_and_escaped():
    for offset in range(len(PAYLOADS)):
        query = {k: PAYLOADS[(i + offset) % len(PAYLOADS)].value for i, k in enumerate(URL_KEYS)}
        query["h"] = BIG.value
        good, extras, errors = read_query(query)
        assert good == {} and extras == {} and len(errors) == len(URL_KEYS)
        for e in errors:
            assert len(shown(alert(e))) < 500, e[:200]


@pytest.fixture
def dash():
    return Dashboard()


def test_a_link_of_payloads_is_one_escaped_alert():
    values = {k: PAYLOADS[i % len(PAYLOADS)] for i, k in enumerate(URL_KEYS)}
    values["h"] = BIG
    search = "?" + urllib.parse.urlencode({k: p.value for k, p in values.items()})
    d = Dashboard(location=Location(search=search))  # the page's URL, read while it is built
    assert d.alert.visible and isinstance(d.alert, MessagePane)
    text = shown(d.alert.pane.object)
    assert text.count("is not allowed") == len(URL_KEYS) and len(text) < 200 * len(URL_KEYS)
    assert "(the first 40 of" in text and d.error in text  # the plain sentence is kept for tests
    for k, p in values.items():
        label = FIELDS[k].label if k in FIELDS else k
        at = text.find(f"{label} = ")
        assert at >= 0 and p.visible in text[at:at + 120], (k, text[at:at + 120])


def test_a_control_sent_a_payload_and_panels_refusal_are_escaped_alerts(dash):
    for i, name in enumerate(n for n, f in FIELDS.items() if f.kind in ("str", "bool", "range")):
        p = ALL[i % len(ALL)]
        dash.set(name, p.value)
        text = shown(dash.alert.pane.object)
        assert f"{FIELDS[name].label} = " in text and len(text) < 500
    dash.refused(ValueError(f"{BIG.value} not in list"))  # Panel's own refusal
    text = shown(dash.alert.pane.object)
    assert "A value sent to the page is not allowed: <img src=x" in text
    assert len(text) < TEXT_LIMIT + 200 and "(the first 400 of" in text


def test_the_status_note_and_download_lines_are_message_panes(dash):
    for pane in (dash.alert, dash.note, dash.status, dash.download_note):
        assert isinstance(pane, MessagePane)
    shown(dash.note.pane.object)  # the app's bold only
    assert "<b>Discretization:</b>" in dash.note.pane.object
    assert shown(dash.status.pane.object) == dash.last.status


class _Ctx:
    def rerun(self):
        pass


def test_the_upload_output_shows_its_name_and_header_as_text():
    v = AllanView()
    v.build(_Ctx())
    sc = inscore.Scenario(duration=5.0)
    sim = inscore.simulate(sc, seed=0)
    run = SimpleNamespace(scenario=sc, tuning=inscore.Tuning(), mode="direct", sim=sim,
                          est=inscore.run_filter(sim), values={"seed": 0})
    shown(v.fit_out.pane.object)
    for i, p in enumerate(ALL):
        name = PAYLOADS[(i + 3) % len(PAYLOADS)].value
        v.receive_upload(name, f"{p.value},b\n1,2\n".encode())  # what the upload endpoint hands over
        v.show(v.prepare(run))
        text = shown(v.fit_out.pane.object)
        assert text.startswith("The upload was not fitted: " + name[:QUOTE_LIMIT])
        assert "no time column" in text
        assert len(text) < TEXT_LIMIT + 200
    v.receive_upload(BIG.value, b"x" * (UPLOAD_LIMIT_BYTES + 1))  # over the limit: the name quoted short
    v.show(v.prepare(run))
    text = shown(v.fit_out.pane.object)
    assert "over the upload limit" in text and len(text) < 400


def test_the_explore_status_is_escaped_text():
    view = ExploreView()
    layout = view.__panel__()
    panes = [p for p in layout.select(pn.pane.HTML) if "inscore-explore-status" in p.css_classes]
    assert len(panes) == 1
    for p in ALL:
        view.status = f"Not run: {clip(p.value)}"
        assert p.visible in shown(panes[0].object)
    assert not layout.select(lambda o: isinstance(o, pn.pane.Markdown) and o.object == view.status)


def test_bind_pane_follows_its_parameter():
    view = ExploreView()
    pane = bind_pane(view, "status", name="x")
    view.status = PAYLOADS[1].value
    assert shown(pane.pane.object) == PAYLOADS[1].value
