"""Fixtures of the browser tests: one dashboard server (``inscore dashboard``) and one chromium."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from support.server import ServerProcess

from inscore.fields import FIELDS

ROOT = Path(__file__).resolve().parents[2]
ARTIFACTS = ROOT / "artifacts"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]

#: Control label -> field name (the sidebar's inputs have id ``ic-<name>``).
LABELS = {f.label: f.name for f in FIELDS.values()}

#: JavaScript: {source name: [n points, signature]} of every dashboard ColumnDataSource in the page.
SOURCES_JS = """() => {
  const out = {};
  for (const doc of Bokeh.documents) {
    for (const m of doc._all_models.values()) {
      if (m.name && m.name.startsWith('src_')) {
        const y = m.data.y || m.data.hi; let s = 0;
        for (let i = 0; i < y.length; i += 7) s += y[i] * (1 + i % 13);
        out[m.name.slice(4)] = [m.data.t.length, s + (m.data.t.length ? m.data.t[m.data.t.length - 1] : 0)];
      }
    }
  }
  return out;
}"""


#: Pages each worker of the test server keeps built ahead (``--prepared-pages``; the serve
#: command's default is 20): the browser tests' pages come from the pool and from their own
#: request both, and an idle server does not build 40 pages nobody opens.
PREPARED_PAGES = 4


@pytest.fixture(scope="session")
def server_url():
    """Base URL of a dashboard served for this test session (``inscore dashboard``)."""
    with ServerProcess(prepared=PREPARED_PAGES, metrics=False, startup_timeout=60) as s:
        yield f"http://localhost:{s.port}/"


@pytest.fixture(scope="module")
def browser():
    """Headless Debian chromium driven by Playwright (per module: sync Playwright keeps an event
    loop running in this thread while it lives, which would break later asyncio tests)."""
    from playwright.sync_api import sync_playwright

    assert Path(CHROMIUM).exists(), "the browser tests need /usr/bin/chromium (scripts/install.sh --test)"
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


class Page:
    """A dashboard page with the helpers the tests use; console errors are collected."""

    def __init__(self, browser, url: str, viewport: tuple[int, int] = (1500, 1000)):
        self.pg = browser.new_page(viewport={"width": viewport[0], "height": viewport[1]})
        self.pg.set_default_timeout(15000)
        self.errors: list[str] = []
        self.pg.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.pg.on("pageerror", lambda e: self.errors.append(str(e)))
        self.pg.goto(url)
        self.pg.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0", timeout=30000)
        self.wait_sources(lambda s: s.get("est_x", [0])[0] > 0)

    def sources(self) -> dict:
        """{name: [points, signature]} of the sources now in the page."""
        return self.pg.evaluate(SOURCES_JS)

    def wait_sources(self, pred, timeout: float = 15.0) -> dict:
        """Poll :meth:`sources` until ``pred(sources)``; the last value (fails on timeout)."""
        deadline = time.time() + timeout
        while True:
            s = self.sources()
            if pred(s):
                return s
            assert time.time() < deadline, f"timed out; sources now {s}"
            time.sleep(0.05)

    def wait_change(self, key: str, before: dict, timeout: float = 15.0) -> dict:
        """Wait until source ``key`` differs from ``before[key]``."""
        return self.wait_sources(lambda s: key in s and s[key] != before.get(key), timeout)

    def control(self, label: str):
        """The native input labelled ``label`` (a field's label, e.g. ``"T1 (s)"``, or a choice)."""
        return self.pg.get_by_label(label, exact=True)

    def open_controls(self) -> None:
        """Open the sidebar's "All controls" on a narrow screen (a phone shows it closed; a wide
        screen has it open, without its summary)."""
        drawer = self.pg.locator("details.ic-all")
        drawer.wait_for(state="attached")
        if not drawer.evaluate("d => d.open"):
            self.pg.locator("summary.ic-all-summary").click()
        assert drawer.evaluate("d => d.open")

    def value_text(self, label: str) -> str:
        """The value shown beside a slider's label, e.g. ``"0.5"``."""
        name = LABELS[label]
        return self.pg.locator(f"output[for='ic-{name}']").inner_text()

    def press(self, label: str, key: str) -> None:
        """Move a slider with the keyboard, as a student can (commits like a release)."""
        c = self.control(label)
        c.focus()
        self.pg.keyboard.press(key)

    def tab(self, name: str) -> None:
        """Open a tab of the dashboard."""
        self.pg.get_by_text(name, exact=True).click()

    def shows(self, text: str, timeout: float = 15000) -> bool:
        """Wait until ``text`` is visible in the page (shadow DOM included)."""
        self.pg.get_by_text(text).first.wait_for(state="visible", timeout=timeout)
        return True

    def close(self) -> None:
        self.pg.close()


@pytest.fixture
def page(browser, server_url):
    """A fresh dashboard session."""
    p = Page(browser, server_url)
    yield p
    p.close()


@pytest.fixture
def open_page(browser, server_url):
    """``open_page(query="")``: a new session's page (closed after the test)."""
    pages = []

    def _open(query: str = "", viewport: tuple[int, int] = (1500, 1000)) -> Page:
        pages.append(Page(browser, server_url + query, viewport))
        return pages[-1]

    yield _open
    for p in pages:
        p.close()


@pytest.fixture(scope="session")
def artifacts() -> Path:
    """Where screenshots go (gitignored)."""
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS
