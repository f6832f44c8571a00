"""Faults: the engine raising inside a session's callback shows the page's alert and the session
goes on; a server restarted (or killed) mid-session leaves a page that says it lost the
connection, in a real browser (Playwright + Debian's chromium).

The engine fault is injected with the serve command's documented test hook
``INSCORE_FAULT_FILE=PATH`` (app/server/serve.py: while PATH exists, inscore.simulate / run_filter
raise RuntimeError).
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from support.client import BokehClient, run
from support.server import NO_PAGES_AHEAD, ONE_PROCESS, ROOT, ServerProcess, free_port

from app.server.serve import DISCONNECT_MESSAGE

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
ARTIFACTS = ROOT / "artifacts"


def test_engine_fault_shows_the_alert_and_the_session_goes_on(tmp_path):
    fault = tmp_path / "engine-fault"
    with ServerProcess(*ONE_PROCESS, env={"INSCORE_FAULT_FILE": str(fault)}) as s:
        async def go():
            async with BokehClient(s.url) as c:
                await c.pull()
                await c.change_and_wait_data("r1", 1e-4)  # healthy
                fault.touch()
                msgid, n = await c.set_field("r1", 1e-3)
                deadline = time.monotonic() + 20
                while not c.alerts_since(n) and time.monotonic() < deadline:
                    await c.wait_for(lambda m: m.msgtype == "PATCH-DOC", since=len(c.messages), timeout=20)
                alerts = c.alerts_since(n)
                no_data = not any(c.is_data_patch(m) for m in c.messages[n:])
                fault.unlink()
                latency = await c.change_and_wait_data("r1", 1e-2)  # recovered
                c.check_no_traceback()
                return alerts, no_data, latency

        alerts, no_data, latency = run(go(), 120)
        log = s.log()
        assert s.alive()
    assert alerts and "The run failed" in alerts[-1], alerts
    assert no_data  # the last good plots stay
    assert latency < 20
    assert "injected engine fault" in log  # the traceback is in the server's log, not the page


def _browser():
    from playwright.sync_api import sync_playwright

    assert Path(CHROMIUM).exists(), "Debian's chromium is missing: bash scripts/install.sh --test"
    pw = sync_playwright().start()
    return pw, pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)


@pytest.mark.browser
@pytest.mark.parametrize("how", ["restart", "kill"])
def test_server_restart_mid_session_says_connection_lost(how):
    port = free_port()
    # the default processes: a SIGKILL of the router must end the worker that holds the page
    s = ServerProcess(*NO_PAGES_AHEAD, port=port, metrics=False).start()
    pw, browser = _browser()
    s2 = None
    try:
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(s.url, timeout=60_000)
        page.wait_for_selector("canvas", timeout=60_000)
        banner = page.locator("#inscore-connection-lost")
        assert banner.count() == 0
        if how == "kill":
            s.proc.send_signal(signal.SIGKILL)
            s.proc.wait(10)
        s.stop()
        banner.wait_for(state="visible", timeout=15_000)
        s2 = ServerProcess(*ONE_PROCESS, port=port, metrics=False).start()  # a server is back
        time.sleep(3)
        assert banner.is_visible()  # still says so: no silent freeze, no fake recovery
        text = banner.inner_text()
        ARTIFACTS.mkdir(exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / f"deploy-connection-lost-{how}.png"))
        # A reload gets a working page from the new server.
        page.reload(timeout=60_000)
        page.wait_for_selector("canvas", timeout=60_000)
        assert page.locator("#inscore-connection-lost").count() == 0
    finally:
        browser.close()
        pw.stop()
        s.stop()
        if s2 is not None:
            s2.stop()
    assert text == DISCONNECT_MESSAGE


def test_fault_hook_is_off_unless_set():
    env = os.environ.get("INSCORE_FAULT_FILE")
    assert env is None, "INSCORE_FAULT_FILE must not be set in the test environment"
    import inscore

    assert not getattr(inscore.simulate, "_inscore_fault_hook", False)
