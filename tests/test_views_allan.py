"""app.views.allan: the Allan tab builds, prepares from a run-like object off the loop, shows."""

from types import SimpleNamespace

import numpy as np
import pytest

import inscore
from app.views import TabView
from app.views.allan import UPLOAD_LIMIT_BYTES, AllanView
from inscore.sensors.allan import still_errors


class Ctx:
    def __init__(self):
        self.reruns = 0

    def rerun(self):
        self.reruns += 1


def run_like(sc, seed=0):
    sim = inscore.simulate(sc, seed=seed)
    return SimpleNamespace(scenario=sc, tuning=inscore.Tuning(), mode="direct", sim=sim,
                           est=inscore.run_filter(sim), values={"seed": seed})


@pytest.fixture
def view():
    v = AllanView()
    ctx = Ctx()
    content = v.build(ctx)
    assert content is not None
    return v, ctx


def test_builds_prepares_and_shows(view):
    v, _ = view
    assert isinstance(v, TabView) and v.title and "Try this" in v.text
    sc = inscore.SENSOR_GRADES["consumer"].scenario(duration=10.0)
    payload = v.prepare(run_like(sc))
    v.show(payload)
    for name, nd in (("accel", np.sqrt(sc.q1)), ("gyro", np.sqrt(sc.q3))):
        src = v._src[name]
        tau = np.asarray(src["sim"].data["tau"])
        assert tau[0] == pytest.approx(sc.h) and tau[-1] >= 250     # an hour's recording
        assert len(src["sim10"].data["tau"]) > 5 and src["sim10"].data["tau"][0] == pytest.approx(sc.h / 10)
        assert src["one"].data["adev"][0] == pytest.approx(nd, rel=0.1)
        assert len(src["cf"].data["tau"]) == 120 and len(src["ds"].data["tau"]) == 2
        assert v._box[name].visible and v._box[name].left < 1.9 * sc.T1 < v._box[name].right
        # h-invariance on screen: the h/10 curve lies on the h curve where both exist
        common = np.intersect1d(np.round(tau, 9), np.round(src["sim10"].data["tau"], 9))
        a = np.interp(common, tau, src["sim"].data["adev"])
        b = np.interp(common, src["sim10"].data["tau"], src["sim10"].data["adev"])
        assert np.all(np.abs(a / b - 1) < 0.2)
    assert "VRW" in v.summary.object and "ARW" in v.summary.object


def test_each_sensors_curves_are_allan_deviations_and_kept_on_its_own_fields():
    """The tab's curves are those of ``inscore.allan_deviation`` (at h, and at h/10 over
    FINE_FRACTION of the length), kept per sensor: a T1 change computes the accelerometer's
    again and reuses the gyro's."""
    from app.views import allan as mod

    sc = inscore.Scenario(T1=0.8, q2=0.3)
    fine = sc.replace(h=sc.h / 10, aid_interval=sc.h / 10)
    key = (sc.h, sc.q1, sc.q2, sc.q3, sc.q4, sc.T1, sc.T2, sc.discretization)
    mod._sensor_curves.cache_clear()
    got = mod._curves(key, 120.0, 3)
    want = (inscore.allan_deviation(sc, duration=120.0, seed=3),
            inscore.allan_deviation(fine, duration=120.0 * mod.FINE_FRACTION, seed=3))
    for name in ("accel", "gyro"):
        for curve, res in zip(got[name], want, strict=True):
            ref = getattr(res, name)
            assert np.array_equal(curve.tau, ref.tau) and np.array_equal(curve.adev, ref.adev)
            assert np.array_equal(curve.edf, ref.edf)
    mod._curves(key[:5] + (2.0,) + key[6:], 120.0, 3)  # T1 moved
    info = mod._sensor_curves.cache_info()
    assert (info.hits, info.misses) == (1, 3)


def test_length_control_reruns_and_changes_the_recording(view):
    v, ctx = view
    v.length.value = "10 minutes"
    assert ctx.reruns == 1
    v.show(v.prepare(run_like(inscore.Scenario(duration=5.0))))
    assert v._src["gyro"]["sim"].data["tau"][-1] <= 60.0
    assert not v._box["gyro"].visible or v._box["gyro"].right > 0


def test_upload_is_fitted_and_bad_uploads_are_one_sentence(view):
    """An upload (what app.server.upload hands to the tab) is parsed and fitted; a bad or too big
    file is one sentence; names and headers from the file are shown escaped."""
    v, ctx = view
    sc = inscore.SENSOR_GRADES["gis-low"].scenario(h=0.05)
    a, g = still_errors(sc, seed=2, duration=150.0)
    t = np.arange(len(a)) * sc.h
    text = "t,a,omega\n" + "".join(f"{x:.5f},{y:.6e},{z:.6e}\n" for x, y, z in zip(t, a, g, strict=True))
    assert "fitted" in v.receive_upload("still <b>1</b>.csv", text.encode())
    v.show(v.prepare(run_like(inscore.Scenario(duration=5.0))))
    out = v.fit_out.object
    assert "q1 (white)" in out and "Scenario fields" in out and "IEEE Std 952 readings" in out
    assert "still &lt;b&gt;1&lt;/b&gt;.csv" in out and "<b>1</b>" not in out
    assert len(v._src["accel"]["rec"].data["tau"]) > 3
    v.receive_upload("bad.csv", b'time,"<img src=x onerror=alert(1)>"\n0,1\n')
    v.show(v.prepare(run_like(inscore.Scenario(duration=5.0))))
    out = v.fit_out.object
    assert "not fitted" in out and "no time column" in out and "<img" not in out and "&lt;img" in out
    assert "\n" not in out
    assert v._src["accel"]["rec"].data["tau"] == []        # the last upload's (none) on screen
    v.receive_upload("big.csv", b"t,a\n" + b"0,0\n" * (UPLOAD_LIMIT_BYTES // 4 + 1))
    v.show(v.prepare(run_like(inscore.Scenario(duration=5.0))))
    assert "over the upload limit" in v.fit_out.object


def test_a_zip_export_is_fitted(view):
    """A phone app's zip export (here Sensor Logger's real CSVs of tests/data, zipped)."""
    import io
    import zipfile
    from pathlib import Path

    v, _ = view
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name in ("Accelerometer.csv", "Gyroscope.csv"):
            z.write(Path(__file__).parent / "data" / "sensor-logger" / name, name)
    v.receive_upload("recording.zip", buf.getvalue())
    v.show(v.prepare(run_like(inscore.Scenario(duration=5.0))))
    assert "recording.zip/Accelerometer.csv: x" in v.fit_out.object
    assert "recording.zip/Gyroscope.csv: x" in v.fit_out.object


def test_the_summary_has_the_ieee_bias_instability(view):
    v, _ = view
    v.show(v.prepare(run_like(inscore.SENSOR_GRADES["consumer"].scenario(duration=10.0))))
    assert "IEEE bias instability (flat minimum / 0.664): accel" in v.summary.object
