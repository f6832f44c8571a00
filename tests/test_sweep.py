"""inscore sweep: grid parsing, validation before work, seeds, resume, CSV/Parquet, pool and Dask.

Small sweeps (duration 5-10 s, a handful of runs); most of the file's time goes to starting a
process pool and a Dask LocalCluster.
"""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

import inscore
import inscore.sweep as sw
from inscore.cli import main as cli_main
from inscore.cli.sweep import main
from inscore.sweep import parse_grid, parse_set, plan_sweep, read_sweep, run_sweep

SMALL = {"duration": 5.0}


def _key(r):
    return (r["q_scale"], r["r_scale"])


def _plan(runs=4, seed=0, **kw):
    return plan_sweep([parse_grid("q_scale=0.1:10:3:log"), parse_grid("r_scale=0.1,1")],
                      fixed=SMALL, runs=runs, seed=seed, **kw)


# --------------------------------------------------------------------------- parsing
def test_parse_grid_forms():
    assert parse_grid("q_scale=0.01:100:5:log") == ("q_scale", (0.01, 0.1, 1.0, 10.0, 100.0))
    assert parse_grid("T1=0.1:0.5:5") == ("T1", (0.1, 0.2, 0.3, 0.4, 0.5))  # 0.3, not 0.30000000000000004
    assert parse_grid("T1=0.1:0.5:5:lin") == parse_grid("T1=0.1:0.5:5")
    assert parse_grid("h=0.005") == ("h", (0.005,))
    assert parse_grid("h=0.5:0.5:1") == ("h", (0.5,))
    assert parse_grid("r_scale=1, 2,3") == ("r_scale", (1.0, 2.0, 3.0))
    assert parse_grid("profile=lab,sine") == ("profile", ("lab", "sine"))
    assert parse_grid("mode=direct,indirect-feedback") == ("mode", ("direct", "indirect-feedback"))
    name, vals = parse_grid("q_scale=0.01:100:9:log")
    assert name == "q_scale" and len(vals) == 9 and vals[0] == 0.01 and vals[-1] == 100.0
    assert vals[4] == 1.0 and all(b > a for a, b in zip(vals, vals[1:], strict=False))
    assert parse_set("h=0.005") == ("h", 0.005)
    assert parse_set("discretization=exact") == ("discretization", "exact")


@pytest.mark.parametrize("spec, words", [
    ("foo=1:2:3", "unknown field 'foo'"),
    ("q_scale=1:2:0", "empty range"),
    ("q_scale=1:2:-3", "empty range"),
    ("q_scale=", "empty"),
    ("q_scale", "NAME=START:STOP:COUNT"),
    ("q_scale=0:1:3:log", "log range needs START and STOP > 0"),
    ("q_scale=1:2:3:cubic", "'log' or 'lin'"),
    ("q_scale=1:2", "START:STOP:COUNT"),
    ("q_scale=a:2:3", "not a number"),
    ("q_scale=1:nan:3", "finite"),
    ("q_scale=1:1:3", "copies of one value"),
    ("q_scale=1,,2", "empty entry"),
    ("q_scale=1,1.0", "repeats"),
    ("profile=lab:sine:2", "text field"),
    ("profile=lab,moon", "'moon' is not allowed"),
])
def test_parse_grid_refuses(spec, words):
    with pytest.raises(inscore.InscoreValueError, match=None) as info:
        parse_grid(spec)
    assert words in str(info.value)


def test_plan_refuses_before_any_work(tmp_path, capsys):
    # a point the engine refuses (Euler unstable for h >= 2 T1) names the point and the rule
    with pytest.raises(inscore.InscoreValueError) as info:
        plan_sweep([parse_grid("T1=0.5,0.004")], fixed={"h": 0.01})
    msg = str(info.value)
    assert "point 2 of 2" in msg and "T1=0.004" in msg and "unstable" in msg
    with pytest.raises(inscore.InscoreValueError, match="swept twice"):
        plan_sweep([("h", (0.01,)), ("h", (0.02,))])
    with pytest.raises(inscore.InscoreValueError, match="also swept"):
        plan_sweep([("h", (0.01,))], fixed={"h": 0.02})
    with pytest.raises(inscore.InscoreValueError, match="at least one"):
        plan_sweep([])
    with pytest.raises(inscore.InscoreValueError, match="runs"):
        plan_sweep([("h", (0.01,))], runs=0)
    with pytest.raises(inscore.InscoreValueError, match="settle"):
        plan_sweep([("h", (0.01,))], fixed={"duration": 1.0}, settle=2.0)
    # the CLI: message on stderr, exit code 2, no output file
    out = tmp_path / "bad.csv"
    for args in (["--grid", "T1=0.5,0.004"], ["--grid", "nope=1,2"], ["--grid", "q_scale=1:2:0"],
                 ["--grid", "q_scale=1,2", "--set", "r1=-1"], ["--grid", "q_scale=1,2", "--runs", "0"]):
        assert main([*args, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("inscore sweep: error: ") and "Traceback" not in err
        assert not out.exists()
    assert main(["--grid", "q_scale=1,2", "--out", str(tmp_path / "x.txt")]) == 2
    assert ".csv or .parquet" in capsys.readouterr().err


def test_plan_columns_and_warnings():
    plan = plan_sweep([parse_grid("q_scale=1,2"), parse_grid("r_scale=1,2,3")], fixed={"h": 0.02})
    assert len(plan.points) == 6
    assert plan.param_names == ("q_scale", "r_scale", "h", "mode")
    assert [p.params["r_scale"] for p in plan.points[:3]] == [1.0, 2.0, 3.0]  # last grid fastest
    assert plan.points[5].scenario.h == 0.02 and plan.points[5].tuning.q_scale == 2.0
    assert plan.columns[-len(sw.METRIC_COLUMNS):] == sw.METRIC_COLUMNS
    # Euler variance inflation is a warning (reported once), not a refusal
    plan = plan_sweep([parse_grid("h=0.01,0.05")], fixed={"T2": 0.2, "aid_interval": 0.1})
    assert len(plan.warnings) >= 1 and "inflates" in plan.warnings[0]


# --------------------------------------------------------------------------- numbers
def test_metrics_match_run_monte_carlo_and_mean_something():
    plan = plan_sweep([parse_grid("q_scale=0.01,1")], fixed={"duration": 20.0}, runs=20, seed=3)
    rows = {r["q_scale"]: r for r in run_sweep(plan, workers=1).rows}
    p = plan.points[1]
    mc = inscore.run_monte_carlo(p.scenario, runs=20, seed=np.random.SeedSequence(list(p.entropy)),
                                 tuning=p.tuning)
    assert rows[1.0]["rmse_x"] == float(mc.rmse[0]) and rows[1.0]["sigma_b2"] == float(mc.sigma[4])
    assert rows[1.0]["nees_inside"] == mc.nees_inside(1.0)
    # the matched filter is consistent, a filter that trusts its model 100x too much is not
    assert abs(rows[1.0]["nees_mean"] - 5) < 0.5 and rows[1.0]["nees_inside"] > 0.8
    assert abs(rows[1.0]["nis_mean"] - 2) < 0.3 and rows[1.0]["nis_inside"] > 0.8
    assert rows[0.01]["nees_mean"] > 20 and rows[0.01]["nees_inside"] < 0.2
    assert rows[0.01]["rmse_x"] > rows[1.0]["rmse_x"]
    assert all(r["status"] == "ok" and r["error"] == "" and r["steps"] == 2001 for r in rows.values())


def test_same_seeds_same_numbers_whatever_the_grid():
    a = {_key(r): r for r in run_sweep(_plan(), workers=1).rows}
    b = {_key(r): r for r in run_sweep(_plan(), workers=1).rows}
    assert a == b
    # a point's numbers do not depend on the grid around it, nor on its position
    one = plan_sweep([("r_scale", (1.0,)), ("q_scale", (10.0,))], fixed=SMALL, runs=4)
    r1 = run_sweep(one, workers=1).rows[0]
    assert r1["rmse_x"] == a[(10.0, 1.0)]["rmse_x"] and r1["nees_mean"] == a[(10.0, 1.0)]["nees_mean"]
    # other seed, other numbers; different points, different seeds
    c = {_key(r): r for r in run_sweep(_plan(seed=1), workers=1).rows}
    assert c[(1.0, 1.0)]["rmse_x"] != a[(1.0, 1.0)]["rmse_x"]
    ent = {p.entropy for p in _plan().points}
    assert len(ent) == len(_plan().points)


def test_local_pool_and_dask_cluster_equal_the_serial_run_exactly():
    pytest.importorskip("dask.distributed", reason="the sweep extra (dask[distributed]) is a test "
                        "dependency: bash scripts/install.sh --test installs it")
    from dask.distributed import LocalCluster

    plan = _plan()
    serial = sorted(run_sweep(plan, workers=1).rows, key=_key)
    pool = run_sweep(plan, workers=2)
    assert sorted(pool.rows, key=_key) == serial and len(serial) == 6
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                      processes=True) as cluster:
        dask = run_sweep(plan, scheduler=cluster.scheduler_address)
    assert sorted(dask.rows, key=_key) == serial


def test_unreachable_scheduler_is_a_clear_error(monkeypatch):
    pytest.importorskip("dask.distributed")
    monkeypatch.setattr(sw.execute, "DASK_TIMEOUT", "1s")
    with pytest.raises(inscore.InscoreValueError, match="cannot reach the Dask scheduler"):
        run_sweep(_plan(runs=1), scheduler="tcp://127.0.0.1:9")


# --------------------------------------------------------------------------- files, resume
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_interrupted_sweep_resumes_and_loses_nothing(tmp_path, suffix):
    out = tmp_path / f"s{suffix}"
    full = sorted(run_sweep(_plan(), workers=1).rows, key=_key)
    stop = threading.Event()

    def progress(done, total, row):
        if done == 2:
            stop.set()

    first = run_sweep(_plan(), out=out, workers=1, progress=progress, cancel=stop)
    assert first.cancelled and len(first.rows) == 2
    assert len(read_sweep(out)) == 2
    again = run_sweep(_plan(), out=out, workers=1)
    assert again.skipped == 2 and len(again.rows) == 4 and not again.cancelled
    assert sorted(read_sweep(out), key=_key) == full
    assert run_sweep(_plan(), out=out, workers=1).rows == []  # all done: nothing to run


def test_csv_cut_mid_line_and_parquet_journal(tmp_path):
    out = tmp_path / "s.csv"
    run_sweep(_plan(), out=out, workers=1)
    text = out.read_text()
    out.write_text(text[:-40])  # killed while writing the last row
    assert len(read_sweep(out)) == 5
    res = run_sweep(_plan(), out=out, workers=1)
    assert len(res.rows) == 1 and len(read_sweep(out)) == 6
    assert out.read_text().count("\n") == 7  # header + 6 whole lines
    # Parquet: a journal left by a hard kill is folded in on the next run
    pq = tmp_path / "s.parquet"
    stop = threading.Event()
    run_sweep(_plan(), out=pq, workers=1, cancel=stop, progress=lambda d, t, r: d == 3 and stop.set())
    assert not (tmp_path / "s.parquet.partial.csv").exists()
    journal = tmp_path / "s.parquet.partial.csv"
    rows = sorted(read_sweep(out), key=_key)
    with open(journal, "w") as f:  # as if killed before the journal was folded
        f.write(",".join(_plan().columns) + "\n")
        f.write(",".join(sw.store.format_cell(rows[-1][c]) for c in _plan().columns) + "\n")
    assert len(read_sweep(pq)) == 4
    res = run_sweep(_plan(), out=pq, workers=1)
    assert res.skipped == 4 and len(res.rows) == 2
    assert sorted(read_sweep(pq), key=_key) == rows and not journal.exists()


def test_other_columns_refused(tmp_path, capsys):
    out = tmp_path / "s.csv"
    assert main(["--grid", "q_scale=1,2", "--set", "duration=5", "--runs", "2", "--out", str(out),
                 "--quiet"]) == 0
    assert main(["--grid", "r_scale=1,2", "--set", "duration=5", "--runs", "2", "--out", str(out),
                 "--quiet"]) == 2
    assert "other columns" in capsys.readouterr().err


# --------------------------------------------------------------------------- failures
def test_a_point_failing_mid_sweep_is_recorded_with_its_reason(tmp_path, monkeypatch, capsys):
    real = sw.execute.run_monte_carlo

    def flaky(scenario, tuning=None, **kw):
        if tuning.q_scale == 10.0 and tuning.r_scale == 1.0:
            raise np.linalg.LinAlgError("Singular matrix")
        return real(scenario, tuning=tuning, **kw)

    monkeypatch.setattr(sw.execute, "run_monte_carlo", flaky)
    out = tmp_path / "s.csv"
    args = ["--grid", "q_scale=0.1:10:3:log", "--grid", "r_scale=0.1,1", "--set", "duration=5",
            "--runs", "3", "--workers", "1", "--out", str(out)]
    assert main(args) == 1
    cap = capsys.readouterr()
    assert "1 points failed" in cap.out and "LinAlgError: Singular matrix" in cap.out
    rows = {_key(r): r for r in read_sweep(out)}
    assert len(rows) == 6
    bad = rows[(10.0, 1.0)]
    assert bad["status"] == "failed" and bad["error"] == "LinAlgError: Singular matrix"
    assert math.isnan(bad["rmse_x"]) and bad["steps"] == 501
    assert all(r["status"] == "ok" for k, r in rows.items() if k != (10.0, 1.0))
    # a resume skips it (recorded), --retry-failed runs it again
    assert main(args) == 1 and "0 points run" in capsys.readouterr().out
    monkeypatch.setattr(sw.execute, "run_monte_carlo", real)
    assert main([*args, "--retry-failed"]) == 0
    assert "1 points run" in capsys.readouterr().out
    rows = {_key(r): r for r in read_sweep(out)}
    assert len(rows) == 6 and rows[(10.0, 1.0)]["status"] == "ok"


def test_diverging_filter_is_failed_not_nan(monkeypatch):
    class Fake:
        rmse = np.array([np.inf, 1, 1, 1, 1.0])
        sigma = np.ones(5)
        t = np.arange(3.0)
        t_aid = np.arange(3.0)
        nees = np.ones(3)
        nis = np.ones(3)

        def nees_inside(self, s):
            return 1.0

        def nis_inside(self, s):
            return 1.0

    monkeypatch.setattr(sw.execute, "run_monte_carlo", lambda *a, **k: Fake())
    row = sw.evaluate_point(_plan().points[0])
    assert row["status"] == "failed" and "rmse_x" in row["error"]


# --------------------------------------------------------------------------- CLI
def test_cli_end_to_end(tmp_path, capsys):
    out = tmp_path / "s.parquet"
    code = cli_main(["sweep", "--grid", "q_scale=0.1:10:3:log", "--grid", "r_scale=0.1:10:3:log",
                     "--set", "duration=5", "--runs", "3", "--workers", "1", "--out", str(out)])
    assert code == 0
    cap = capsys.readouterr()
    assert "9 points run" in cap.out and "lowest position RMSE" in cap.out and "wrote" in cap.out
    assert "9/9 points" in cap.err  # the progress bar (a line per 10% when not a terminal)
    rows = read_sweep(out)
    assert len(rows) == 9 and {r["status"] for r in rows} == {"ok"}
    import pyarrow.parquet as pq

    t = pq.read_table(out)
    assert t.column_names[:3] == ["q_scale", "r_scale", "duration"] and t.num_rows == 9
    assert str(t.schema.field("rmse_x").type) == "double" and str(t.schema.field("runs").type) == "int64"
    assert main(["--help"]) == 0 and "--grid" in capsys.readouterr().out


def test_ctrl_c_keeps_the_finished_points_and_the_same_command_resumes(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "s.csv"
    # 36 points of 40 runs of 100 s each: long enough that the sweep is still running when the
    # signal comes after the first three points (with short runs it could end first)
    cmd = [sys.executable, "-m", "inscore.cli", "sweep", "--grid", "q_scale=0.01:100:12:log",
           "--grid", "r_scale=0.1,1,10", "--set", "duration=100", "--runs", "40", "--workers", "2",
           "--out", str(out)]
    def as_from_a_terminal():
        # Ctrl-C's SIGINT neither ignored nor blocked: a child inherits both (a script's
        # background job has SIGINT ignored); the whole suite once ran this sweep to its end,
        # exit 0, while the same test alone stops it
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})

    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=as_from_a_terminal)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (not out.exists() or out.read_text().count("\n") < 4):
            time.sleep(0.02)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    n = len(read_sweep(out))
    assert proc.returncode == 130 and "run the same command again to resume" in err, err
    assert 3 <= n < 36, n
    done = subprocess.run([*cmd, "--quiet"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"{36 - n} points run" in done.stdout and f"{n} already done" in done.stdout
    rows = read_sweep(out)
    assert len(rows) == 36 and out.read_text().count("\n") == 37


OLD_SWEEP_FIELDS = ("h", "duration", "aid_interval", "T1", "T2", "q1", "q2", "q3", "q4", "r1", "r2",
                    "amplitude", "rate_amplitude", "frequency", "step_time", "profile", "discretization",
                    "q_scale", "r_scale", "p0_scale", "mode")


def test_sweep_fields_come_from_the_parameter_table_and_keep_their_names():
    from inscore.fields import FIELDS as TABLE

    assert set(sw.FIELDS) == set(OLD_SWEEP_FIELDS)
    for name, info in sw.FIELDS.items():
        f = TABLE[name]
        assert (info.target, info.unit, info.choices, info.help) == (f.target, f.unit, f.choices, f.help)
        assert info.kind is (float if f.kind == "float" else str)
    for name in OLD_SWEEP_FIELDS:  # every old name still parses as a grid
        values = "0.1,0.2" if sw.FIELDS[name].kind is float else ",".join(sw.FIELDS[name].choices[:2])
        assert sw.parse_grid(f"{name}={values}")[0] == name
