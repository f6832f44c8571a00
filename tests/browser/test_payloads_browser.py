"""No markup from outside, in chromium: hostile values (:mod:`support.payloads`) in every URL
key, in every sidebar control over the websocket, and in the Allan tab's upload (its file name
and contents). After each: the canary global is unset, no element a payload would inject
exists in the document or any shadow root, and the page's message shows the value as text.

One server (the browser tests'), four page loads; each test collects its problems and reports
them all at once. A sidebar control that holds a number refuses a string in Bokeh itself (the
server's ERROR reply): there the check is only that nothing ran. The Allan tab's "recording
length" select, given a value that is not one of its options, is refused by Panel's widget:
that sentence reaches the alert through ``Dashboard.refused``.
"""

from __future__ import annotations

import time
import urllib.parse

import pytest
from conftest import Page
from offline import axe_source
from support.payloads import (
    BIG,
    CANARY_INIT_JS,
    FIND_INJECTED_JS,
    PAGE_TEXT_JS,
    PAYLOADS,
    TEXT_OF_JS,
    file_name_payloads,
    long_payload,
)

from inscore.fields import FIELDS

pytestmark = pytest.mark.browser

#: Every URL key: the fields and the extras of app.page.urlstate.
URL_KEYS = (*FIELDS, "Q", "R", "more_outages")
#: The longest value a link carries here (the server refuses a request line past its limit).
LONG = long_payload(30_000)
#: Characters of a message that quotes one long value: a short prefix, never the value.
SHORT = 2_000

#: JavaScript: axe-core's colour-contrast violations (after :func:`offline.axe_source`).
CONTRAST_JS = """async () => {
  const r = await axe.run(document, {runOnly: {type: 'rule', values: ['color-contrast']},
                                     resultTypes: ['violations']});
  return r.violations.map(v => `${v.impact} ${v.id}: ${v.nodes.map(n => n.target.flat().slice(-1)[0])}`);
}"""

#: JavaScript: set the ``value`` of the Bokeh ``Select`` titled ``title`` (a Panel widget) in the page.
SELECT_JS = """([title, value]) => {
  for (const doc of Bokeh.documents)
    for (const m of doc._all_models.values())
      if (m.properties && 'options' in m.properties && m.title === title) { m.setv({value}); return true; }
  return false;
}"""

#: JavaScript: set the sidebar component's property ``name`` to ``value`` in the page; BokehJS
#: sends the change over the websocket as the page's own controls do.
SET_JS = """([name, value]) => {
  for (const doc of Bokeh.documents)
    for (const m of doc._all_models.values())
      if (m.properties && 'spec' in m.properties && name in m.properties) {
        m.setv({[name]: value});
        return true;
      }
  return false;
}"""


def _label(key: str) -> str:
    return FIELDS[key].label if key in FIELDS else key


class _CanaryBrowser:
    """A browser context whose pages define the canary before any script of theirs runs (the
    ``new_page`` that :class:`conftest.Page` calls)."""

    def __init__(self, browser):
        self.context = browser.new_context()
        self.context.add_init_script(CANARY_INIT_JS)

    def new_page(self, viewport: dict):
        pg = self.context.new_page()
        pg.set_viewport_size(viewport)
        return pg


@pytest.fixture
def canary_page(browser, server_url):
    """``canary_page(query="")``: a new session's page with the canary set up (closed after)."""
    holder = _CanaryBrowser(browser)
    yield lambda query="": Page(holder, server_url + query)
    holder.context.close()


class Checks:
    """What each step checks in the page; the problems of every step, reported at the end."""

    def __init__(self, page):
        self.pg = page.pg
        self.problems: list[str] = []
        self._seen: set[str] = set()

    def __call__(self, where: str) -> None:
        """The canary and the injected elements now (a failed image's handler runs after its
        request: wait for the network to settle first)."""
        self.pg.wait_for_timeout(150)
        ran = self.pg.evaluate("() => { const v = window.__pwned; window.__pwnedReset(); return v; }")
        if ran is not None:
            self.problems.append(f"{where}: payloads {ran} ran (they set window.__pwned)")
        new = [e for e in self.pg.evaluate(FIND_INJECTED_JS) if e not in self._seen]
        self._seen.update(new)
        self.problems += [f"{where}: injected {e}" for e in new]

    def text(self, where: str, text: str, key_label: str, visible: str) -> None:
        """``text`` has the sentence about ``key_label`` and it shows ``visible`` as typed."""
        at = text.find(f"{key_label} = ")
        if at < 0:
            self.problems.append(f"{where}: no sentence '{key_label} = ...' in {text[:200]!r}")
        elif visible not in text[at:at + len(key_label) + 90]:
            self.problems.append(f"{where}: {visible!r} not shown as text: {text[at:at + 120]!r}")

    def report(self) -> None:
        assert not self.problems, "\n".join(self.problems)


def _wait_text(pg, js: str, arg, pred, timeout: float = 10.0) -> str:
    """Poll ``js`` (text) until ``pred(text)``; the last text (the caller checks it)."""
    deadline = time.time() + timeout
    while True:
        out = pg.evaluate(js, arg) if arg is not None else pg.evaluate(js)
        text = " ".join(out) if isinstance(out, list) else out
        if pred(text) or time.time() > deadline:
            return text
        pg.wait_for_timeout(100)


def _after(text: str, marker: str) -> str:
    """The text after the last ``marker`` ("" without one)."""
    return text.rsplit(marker, 1)[1] if marker in text else ""


def test_link_payloads_in_every_key_show_as_text_and_never_run(canary_page):
    for load, offset in enumerate((0, 6)):  # every key gets two payloads, every payload several keys
        values = {k: PAYLOADS[(i + offset) % len(PAYLOADS)] for i, k in enumerate(URL_KEYS)}
        if load == 0:
            values["duration"] = LONG
        page = canary_page("?" + urllib.parse.urlencode({k: p.value for k, p in values.items()}))
        check = Checks(page)
        alert = _wait_text(page.pg, TEXT_OF_JS, "alert-danger", lambda t: "not all usable" in t)
        check(f"link {load}")
        for k, p in values.items():
            check.text(f"link {load}, {k} = payload {p.id}", alert, _label(k), p.visible)
        if load == 0:  # the alert in full is readable (axe-core's contrast rule; the whole page:
            page.pg.add_script_tag(content=axe_source())  # test_viewports.py)
            check.problems += [f"link 0: axe {v}" for v in page.pg.evaluate(CONTRAST_JS)]
            if "(the first 40 of" not in alert:
                check.problems.append("link 0: the 30 kB value's sentence does not say it was cut")
            if len(alert) > len(URL_KEYS) * 200:
                check.problems.append(f"link 0: the alert has {len(alert):,} characters")
        page.close()
        check.report()


def test_sidebar_payloads_over_the_websocket_show_as_text_and_never_run(canary_page):
    page = canary_page()
    check = Checks(page)
    kinds = {"str", "bool", "range"}  # the component takes these as sent: the dashboard refuses them
    for i, (name, f) in enumerate(FIELDS.items()):
        p = BIG if i == 0 else PAYLOADS[i % len(PAYLOADS)]
        assert page.pg.evaluate(SET_JS, [name, p.value]), f"no sidebar property {name}"
        if f.kind in kinds:  # the alert names the control and quotes the value
            alert = _wait_text(page.pg, TEXT_OF_JS, "alert-danger", lambda t, f=f: f"{f.label} = " in t)
            check.text(f"control {name} = payload {p.id}", alert, f.label, p.visible)
            cut = "(the first 40 of" in alert
            if p is BIG and (len(alert) > SHORT or not cut):
                check.problems.append(f"control {name}: the 100 kB value makes a {len(alert):,}-character "
                                      f"alert{'' if cut else ' that does not say it was cut'}")
        check(f"control {name} = payload {p.id}")  # a number: Bokeh refuses the string itself
    check.report()


def test_upload_names_and_contents_show_as_text_and_never_run(canary_page):
    page = canary_page()
    check = Checks(page)
    page.tab("Allan deviation")
    upload = page.pg.locator("input[type=file]")
    upload.wait_for(state="attached", timeout=30000)
    names = file_name_payloads()
    tail = ""
    for i, p in enumerate((*PAYLOADS, BIG)):
        name = names[i % len(names)]  # never the same name twice in a row: a new message
        body = f"{p.value},b\n1,2\n2,3\n".encode()  # no time column: the message echoes the header
        upload.set_input_files(files=[{"name": name.value, "mimeType": "text/csv", "buffer": body}])
        before = tail
        text = _wait_text(page.pg, PAGE_TEXT_JS, None,
                          lambda t, before=before: _after(t, "not fitted:") not in ("", before))
        tail = _after(text, "not fitted:")
        if name.visible not in tail[:120]:
            check.problems.append(f"upload {i}: the name (payload {name.id}) is not shown as text: "
                                  f"{tail[:160]!r}")
        if p.visible.lower().split(";")[0] not in tail.lower():  # (a ";" splits the header's names)
            check.problems.append(f"upload {i}: the header (payload {p.id}) is not shown as text: "
                                  f"{tail[:300]!r}")
        if p is BIG and len(tail) > SHORT:
            check.problems.append(f"upload {i}: the 100 kB header makes a {len(tail):,}-character message")
        check(f"upload {i}: name payload {name.id}, header payload {p.id}")
    # a value Panel's own widget refuses (not one of its options): its sentence goes to the alert
    for p in (PAYLOADS[1], BIG):
        assert page.pg.evaluate(SELECT_JS, ["recording length", p.value]), "no recording length select"
        alert = _wait_text(page.pg, TEXT_OF_JS, "alert-danger", lambda t: "sent to the page" in t)
        if p.visible not in alert:
            check.problems.append(f"recording length = payload {p.id}: not shown as text: {alert[:200]!r}")
        if len(alert) > SHORT:
            check.problems.append(f"recording length = payload {p.id}: an alert of {len(alert):,} characters")
        check(f"recording length = payload {p.id}")
    check.report()
