"""The ``inscore run`` command: summary, export, reload, recompute; bad flags exit 2."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import inscore
from inscore.cli import build_parser, main, scenario_from_args


def test_run_prints_the_summary_table(capsys):
    assert main(["run", "--duration", "20", "--seed", "3"]) == 0
    out = capsys.readouterr().out
    assert "RMSE" in out and "mean sigma" in out
    for name in inscore.STATE_NAMES:
        assert f"\n{name} " in out
    assert "NEES inside" in out and "NIS  inside" in out


def test_monte_carlo_flag(capsys):
    assert main(["run", "--duration", "10", "--runs", "5", "--q-scale", "0.01"]) == 0
    out = capsys.readouterr().out
    assert "5 Monte Carlo runs" in out and "mistuned" in out and "averaged NEES" in out


@pytest.mark.parametrize("argv,words", [
    (["run", "--h", "-1"], ["h = -1.0", "greater than 0"]),
    (["run", "--h", "0.5", "--aid-interval", "0.5"], ["unstable", 'discretization="exact"']),
    (["run", "--outage", "60:40"], ["outages[0]", "start < end"]),
    (["run", "--outage", "abc"], ["--outage", "START:END"]),
    (["run", "--profile", "zigzag"], ["invalid choice", "zigzag"]),
    (["run", "--q-scale", "0"], ["q_scale = 0.0"]),
    (["run", "--out", "run.txt"], ["--out", ".npz or .csv"]),
    (["run", "--duration", "1e9"], ["steps is over the limit"]),
])
def test_bad_flags_exit_2_with_the_message_and_no_traceback(argv, words):
    p = subprocess.run([sys.executable, "-m", "inscore.cli", *argv], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2
    for w in words:
        assert w in p.stderr, (w, p.stderr)
    assert "Traceback" not in p.stderr


def test_help_documents_every_flag_with_its_unit():
    p = subprocess.run([sys.executable, "-m", "inscore.cli", "run", "--help"], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 0
    text = " ".join(p.stdout.split())
    for flag in ("--h", "--duration", "--aid-interval", "--T1", "--T2", "--q1", "--q2", "--q3", "--q4",
                 "--r1", "--r2", "--profile", "--mode", "--discretization", "--seed", "--outage",
                 "--q-scale", "--r-scale", "--p0-scale", "--runs", "--out"):
        assert flag in text, flag
    for unit in ("(s; default 0.01)", "(m^2/s^3; default 0.01)", "m^2 s", "rad^2 s", "START:END"):
        assert unit in text, unit


def test_warning_is_printed_not_raised(capsys):
    assert main(["run", "--h", "0.05", "--aid-interval", "0.1", "--duration", "5"]) == 0
    assert "inflates the b2 variance" in capsys.readouterr().err


def test_export_reload_and_recompute_from_the_npz_alone(tmp_path, capsys):
    path = tmp_path / "run.npz"
    argv = ["run", "--duration", "30", "--outage", "10:15", "--discretization", "exact",
            "--q-scale", "3", "--seed", "9", "--out", str(path)]
    assert main(argv) == 0
    d = inscore.load_npz(path)
    for k in ("t", "x_true", "a_true", "u", "aid_index", "y", "x_hat", "P", "Phi", "Delta", "Gamma",
              "H", "Qd", "Rd", "x0", "P0", "scenario"):
        assert k in d, k
    assert d["x_true"].shape == (3001, 5) and d["P"].shape == (3001, 5, 5)
    assert d["scenario"]["outages"] == [[10.0, 15.0]] and d["scenario"]["discretization"] == "exact"
    ref = inscore.reference_filter(d["Phi"], d["Delta"], d["Gamma"], d["H"], d["Qd"], d["Rd"],
                                   d["x0"], d["P0"], d["u"], d["aid_index"], d["y"])
    assert np.allclose(ref["x_hat"], d["x_hat"], rtol=1e-10, atol=1e-12)
    assert np.allclose(ref["P"], d["P"], rtol=1e-10, atol=1e-15)
    # and the scenario JSON rebuilds the same simulation
    sc = inscore.Scenario.from_dict(d["scenario"])
    assert np.array_equal(inscore.simulate(sc, seed=9).u, d["u"])
    json.dumps(d["scenario"])


def test_csv_export(tmp_path):
    path = tmp_path / "run.csv"
    assert main(["run", "--duration", "2", "--out", str(path)]) == 0
    lines = path.read_text().splitlines()
    assert lines[0].startswith("t,x,v,b1,theta,b2,a,omega,a_m,omega_m,y_x,y_theta,x_hat")
    assert len(lines) == 202
    data = np.genfromtxt(path, delimiter=",", skip_header=1)
    assert np.isnan(data[1, 10]) and not np.isnan(data[0, 10])  # aiding only every 10th row


def test_every_warning_is_printed_once_in_the_cli_format(tmp_path):
    """A numpy RuntimeWarning raised during a run reaches the user (once, even if raised
    many times), and an InscoreWarning keeps the ``inscore run: warning:`` format."""
    script = tmp_path / "warn.py"
    script.write_text(
        "import sys, warnings\n"
        "import numpy as np\n"
        "import inscore, inscore.cli as cli, inscore.cli.run as run_cmd\n"
        "real = run_cmd.summarize\n"
        "def noisy(*a, **k):\n"
        "    for _ in range(3):\n"
        "        np.log(np.zeros(1))\n"
        "        warnings.warn('a modelling choice', inscore.InscoreWarning)\n"
        "    return real(*a, **k)\n"
        "run_cmd.summarize = noisy\n"
        "sys.exit(cli.main(['run', '--duration', '2']))\n")
    p = subprocess.run([sys.executable, "-W", "always", str(script)], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    lines = p.stderr.splitlines()
    runtime = [x for x in lines if "RuntimeWarning" in x]
    assert len(runtime) == 1 and runtime[0].startswith("inscore run: warning: RuntimeWarning: divide")
    assert lines.count("inscore run: warning: a modelling choice") == 1
    assert "RMSE" in p.stdout


def test_scenario_notes_print_as_warnings(capsys):
    assert main(["run", "--duration", "2", "--h", "0.05", "--aid-interval", "0.1"]) == 0
    err = capsys.readouterr().err
    assert err.count("inscore run: warning: forward Euler") == 2


def test_no_engine_module_silences_warnings():
    """Diagnostics are data (Scenario.notes): no engine code changes the warning filters."""
    import pathlib

    root = pathlib.Path(inscore.__file__).parent
    for path in root.rglob("*.py"):
        text = path.read_text()
        for word in ("simplefilter", "filterwarnings", "resetwarnings"):
            assert word not in text, (path, word)
        if path.relative_to(root).as_posix() != "cli/command.py":
            assert "catch_warnings" not in text, path


_NO_APP = "import sys; assert not any(m == 'app' or m.startswith('app.') for m in sys.modules), " \
          "sorted(m for m in sys.modules if m.startswith('app'))"


def test_the_engine_imports_nothing_from_app():
    subprocess.run([sys.executable, "-c", f"import inscore, inscore.cli, inscore.sweep; {_NO_APP}"],
                   check=True, timeout=120)


def test_the_engine_leaves_the_slow_scipy_parts_until_they_are_used():
    """``import inscore`` (every command, ``--help`` too) leaves out the slow imports:
    scipy.stats, scipy.signal, scipy.optimize and allantools (inscore/__init__.py);
    the functions that use them still work, and the chi-square bounds every page draws come
    from scipy.special (a server process's start)."""
    slow = ("scipy.stats", "scipy.signal", "scipy.optimize", "allantools")
    code = ("import sys, inscore, inscore.cli; slow = " + repr(slow) + "; "
            "assert not [m for m in slow if m in sys.modules], [m for m in slow if m in sys.modules]; "
            "assert inscore.chi2_bounds(5, 10)[0] > 0 and 'scipy.stats' not in sys.modules; "
            "assert inscore.allan.gm_peak()[0] > 1 and 'scipy.optimize' in sys.modules")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr


def test_inscore_run_imports_nothing_from_app():
    code = ("import inscore.cli as c; assert c.main(['run', '--duration', '2']) == 0; "
            "assert c.main(['sweep', '--help']) == 0; " + _NO_APP)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr


def test_the_dashboard_command_comes_from_an_entry_point():
    import app.dashboard
    from inscore.cli import COMMANDS_GROUP, plugin_command

    assert COMMANDS_GROUP == "inscore.commands"
    assert plugin_command("dashboard") is app.dashboard.main
    assert plugin_command("no-such-command") is None


def test_inscore_dashboard_help_runs_through_the_entry_point():
    p = subprocess.run([sys.executable, "-m", "inscore.cli", "dashboard", "--help"], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "--port" in p.stdout


#: The flags of ``inscore run`` before they were generated from the table (a contract).
OLD_RUN_FLAGS = ("h", "duration", "aid-interval", "T1", "T2", "q1", "q2", "q3", "q4", "r1", "r2",
                 "amplitude", "rate-amplitude", "frequency", "step-time", "profile", "discretization",
                 "mode", "q-scale", "r-scale", "p0-scale", "seed")


def test_run_flags_come_from_the_parameter_table_and_keep_their_names():
    from inscore.cli import RUN_FLAGS, build_parser
    from inscore.fields import FIELDS

    assert set(OLD_RUN_FLAGS) <= set(RUN_FLAGS)
    assert {f.flag for f in FIELDS.values() if f.flag} == set(RUN_FLAGS)
    run = build_parser()._subparsers._group_actions[0].choices["run"]
    by_flag = {a.option_strings[0][2:]: a for a in run._actions if a.option_strings}
    for flag, f in RUN_FLAGS.items():
        assert f.help.replace("%", "%%") in by_flag[flag].help, flag  # the table's sentence
        if f.unit:
            assert f"({f.unit}; default" in by_flag[flag].help, flag
        if f.choices:
            assert tuple(by_flag[flag].choices) == f.choices, flag


def test_every_old_flag_still_sets_its_field():
    from inscore.cli import build_parser, scenario_from_args

    values = {"h": "0.005", "duration": "3", "aid-interval": "0.05", "T1": "0.6", "T2": "0.3",
              "q1": "0.02", "q2": "0.1", "q3": "0.003", "q4": "0.2", "r1": "0.002", "r2": "5e-5",
              "amplitude": "0.4", "rate-amplitude": "0.1", "frequency": "0.3", "step-time": "2",
              "q-scale": "2", "r-scale": "3", "p0-scale": "4"}
    argv = ["run"] + [x for k, v in values.items() for x in (f"--{k}", v)]
    argv += ["--profile", "sine", "--discretization", "exact", "--mode", "indirect-feedback",
             "--seed", "7"]
    ns = build_parser().parse_args(argv)
    sc, tu = scenario_from_args(ns)
    for flag, v in values.items():
        name = flag.replace("-", "_")
        obj = tu if name.endswith("_scale") else sc
        assert getattr(obj, name) == pytest.approx(float(v)), flag
    assert (sc.profile, sc.discretization, ns.mode, ns.seed) == ("sine", "exact", "indirect-feedback", 7)
    d = build_parser().parse_args(["run"])
    sc, tu = scenario_from_args(d)
    assert sc == inscore.Scenario() and tu == inscore.Tuning() and (d.mode, d.seed) == ("direct", 0)


def test_smooth_exports_x_s_and_P_s_in_npz_and_csv(tmp_path, capsys):
    npz, csv = tmp_path / "s.npz", tmp_path / "s.csv"
    assert main(["run", "--duration", "5", "--outage", "2:3", "--smooth", "--out", str(npz)]) == 0
    assert "smoothed RMSE" in capsys.readouterr().out
    d = inscore.load_npz(npz)
    sim = inscore.simulate(inscore.Scenario(duration=5, outages=((2, 3),)), seed=0)
    sm = inscore.smooth(inscore.run_filter(sim))
    np.testing.assert_allclose(d["x_s"], sm.x_s, rtol=1e-12)
    np.testing.assert_allclose(d["P_s"], sm.P_s, rtol=1e-12)
    assert main(["run", "--duration", "5", "--smooth", "--out", str(csv)]) == 0
    header = csv.read_text().splitlines()[0].split(",")
    assert header[:len(inscore.io.CSV_COLUMNS)] == list(inscore.io.CSV_COLUMNS)
    assert "xs_b1" in header and "sigma_s_theta" in header


def test_runs_csv_holds_the_n_run_bands(tmp_path):
    out = tmp_path / "mc.csv"
    assert main(["run", "--duration", "5", "--runs", "4", "--out", str(out)]) == 0
    head = out.read_text().splitlines()[0].split(",")
    assert head[:2] == ["t", "nees"] and {"nees_lo", "nees_hi", "rmse_x", "sigma_b2"} <= set(head)
    nis = np.loadtxt(tmp_path / "mc_nis.csv", delimiter=",", skiprows=1)
    lo, hi = inscore.chi2_bounds(2 * 4)
    np.testing.assert_allclose(nis[0, 2:], [lo / 4, hi / 4], rtol=1e-12)


def test_sensor_and_aiding_grades_and_scenario_file_set_the_run(tmp_path, capsys):
    from inscore.cli import sensors as sensor_cli

    f = sensor_cli.grade_fields("tactical", "gnss", 0.01)
    path = tmp_path / "fields.json"
    path.write_text(json.dumps({"q1": 0.02, "T1": 7.0}))
    ns = build_parser().parse_args(["run", "--sensor", "tactical", "--aiding", "gnss", "--T2", "9"])
    sc, _ = scenario_from_args(ns)
    assert sc.q3 == f["q3"] and sc.r1 == f["r1"] and sc.aid_interval == f["aid_interval"]
    assert sc.T2 == 9.0  # an explicit flag wins over the grade
    ns = build_parser().parse_args(["run", "--scenario", str(path), "--q1", "0.5"])
    sc, _ = scenario_from_args(ns)
    assert sc.T1 == 7.0 and sc.q1 == 0.5
    path.write_text("[1, 2]")
    assert main(["run", "--scenario", str(path)]) == 2
    assert "--scenario" in capsys.readouterr().err
    assert main(["sensors"]) == 0 and "tactical" in capsys.readouterr().out
