"""The dashboard's smoke in a browser: serve it, open the page in Debian's chromium, move one
slider with the keyboard and wait for the new run's data to reach the page.

    .venv/bin/python scripts/smoke_page.py          # serves with this environment's inscore
    .venv/bin/python scripts/smoke_page.py --url http://localhost:5006/   # a server already up

Prints one line with the versions and the two waits; exits 1 with a sentence (and the server's
log) if the page did not load, the change did not arrive or the page logged an error.
``scripts/smoke.sh`` runs it on each Python after the engine tests.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
SLIDER = "duration (s)"  # a slider's label; its input has id ic-duration
#: JavaScript: the number of points of the estimate's source (``src_est_x``) and a signature of its values.
EST_JS = """() => {
  for (const doc of (window.Bokeh ? Bokeh.documents : []))
    for (const m of doc._all_models.values())
      if (m.name === 'src_est_x') {
        let s = 0; const y = m.data.y;
        for (let i = 0; i < y.length; i += 7) s += y[i] * (1 + i % 13);
        return [m.data.t.length, s];
      }
  return [0, 0];
}"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(log) -> tuple[subprocess.Popen, str]:
    """``inscore dashboard`` of this environment on a free port (one process, each page built in its
    request: no pool to fill first)."""
    port = free_port()
    exe = Path(sys.executable).parent / "inscore"
    proc = subprocess.Popen([str(exe), "dashboard", "--port", str(port), "--num-procs", "1",
                             "--prepared-pages", "0"], cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError("the dashboard exited before it answered /liveness")
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/liveness", timeout=2):
                return proc, f"http://localhost:{port}/"
        except OSError:
            time.sleep(0.3)
    raise RuntimeError("the dashboard did not answer /liveness within 120 s")


def stop_server(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)


def wait_for(page, pred, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while True:
        value = page.evaluate(EST_JS)
        if pred(value):
            return value
        if time.monotonic() > deadline:
            raise RuntimeError(f"{what} within {timeout:.0f} s (the estimate's source: {value})")
        time.sleep(0.05)


def drive(url: str) -> tuple[float, float]:
    """Open ``url``, wait for the plotted run, move the slider, wait for the new run: the two waits (s)."""
    from playwright.sync_api import sync_playwright

    if not Path(CHROMIUM).exists():
        raise RuntimeError(f"{CHROMIUM} is missing (scripts/install.sh --test installs Debian's chromium)")
    errors: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1500, "height": 1000})
            page.set_default_timeout(30000)
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            t0 = time.monotonic()
            page.goto(url)
            before = wait_for(page, lambda v: v[0] > 0, 60, "the page showed no estimate")
            t_page = time.monotonic() - t0
            shown = page.locator("output[for='ic-duration']").inner_text()
            slider = page.get_by_label(SLIDER, exact=True)
            slider.focus()
            t1 = time.monotonic()
            page.keyboard.press("ArrowLeft")
            wait_for(page, lambda v: v[0] > 0 and v != before, 30,
                     "the slider's change did not reach the page")
            t_change = time.monotonic() - t1
            after = page.locator("output[for='ic-duration']").inner_text()
            if after == shown:
                raise RuntimeError(f"the slider's value still reads {shown!r} after the change")
        finally:
            browser.close()
    if errors:
        raise RuntimeError(f"the page logged errors: {errors[:3]}")
    return t_page, t_change


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--url", help="open this server's page instead of starting one")
    args = ap.parse_args(argv)
    import bokeh
    import panel

    versions = (f"Python {sys.version_info.major}.{sys.version_info.minor}, bokeh {bokeh.__version__}, "
                f"panel {panel.__version__}")
    with tempfile.TemporaryFile() as log:
        proc = None
        try:
            if args.url:
                url = args.url
            else:
                proc, url = start_server(log)
            t_page, t_change = drive(url)
        except Exception as e:  # one sentence and the server's log, not a traceback
            if proc is not None:
                stop_server(proc)
            log.seek(0)
            tail = log.read().decode(errors="replace")[-3000:]
            log_text = f"\n--- server log ---\n{tail}" if tail else ""
            print(f"smoke_page: FAILED on {versions}: {e}{log_text}", file=sys.stderr)
            return 1
        if proc is not None:
            stop_server(proc)
    print(f"smoke_page: {versions}: page with data in {t_page:.1f} s, "
          f"a slider change reached it in {t_change:.1f} s, no page errors")
    return 0


if __name__ == "__main__":
    sys.exit(main())
