"""The Allan tab's upload in a real browser: a ~5 MB still recording goes over HTTP (not the
websocket) with a progress bar, reaches the page's session on the server that built it (two
worker processes behind the router), is fitted off the event loop, and a slider still answers
meanwhile. Screenshot: ``artifacts/allan_upload.png``."""

from __future__ import annotations

import time

import numpy as np
import pytest

import inscore

pytestmark = pytest.mark.browser

HEADER = ('"Time (s)","Acceleration x (m/s^2)","Acceleration y (m/s^2)","Acceleration z (m/s^2)",'
          '"Gyroscope x (rad/s)","Gyroscope y (rad/s)","Gyroscope z (rad/s)"')


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A 450 s still recording of the consumer grade at 100 Hz, phyphox's older layout: 5.2 MB."""
    sc = inscore.SENSOR_GRADES["consumer"].scenario(h=0.01)
    a, g = inscore.still_errors(sc, seed=4, duration=450.0)
    t = np.arange(len(a)) * sc.h
    path = tmp_path_factory.mktemp("upload") / "still phone.csv"
    np.savetxt(path, np.column_stack([t, a, a, a, g, g, g]), fmt="%.9E", delimiter=",",
               header=HEADER, comments="")
    assert 4e6 < path.stat().st_size < 6e6
    return path, sc


def test_a_5_mb_recording_is_uploaded_with_progress_and_fitted(page, recording, artifacts):
    path, sc = recording
    page.tab("Allan deviation")
    file_input = page.pg.locator("input[type=file]")
    file_input.wait_for(state="attached", timeout=30000)
    assert page.pg.get_by_label("Still recording to fit", exact=False).count() == 1
    # upload at 2 MB/s (as over a school's wifi): the bar moves for ~2.5 s
    cdp = page.pg.context.new_cdp_session(page.pg)
    cdp.send("Network.enable")
    cdp.send("Network.emulateNetworkConditions", {"offline": False, "latency": 0,
                                                  "downloadThroughput": -1, "uploadThroughput": 2_000_000})
    status = page.pg.locator("output[role=status]")
    bar = page.pg.locator("progress")
    file_input.set_input_files(str(path))
    seen = set()
    deadline = time.time() + 30
    while "received" not in status.inner_text():
        assert time.time() < deadline, status.inner_text()
        seen.add(bar.evaluate("el => el.value"))
        time.sleep(0.05)
    cdp.send("Network.emulateNetworkConditions", {"offline": False, "latency": 0,
                                                  "downloadThroughput": -1, "uploadThroughput": -1})
    assert any(0 < v < 100 for v in seen), seen              # the bar moved while uploading
    assert "still phone.csv received (5.2 MB)" in status.inner_text()
    # the page answers a slider while the fit runs on the engine's pool: the open tab's summary
    # (its bias sigma depends on T1) is redrawn
    summary = page.pg.get_by_text("h still at h =").first
    before = summary.inner_text()
    page.press("T1 (s)", "ArrowRight")
    deadline = time.time() + 20
    while summary.inner_text() == before:
        assert time.time() < deadline, "the slider's run did not reach the page"
        time.sleep(0.05)
    page.pg.get_by_text("Fitted:").first.wait_for(timeout=60000)
    text = page.pg.locator("pre").first.inner_text()
    assert "still phone.csv: Acceleration x (m/s^2)" in text and "IEEE Std 952 readings" in text
    nd = float(text.split("noise density ")[1].split(" ")[0])
    assert nd == pytest.approx(np.sqrt(sc.q1), rel=0.05)      # the consumer grade's 70 ug/rtHz
    page.pg.screenshot(path=str(artifacts / "allan_upload.png"))
    assert page.errors == []


def test_a_file_over_the_limit_is_one_sentence_and_never_sent(page, tmp_path):
    page.tab("Allan deviation")
    file_input = page.pg.locator("input[type=file]")
    file_input.wait_for(state="attached", timeout=30000)
    big = tmp_path / "six hours.csv"
    with big.open("wb") as f:
        f.truncate(31_000_000)                                # sparse: no 31 MB written
    sent = []
    page.pg.on("request", lambda r: sent.append(r.url) if "inscore-upload" in r.url else None)
    file_input.set_input_files(str(big))
    status = page.pg.locator("output[role=status]")
    page.pg.wait_for_function("() => true")
    deadline = time.time() + 10
    while "over the upload limit" not in status.inner_text():
        assert time.time() < deadline, status.inner_text()
        time.sleep(0.05)
    assert "six hours.csv has 31.0 MB, over the upload limit of 30.0 MB" in status.inner_text()
    assert sent == [] and page.errors == []
