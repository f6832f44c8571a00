"""Cost of the Allan view (an hour-long still recording at h and at h/10, ADEV, closed form) and
of fitting a long real recording (a 6-hour still recording at 100 Hz, as files).

    python benchmarks/allan.py                   # both parts
    python benchmarks/allan.py --quick           # 5 repetitions of the view
    python benchmarks/allan.py --only recording  # the 6-hour recording alone
    python benchmarks/allan.py --write-results   # and rewrite its section of benchmarks/RESULTS.md

The recording part writes a 6-hour still recording of the consumer grade at 100 Hz (2,160,001
samples per sensor) as phyphox's Accelerometer.csv and Gyroscope.csv (about 140 MB each), then
times what ``inscore fit-sensor`` does with them: reading and parsing the two files, and the
Allan deviations, IEEE readings and fits (target: <= 10 s together). Exits 1 if that is over
twice the target.

Times ``AllanView.prepare`` (the worker-thread part of the tab: two recordings drawn, four
overlapping ADEVs, closed forms, the -1/2 line), with its curve cache cleared and a new seed
every repetition (so every repetition draws and computes; only Greenhall's edf, which depends
on the lengths alone, stays cached as in a dashboard after its first Allan view), for the lab
IMU and two grades at h = 0.01 s, and the lab at h = 0.005 s, and prints p50 / p95 in ms
against the dashboard's latency target (p95 <= 500 ms for 1e6 steps).
Also the parts: drawing the errors (``still_errors``) and the ADEV of one series.
Exits 1 if a p95 is over twice the target (a generous margin for a busy machine).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

import inscore
from app.views import allan as view_mod
from inscore.sensors.allan import allan_of_series, still_errors

TARGET_P95_MS = 500.0
#: Reading and fitting a 6-hour recording at 100 Hz (s).
TARGET_RECORDING_S = 10.0
RESULTS = Path(__file__).parent / "RESULTS.md"
SECTION = "Allan deviation: fitting a 6-hour recording (benchmarks/allan.py)"


def _times(fn, reps):
    fn(10_000)
    out = []
    for i in range(reps):
        t0 = time.perf_counter()
        fn(i)
        out.append(1e3 * (time.perf_counter() - t0))
    return np.percentile(out, 50), np.percentile(out, 95)


def view_benchmark(reps: int) -> bool:
    """The Allan view's prepare, per case: p50 / p95 (ms); True when within twice the target."""
    view = view_mod.AllanView()
    view.build(SimpleNamespace(rerun=lambda: None))
    worst = 0.0
    print(f"Allan view, 1 h still recording + h/10 over {3600 * view_mod.FINE_FRACTION:g} s, "
          f"{reps} repetitions (ms)")
    cases = (("lab", 0.01), ("consumer", 0.01), ("tactical", 0.01), ("lab", 0.005))
    for name, h in cases:
        sc = inscore.SENSOR_GRADES[name].scenario(h=h, duration=10.0)

        def once(i, sc=sc):
            view_mod._sensor_curves.cache_clear()
            run = SimpleNamespace(scenario=sc, tuning=None, mode="direct", sim=None, est=None,
                                  values={"seed": i + 1})
            view.prepare(run)

        p50, p95 = _times(once, reps)
        worst = max(worst, p95)
        n = int(3600 / h) + 1
        print(f"  {name:<9} h = {h:<6g} {n:>9,} samples: prepare p50 {p50:6.0f}  p95 {p95:6.0f}"
              f"  (target p95 <= {TARGET_P95_MS:.0f})")
    sc = inscore.Scenario()
    p50, _ = _times(lambda i: still_errors(sc, seed=i, duration=3600.0), reps)
    a, _g = still_errors(sc, seed=0, duration=3600.0)
    q50, _ = _times(lambda i: allan_of_series(a, sc.h), reps)
    print(f"  parts at h = 0.01: still_errors (2 series of 360,001) {p50:.0f} ms, "
          f"ADEV of one series {q50:.0f} ms")
    ok = worst <= 2 * TARGET_P95_MS
    print(f"worst p95 {worst:.0f} ms: {'ok' if worst <= TARGET_P95_MS else 'over the target'}"
          f"{'' if ok else ' by more than 2x'}")
    return ok


def _write_csv(path: Path, t: np.ndarray, y: np.ndarray, unit: str) -> None:
    """phyphox's current layout: "Time (s)","X (unit)","Y (unit)","Z (unit)"."""
    header = ",".join(f'"{c}"' for c in ("Time (s)", f"X ({unit})", f"Y ({unit})", f"Z ({unit})"))
    cols = np.column_stack([t, y, np.roll(y, 1), np.roll(y, 2)])
    try:
        import pandas as pd

        with path.open("w") as f:
            f.write(header + "\n")
            pd.DataFrame(cols).to_csv(f, header=False, index=False, float_format="%.9E")
    except ImportError:
        np.savetxt(path, cols, fmt="%.9E", delimiter=",", header=header, comments="")


def recording_benchmark(hours: float = 6.0, rate: float = 100.0, grade: str = "consumer") -> dict:
    """Write a still recording of ``hours`` at ``rate`` Hz as two phyphox CSVs, then time reading
    them and fitting them (s); the figures, as a dict."""
    from inscore.cli.sensors import FitProgress
    from inscore.sensors.fit import fit_recording
    from inscore.sensors.recording import read_recording

    sc = inscore.SENSOR_GRADES[grade].scenario(h=1.0 / rate)
    a, g = still_errors(sc, seed=1, duration=hours * 3600.0)
    t = np.arange(len(a)) / rate
    with tempfile.TemporaryDirectory() as d:
        paths = [Path(d) / "Accelerometer.csv", Path(d) / "Gyroscope.csv"]
        t0 = time.perf_counter()
        _write_csv(paths[0], t, a, "m/s^2")
        _write_csv(paths[1], t, g, "rad/s")
        t_write = time.perf_counter() - t0
        size = sum(p.stat().st_size for p in paths)
        bar = FitProgress()            # the bar fit-sensor shows, on stderr
        t0 = time.perf_counter()
        rec = read_recording(paths, progress=bar.reading)
        t_read = time.perf_counter() - t0
        fits = fit_recording(rec, progress=bar.fitting)
        t_fit = time.perf_counter() - t0 - t_read
        bar.close()
    nd = {k: f.ieee.noise_density for k, f in fits.items()}
    return {"samples": len(a), "bytes": size, "write_s": t_write, "read_s": t_read, "fit_s": t_fit,
            "total_s": t_read + t_fit, "grade": grade, "hours": hours, "rate": rate,
            "nd_ratio": {"accel": nd["accel"] / np.sqrt(sc.q1), "gyro": nd["gyro"] / np.sqrt(sc.q3)}}


def recording_lines(r: dict) -> list[str]:
    """The recording benchmark's figures as Markdown lines."""
    return [
        f"- recording: {r['hours']:g} h still at {r['rate']:g} Hz, the {r['grade']} grade, "
        f"{r['samples']:,} samples per sensor, two phyphox CSVs of {r['bytes'] / 1e6:.0f} MB together",
        f"- read and parse both files: {r['read_s']:.2f} s",
        f"- Allan deviations, IEEE readings and fits of both sensors: {r['fit_s']:.2f} s",
        f"- together: {r['total_s']:.2f} s (target <= {TARGET_RECORDING_S:g} s)",
        f"- noise density read / the grade's: accel {r['nd_ratio']['accel']:.3f}, "
        f"gyro {r['nd_ratio']['gyro']:.3f}",
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="5 repetitions of the view (default 20)")
    ap.add_argument("--only", choices=("view", "recording"), default=None)
    ap.add_argument("--write-results", action="store_true",
                    help=f"rewrite the recording's section of {RESULTS.name}")
    ns = ap.parse_args(argv)
    from machine import speed_line

    print(speed_line())
    ok = True
    if ns.only in (None, "view"):
        ok &= view_benchmark(5 if ns.quick else 20)
    if ns.only in (None, "recording"):
        r = recording_benchmark()
        lines = recording_lines(r)
        print(f"6-hour recording (writing the two files took {r['write_s']:.0f} s, not counted):")
        print("\n".join(lines))
        ok &= r["total_s"] <= 2 * TARGET_RECORDING_S
        if ns.write_results:
            from results import machine_lines, write_section  # benchmarks/results.py

            write_section(SECTION, [*machine_lines(), f"- numpy {np.__version__}", *lines])
            print(f"wrote its section of {RESULTS}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
