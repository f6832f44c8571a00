"""inscore.cli.sensors and inscore.sensors.recording: the sensor commands, the phone apps'
exports (phyphox's two layouts, three flavours and zip; Sensor Logger's CSVs and zip; real
exports in tests/data), the fit."""

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

import inscore
from inscore.cli import sensors as sensor_cli
from inscore.sensors import SENSOR_GRADES
from inscore.sensors.allan import still_errors
from inscore.sensors.recording import Series, parse_export, parse_recording, read_recording

DATA = Path(__file__).parent / "data"
REAL_PHYPHOX = DATA / "phyphox-gyroscope" / "Raw Data.csv"
REAL_LOGGER = [DATA / "sensor-logger" / "Accelerometer.csv", DATA / "sensor-logger" / "Gyroscope.csv"]

PHYPHOX_HEADER = ('"Time (s)","Acceleration x (m/s^2)","Acceleration y (m/s^2)",'
                  '"Acceleration z (m/s^2)"')


def write_phyphox(path, t, a, g, flavour="comma"):
    """The layout phyphox's CSV export writes (one file with both sensors here)."""
    sep = {"comma": ",", "tab": "\t", "semicolon": ";"}[flavour]
    names = ["Time (s)", "Acceleration x (m/s^2)", "Acceleration y (m/s^2)",
             "Acceleration z (m/s^2)", "Gyroscope x (rad/s)", "Gyroscope y (rad/s)",
             "Gyroscope z (rad/s)"]
    rows = [sep.join(f'"{n}"' for n in names)]
    for row in zip(t, a, 0 * a, a + 9.81, g, 0 * g, 0 * g, strict=True):
        text = sep.join(f"{v:.9E}" for v in row)
        rows.append(text.replace(".", ",") if flavour == "semicolon" else text)
    path.write_text("\n".join(rows) + "\n")


def recording(sc, seed, duration):
    a, g = still_errors(sc, seed=seed, duration=duration)
    t = np.arange(len(a)) * sc.h
    return {"accel": Series("accel", t, a, "synthetic a"), "gyro": Series("gyro", t, g, "synthetic g")}


CASES = {
    "consumer": (SENSOR_GRADES["consumer"].scenario(), 3600.0),
    "gis-low": (SENSOR_GRADES["gis-low"].scenario(), 3600.0),
    "lab (h = 0.002 s)": (inscore.Scenario(h=0.002), 600.0),   # T2 = 100 h: the sampled AR(1)
    #                                                             is close to the closed form
    "T20": (inscore.Scenario(q1=1e-4, q2=1e-5, T1=20.0, q3=1e-6, q4=1e-8, T2=20.0), 3600.0),
    "white only": (SENSOR_GRADES["tactical"].scenario(q2=0.0, q4=0.0), 1800.0),
}


@pytest.mark.parametrize("case", list(CASES))
def test_fit_recovers_q_and_T_within_its_intervals(case):
    """The 95 % intervals hold the truth in at least 4 of 5 recordings (measured coverage of
    the method over 40 recordings per case: 87-100 %, see inscore.sensors.fit)."""
    sc, duration = CASES[case]
    inside: dict[tuple, int] = {}
    for seed in range(5):
        fits = inscore.fit_recording(recording(sc, seed=seed, duration=duration))
        for key, truth in (("accel", (sc.q1, sc.q2, sc.T1)), ("gyro", (sc.q3, sc.q4, sc.T2))):
            f = fits[key]
            assert f.q_white.high / f.q_white.low < 1.2           # white noise is pinned down
            got = (f.q_white, f.q_bias, f.T)
            if truth[1] == 0:
                assert f.q_bias is None and f.fields()["q2" if key == "accel" else "q4"] == 0.0
                got, truth = got[:1], truth[:1]
            else:
                assert f.q_bias is not None, (key, seed)
            for i, (p, x) in enumerate(zip(got, truth, strict=True)):
                inside[key, i] = inside.get((key, i), 0) + p.contains(x)
    assert min(inside.values()) >= 4, inside


def test_phyphox_file_parses_in_its_three_flavours(tmp_path):
    sc = SENSOR_GRADES["consumer"].scenario(h=0.01)
    a, g = still_errors(sc, seed=1, duration=20.0)
    t = np.arange(len(a)) * sc.h
    for flavour in ("comma", "tab", "semicolon"):
        p = tmp_path / f"phyphox-{flavour}.csv"
        write_phyphox(p, t, a, g, flavour)
        rec = read_recording(p)
        assert set(rec) == {"accel", "gyro"}
        assert np.allclose(rec["accel"].y, a, rtol=1e-8, atol=1e-15)
        assert np.allclose(rec["gyro"].t, t) and rec["gyro"].h == pytest.approx(0.01)
    z = read_recording(tmp_path / "phyphox-comma.csv", axis="z")
    assert np.allclose(z["accel"].y, a + 9.81)


def test_plain_t_a_omega_and_separate_phyphox_files(tmp_path):
    p = tmp_path / "plain.csv"
    p.write_text("t,a,omega\n0,0.1,0.01\n0.01,0.2,0.02\n0.02,0.3,0.03\n")
    rec = read_recording(p)
    assert rec["accel"].y.tolist() == [0.1, 0.2, 0.3] and rec["gyro"].y.tolist() == [0.01, 0.02, 0.03]
    acc, gyr = tmp_path / "Accelerometer.csv", tmp_path / "Gyroscope.csv"
    acc.write_text(PHYPHOX_HEADER + "\n0,1,2,3\n0.5,1,2,3\n")
    gyr.write_text('"Time (s)","Gyroscope x (rad/s)","Gyroscope y (rad/s)","Gyroscope z (rad/s)"\n'
                   "0,4,5,6\n0.4,4,5,6\n")
    both = read_recording([acc, gyr])
    assert both["accel"].h == 0.5 and both["gyro"].h == pytest.approx(0.4)


def test_fit_sensor_command_writes_the_scenario_fields(tmp_path, capsys):
    sc = SENSOR_GRADES["gis-mid"].scenario(h=0.02)
    a, g = still_errors(sc, seed=3, duration=1200.0)
    p = tmp_path / "still.csv"
    write_phyphox(p, np.arange(len(a)) * sc.h, a, g)
    out = tmp_path / "fields.json"
    assert sensor_cli.main(["fit-sensor", str(p), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "95% intervals" in text and "VRW" in text and "ARW" in text
    fields = json.loads(out.read_text())
    assert set(fields) == {"q1", "q2", "T1", "q3", "q4", "T2"}
    assert fields["q1"] == pytest.approx(sc.q1, rel=0.05)
    assert inscore.Scenario.from_dict(fields).q3 == pytest.approx(sc.q3, rel=0.05)


def bad(tmp_path, capsys, text, *extra, name="bad.csv"):
    p = tmp_path / name
    p.write_text(text)
    code = sensor_cli.main(["fit-sensor", str(p), *extra])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert "Traceback" not in err and len(err.splitlines()) == 1
    return err


def test_bad_files_get_one_sentence_and_exit_2(tmp_path, capsys):
    assert "no time column" in bad(tmp_path, capsys, "time,a\n0,1\n1,2\n")
    assert "no sensor column" in bad(tmp_path, capsys, '"Time (s)","Pressure (hPa)"\n0,1\n1,2\n')
    rows = "".join(f"{i * 0.01},{np.sin(i)},{np.cos(i)}\n" for i in range(300))
    err = bad(tmp_path, capsys, "t,a,omega\n" + rows.replace("0.05,", "0.03,", 1))
    assert "time is not increasing at line 7" in err
    nan_rows = rows.split("\n")
    nan_rows[10] = "0.1,,0.5"
    err = bad(tmp_path, capsys, "t,a,omega\n" + "\n".join(nan_rows))
    assert "line 12 has an empty or non-numeric value (NaN)" in err
    err = bad(tmp_path, capsys, "t,a,omega\n" + rows, "--tau-max", "10")
    assert "2.99 s of data is too short for tau up to 10 s" in err and "100 s" in err
    assert "too short" in bad(tmp_path, capsys, "t,a,omega\n0,1,2\n0.1,1,2\n0.2,1,2\n")
    assert "empty" in bad(tmp_path, capsys, "")
    assert "no samples" in bad(tmp_path, capsys, "t,a\n")
    code = sensor_cli.main(["fit-sensor", str(tmp_path / "missing.csv")])
    assert code == 2 and "cannot be read" in capsys.readouterr().err


def test_sensors_lists_every_grade_with_its_source(capsys):
    assert sensor_cli.main(["sensors"]) == 0
    out = capsys.readouterr().out
    for name, g in SENSOR_GRADES.items():
        assert f"{name}: {g.label}" in out
    assert "gnss_ins_sim/sim/imu_model.py" in out and "rtk:" in out


def test_allan_command_writes_the_curve(tmp_path, capsys):
    out = tmp_path / "adev.csv"
    assert sensor_cli.main(["allan", "--sensor", "tactical", "--duration", "200", "--out",
                            str(out)]) == 0
    assert "0.15 °/√h" in capsys.readouterr().out
    data = np.genfromtxt(out, delimiter=",", names=True)
    assert data["tau"][0] == pytest.approx(0.01)
    assert np.all(np.abs(data["gyro_adev"][:5] / data["gyro_closed_form"][:5] - 1) < 0.05)
    assert sensor_cli.main(["allan", "--sensor", "tactical", "--out", str(tmp_path / "a.txt")]) == 2
    with pytest.raises(SystemExit) as e:
        sensor_cli.main(["allan", "--duration", "-5"])
    assert e.value.code == 2


def test_grade_fields_for_run():
    f = sensor_cli.grade_fields("tactical", "gnss", h=0.01)
    sc = inscore.Scenario(**{**f, "q1": 1e-3})                # an explicit flag wins
    assert sc.q1 == 1e-3 and sc.T2 == 3600.0 and sc.aid_interval == 1.0
    assert sc.r1 == pytest.approx(4.0)
    assert sensor_cli.grade_fields() == {}
    with pytest.raises(inscore.InscoreValueError, match="sensor = 'nope'"):
        sensor_cli.grade_fields("nope")


# --------------------------------------------------------------------------- the apps' exports
def rows(t, *cols, sep=",", comma=False):
    out = []
    for row in zip(t, *cols, strict=True):
        text = sep.join(f"{v:.9E}" for v in row)
        out.append(text.replace(".", ",") if comma else text)
    return "\n".join(out) + "\n"


def still(n=400, h=0.01, seed=0):
    rng = np.random.default_rng(seed)
    return np.arange(n) * h, 1e-3 * rng.standard_normal(n), 1e-4 * rng.standard_normal(n)


@pytest.mark.parametrize("flavour", ["comma", "tab", "semicolon"])
def test_phyphox_current_layout_one_file_per_sensor(tmp_path, flavour):
    """phyphox's current export: "Time (s)","X (rad/s)",... in Gyroscope.csv and "X (m/s^2)"
    in Accelerometer.csv (the unit tells the sensor), in each of its three CSV flavours."""
    t, a, g = still()
    sep = {"comma": ",", "tab": "\t", "semicolon": ";"}[flavour]
    comma = flavour == "semicolon"
    head = sep.join(f'"{c}"' for c in ("Time (s)", "X (rad/s)", "Y (rad/s)", "Z (rad/s)"))
    (tmp_path / "Gyroscope.csv").write_text(head + "\n" + rows(t, g, 2 * g, 3 * g, sep=sep, comma=comma))
    head = sep.join(f'"{c}"' for c in ("Time (s)", "X (m/s^2)", "Y (m/s^2)", "Z (m/s^2)"))
    (tmp_path / "Accelerometer.csv").write_text(head + "\n" + rows(t, a, a, a + 9.81, sep=sep, comma=comma))
    rec = read_recording([tmp_path / "Accelerometer.csv", tmp_path / "Gyroscope.csv"], axis="y")
    assert np.allclose(rec["gyro"].y, 2 * g, rtol=1e-8) and np.allclose(rec["accel"].y, a, rtol=1e-8)
    assert rec["gyro"].source == "Gyroscope.csv: Y (rad/s)" and rec["gyro"].h == pytest.approx(0.01)
    # the unit decides, not the file name: a renamed file still reads as a gyro
    (tmp_path / "Gyroscope.csv").rename(tmp_path / "still.csv")
    assert set(read_recording(tmp_path / "still.csv")) == {"gyro"}


def test_linear_acceleration_and_units_are_converted(tmp_path):
    t, a, g = still()
    p = tmp_path / "Raw Data.csv"
    p.write_text('"Time (s)","Linear Acceleration x (m/s^2)","Linear Acceleration y (m/s^2)",'
                 '"Linear Acceleration z (m/s^2)","Absolute acceleration (m/s^2)"\n'
                 + rows(t, a, a, a, np.abs(a)))
    assert np.allclose(read_recording(p)["accel"].y, a)
    p.write_text("Time (ms),X (deg/s),X (g)\n" + rows(1000 * t, np.degrees(g), a / 9.80665))
    rec = read_recording(p)
    assert np.allclose(rec["gyro"].y, g) and np.allclose(rec["accel"].y, a)
    assert rec["gyro"].h == pytest.approx(0.01)


def test_sensor_logger_csv_the_file_name_tells_the_sensor(tmp_path):
    t, a, g = still()
    ns = 1_760_565_906_248_623_000 + np.round(t * 1e9)
    body = "".join(f"{int(n)},{s:.9f},{z:.9g},{y:.9g},{x:.9g}\n"
                   for n, s, z, y, x in zip(ns, t + 0.1, 3 * g, 2 * g, g, strict=True))
    (tmp_path / "Gyroscope.csv").write_text("time,seconds_elapsed,z,y,x\n" + body)
    rec = read_recording(tmp_path / "Gyroscope.csv", axis="x")
    assert np.allclose(rec["gyro"].y, g) and np.allclose(rec["gyro"].t, t + 0.1)
    assert np.allclose(read_recording(tmp_path / "Gyroscope.csv", axis="z")["gyro"].y, 3 * g)
    # Sensor Logger's older header names the sensor and the unit in the column
    (tmp_path / "old.csv").write_text("time,seconds_elapsed,GYROSCOPE Z (rad/s),GYROSCOPE Y (rad/s),"
                                      "GYROSCOPE X (rad/s)\n" + body)
    assert np.allclose(read_recording(tmp_path / "old.csv")["gyro"].y, g)
    # without a unit and under another name, nothing tells the sensor: one sentence says so
    (tmp_path / "Gyroscope.csv").rename(tmp_path / "still.csv")
    with pytest.raises(inscore.InscoreValueError, match="no unit.*name the file Accelerometer.csv"):
        read_recording(tmp_path / "still.csv")
    # gravity (m/s^2, but the phone's filtered estimate) and other sensors are refused
    (tmp_path / "Gravity.csv").write_text('"Time (s)","X (m/s^2)","Y (m/s^2)","Z (m/s^2)"\n'
                                          + rows(t, a, a, a))
    with pytest.raises(inscore.InscoreValueError, match="gravity estimate"):
        read_recording(tmp_path / "Gravity.csv")
    (tmp_path / "Magnetometer.csv").write_text("time,seconds_elapsed,z,y,x\n" + body)
    with pytest.raises(inscore.InscoreValueError, match="another sensor"):
        read_recording(tmp_path / "Magnetometer.csv")


def zipped(members: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name, data)
    return buf.getvalue()


def test_zip_exports_are_read_member_by_member(tmp_path):
    """phyphox's zip (one CSV per sensor and meta/) and Sensor Logger's zip (its real files and
    the sensors it adds: Gravity, Magnetometer, Metadata) give the accelerometer and the gyro."""
    t, a, g = still()
    phyphox = zipped({
        "Accelerometer.csv": ('"Time (s)","X (m/s^2)","Y (m/s^2)","Z (m/s^2)"\n' + rows(t, a, a, a)).encode(),
        "Gyroscope.csv": ('"Time (s)","X (rad/s)","Y (rad/s)","Z (rad/s)"\n' + rows(t, g, g, g)).encode(),
        "Magnetometer.csv": '"Time (s)","X (µT)","Y (µT)","Z (µT)"\n0,1,2,3\n'.encode(),
        "meta/device.csv": b'"property","value"\n"deviceModel","phone"\n',
        "meta/time.csv": b'"event","experiment time"\n"START",0\n'})
    p = tmp_path / "Acceleration and gyro 2025-01-01.zip"
    p.write_bytes(phyphox)
    rec = read_recording(p)
    assert np.allclose(rec["accel"].y, a) and np.allclose(rec["gyro"].y, g)
    assert rec["gyro"].source.startswith("Acceleration and gyro 2025-01-01.zip/Gyroscope.csv")
    logger = {f.name: f.read_bytes() for f in REAL_LOGGER}
    logger["Gravity.csv"] = logger["Accelerometer.csv"]
    logger["Magnetometer.csv"] = logger["Gyroscope.csv"]
    logger["Metadata.csv"] = b"version,device name,recording time\n3,iPhone,2025\n"
    rec = parse_export(zipped(logger), "2025-10-16_sensorlogger.zip")   # a zip told by its bytes
    direct = read_recording(REAL_LOGGER)
    for key in ("accel", "gyro"):
        assert np.array_equal(rec[key].y, direct[key].y), key
    with pytest.raises(inscore.InscoreValueError, match="no accelerometer or gyro CSV"):
        parse_export(zipped({"Location.csv": b"time,seconds_elapsed,latitude\n1,0,5\n"}), "gps.zip")
    with pytest.raises(inscore.InscoreValueError, match="not a readable zip"):
        parse_export(b"PK\x03\x04 truncated", "broken.zip")
    with pytest.raises(inscore.InscoreValueError, match="not a text file"):
        parse_recording(b"\x89PNG\r\n\x1a\n\0\0\0", "photo.csv")


def test_real_exports_are_read_and_fitted(capsys):
    """Two real exports (tests/data/README.md gives their sources and licences): phyphox's
    older layout and Sensor Logger's CSVs, read and fitted by the command."""
    rec = read_recording(REAL_PHYPHOX)
    assert set(rec) == {"gyro"} and len(rec["gyro"].t) == 1170
    assert rec["gyro"].h == pytest.approx(0.00997, rel=1e-3)
    assert rec["gyro"].y[0] == pytest.approx(1.419502217e-2)
    logger = read_recording(REAL_LOGGER)
    assert set(logger) == {"accel", "gyro"} and len(logger["gyro"].t) == 1038
    assert logger["gyro"].y[0] == pytest.approx(-0.539340615272522)   # the x column, not the first
    assert logger["gyro"].t[0] == pytest.approx(0.103623046875)       # seconds_elapsed
    for paths in ([REAL_PHYPHOX], REAL_LOGGER):
        assert sensor_cli.main(["fit-sensor", *map(str, paths)]) == 0
        out = capsys.readouterr().out
        assert "q3 (white)" in out and "ARW" in out


def test_fit_sensor_progress_bar_only_when_asked(capsys):
    """Off a terminal (the tests' captured output) the bar is shown only with --progress: a
    line per step, up to 100 %; the figures on stdout are the same either way."""
    assert sensor_cli.main(["fit-sensor", *map(str, REAL_LOGGER)]) == 0
    quiet = capsys.readouterr()
    assert quiet.err == ""
    assert sensor_cli.main(["fit-sensor", *map(str, REAL_LOGGER), "--progress"]) == 0
    loud = capsys.readouterr()
    lines = loud.err.strip().splitlines()
    assert lines[-1].startswith("gyro fit: 100%") and any(ln.startswith("parsing:") for ln in lines)
    assert loud.out == quiet.out


def test_read_recording_reports_progress(tmp_path):
    t, a, g = still(n=20_000)
    p = tmp_path / "Gyroscope.csv"
    p.write_text('"Time (s)","X (rad/s)","Y (rad/s)","Z (rad/s)"\n' + rows(t, g, g, g))
    seen = []
    read_recording(p, progress=lambda f, what: seen.append((f, what)))
    fractions = [f for f, _ in seen]
    assert fractions and fractions == sorted(fractions) and 0 < fractions[-1] <= 1.0
