"""The guided lab's engine half (inscore.lab): the quantities against the engine's own values,
the safe evaluator's refusals, the three kinds of check, the lab-file parser with good and bad
files, the shipped lab (every answer computes on its step's own run; right answers pass, wrong
ones fail), the reproduce snippet (executed, compared to the last bit) and ``--lab FILE``."""

from __future__ import annotations

import contextlib
import io
import math
import pathlib
import re
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import inscore
import inscore.lab as L
from inscore.lab import LabFileError, check, evaluate, parse_lab, run_values, step_values

#: The figure names the shipped lab uses ("<tab>.<figure>"): lab-view names the dashboard's
#: figures; change them here and in inscore/lab/labs/ttk5-lab2.md together.
FIGURES = ("truth.fig1_a", "truth.fig2_v", "truth.fig2_x", "truth.fig3_b1", "truth.fig4_a",
           "estimates.est_x", "estimates.est_b1", "compare.cmp_direct", "compare.cmp_indirect",
           "compare.cmp_diff", "ins.ins_x", "smoother.estimate", "errors.err_x", "errors.nees",
           "errors.nis", "allan.accel", "allan.gyro")
#: The dashboard's tab titles (app/views/*.py ``title``; test_the_tab_titles_are_the_dashboards checks).
TABS = ("Estimates (Fig. 6-9)", "Truth and sensors (Fig. 1-5)", "Errors and consistency",
        "INS drift and outages", "Smoother", "Compare filters", "Model", "One step", "Gain and covariance",
        "Innovations", "Consistency", "Allan deviation")


@pytest.fixture(scope="module")
def run():
    """The lab's run at seed 1 (100 s: the filter has long reached its steady state)."""
    return run_values({"seed": 1})


@pytest.fixture(scope="module")
def outage_run():
    return run_values({"seed": 3, "outage": True, "outage_window": (30.0, 45.0)})


# --------------------------------------------------------------------------- quantities
def test_sigma_is_the_filters_own_sigma(run):
    P = run.est.P
    assert evaluate("sigma('x', 'steady')", run) == pytest.approx(math.sqrt(P[-1, 0, 0]), rel=1e-6)
    ss = inscore.steady_state(run.est.model, run.scenario.aid_every)
    assert evaluate("sigma('b1')", run) == ss.sigma_post[2]
    assert evaluate("sigma('theta', 'end')", run) == math.sqrt(P[-1, 3, 3])
    k = int(np.argmin(np.abs(run.est.t - 30.0)))
    assert evaluate("sigma('v', 30)", run) == math.sqrt(P[k, 1, 1])


def test_rmse_and_rms_sigma_are_the_engines(run):
    sim, est = run.sim, run.est
    keep = est.t >= 10
    want = inscore.rmse(sim.x_true[keep], est.x_hat[keep])[2]
    assert evaluate("rmse('b1', after=10)", run) == pytest.approx(want, rel=1e-12)
    s = inscore.summarize(est, sim)
    assert evaluate("rmse('x')", run) == pytest.approx(s.rmse[0], rel=1e-12)
    assert evaluate("rms_sigma('theta')", run) == pytest.approx(s.sigma[3], rel=1e-12)
    part = (est.t >= 20) & (est.t <= 40)
    assert evaluate("rmse('v', 20, until=40)", run) == pytest.approx(
        inscore.rmse(sim.v[part], est.x_hat[part, 1]), rel=1e-12)


def test_consistency_quantities_are_the_summary(run):
    for after in (0.0, 5.0):
        s = inscore.summarize(run.est, run.sim, settle=after)
        assert evaluate(f"nees_mean({after})", run) == pytest.approx(s.nees_mean, rel=1e-12)
        assert evaluate(f"nis_mean(after={after})", run) == pytest.approx(s.nis_mean, rel=1e-12)
        assert evaluate(f"inside_nees({after})", run) == s.nees_inside
        assert evaluate(f"inside_nis({after})", run) == s.nis_inside
    assert evaluate("chi2_band(5, 'low')", run) == inscore.chi2_bounds(5)[0]
    assert evaluate("chi2_band(2, 'high')", run) == inscore.chi2_bounds(2)[1]


def test_a_long_runs_nees_is_strided_as_the_errors_tab_does_it():
    """Over 50,000 samples the NEES is the dashboard's: on every k-th sample, P never completed."""
    from app.page.results import NEES_SAMPLES, compute

    values = step_values({"seed": 2, "duration": 600.0})
    r = run_values(values)
    stride = -(-r.est.t.shape[0] // NEES_SAMPLES)
    assert NEES_SAMPLES == L.quantities.NEES_SAMPLES and stride == 2
    sub = slice(0, None, stride)
    want = inscore.nees(r.sim.x_true[sub], r.est.x_hat[sub], r.est.covariance.rows(sub))
    assert evaluate("nees_mean()", r) == pytest.approx(float(np.mean(want)), rel=1e-12)
    table = compute(values).table  # "NEES: mean 4.98 (5 if consistent), 95.1% of samples inside"
    shown = float(re.search(r"NEES: mean ([0-9.]+)", table).group(1))
    assert evaluate("nees_mean()", r) == pytest.approx(shown, abs=0.006)
    inside = float(re.search(r"([0-9.]+)% of samples inside", table).group(1))
    assert 100 * evaluate("inside_nees()", r) == pytest.approx(inside, abs=0.06)


def test_series_quantities_read_the_series(run):
    sim, est = run.sim, run.est
    assert evaluate("peak('a')", run) == float(np.max(np.abs(sim.a)))
    assert evaluate("final('x')", run) == sim.x[-1]
    assert evaluate("mean('err_b1', after=10)", run) == pytest.approx(
        np.mean((est.x_hat[:, 2] - sim.b1)[est.t >= 10]), rel=1e-12)
    assert evaluate("value('est_theta', 25)", run) == est.x_hat[2500, 3]
    assert evaluate("peak('ins_x')", run) == float(np.max(np.abs(est.x_ins[:, 0] - sim.x)))
    assert evaluate("final('nis')", run) == est.nis[-1]
    assert set(L.SERIES) >= {"x", "est_x", "err_x", "sigma_x", "ins_x", "smooth_x", "a_m", "y_theta", "nis"}


def test_gain_and_settling_are_the_gain_tabs(run):
    ss = inscore.steady_state(run.est.model, run.scenario.aid_every)
    assert evaluate("gain('x')", run) == ss.K[0, 0]
    assert evaluate("gain('b2', 'steady')", run) == ss.K[4, 1]
    gh = inscore.gain_history(run.est)
    j = int(np.argmin(np.abs(gh.t_aid - 0.5)))
    assert evaluate("gain('v', 0.5)", run) == gh.K[j, 1, 0]
    assert evaluate("settle_time()", run) == gh.settle_time


def test_model_quantities(run):
    sc = run.scenario
    assert evaluate("bias_sigma('b1')", run) == math.sqrt(sc.q2 * sc.T1 / 2)
    assert evaluate("bias_sigma('b2')", run) == math.sqrt(sc.q4 * sc.T2 / 2)
    assert evaluate("euler_inflation('b2')", run) == inscore.euler_variance_inflation(sc.h, sc.T2)
    assert evaluate("phi('b1', 'b1')", run) == pytest.approx(1 - sc.h / sc.T1, rel=1e-15)
    assert evaluate("phi('b1', 'b1', 'exact')", run) == pytest.approx(math.exp(-sc.h / sc.T1), rel=1e-12)
    assert evaluate("phi('x', 'v')", run) == pytest.approx(sc.h)
    assert evaluate("T1", run) == 0.5 and evaluate("h", run) == 0.01
    assert evaluate("mode", run) == "direct" and evaluate("seed", run) == 1
    assert evaluate("1 - h / T1", run) == pytest.approx(0.98)


def test_outage_quantities(outage_run):
    r = outage_run
    var, t = r.est.variance[:, 0], r.est.t
    inside = (t >= 30) & (t < 45)
    assert evaluate("outage_sigma('x')", r) == math.sqrt(np.max(var[inside]))
    start = math.sqrt(var[np.searchsorted(t, 30.0)])
    assert evaluate("outage_growth('x')", r) == pytest.approx(math.sqrt(np.max(var[inside])) / start)
    assert evaluate("outage_start()", r) == 30.0 and evaluate("outage_end()", r) == 45.0
    assert evaluate("'on' if outage else 'off'", r) == "on"


def test_smoother_quantities_are_inscore_smooth(outage_run):
    r = outage_run
    sm = inscore.smooth(r.est)
    want = inscore.rmse(r.sim.x_true, sm.x_s)[0]
    assert evaluate("smoothed_rmse('x')", r) == pytest.approx(want, rel=1e-12)
    assert evaluate("smoothed_sigma('x', 40)", r) == sm.sigma_s[4000, 0]
    assert evaluate("smoothed_rmse('x')", r) < evaluate("rmse('x')", r)


def test_max_diff_is_the_compare_tabs(run):
    direct = run.est.x_hat
    ff = inscore.run_filter(run.sim, "indirect-feedforward", run.tuning).x_hat
    fb = inscore.run_filter(run.sim, "indirect-feedback", run.tuning).x_hat
    want = max(np.max(np.abs(direct - ff)), np.max(np.abs(direct - fb)))
    assert evaluate("max_diff()", run) == want
    assert evaluate("max_diff('indirect-feedback')", run) == np.max(np.abs(direct - fb))
    assert want < 1e-9


def test_allan_quantities(run):
    sc = run.scenario
    assert evaluate("noise_density('accel')", run) == math.sqrt(sc.q1)
    assert evaluate("adev('gyro', 2.0)", run) == float(inscore.adev_closed_form(2.0, sc.q3, sc.q4, sc.T2))
    curve = inscore.allan_of_series(inscore.still_error(sc, "accel", seed=1, duration=3600.0), sc.h)
    assert evaluate("adev_read('accel')", run) == inscore.read_white_noise(curve.tau, curve.adev)


def test_every_quantity_is_documented_and_in_the_table():
    table = L.quantity_table()
    for name, q in L.QUANTITIES.items():
        assert q.doc.endswith(".") and q.signature.startswith(f"{name}(") and q.function is not None
        assert f"`{q.signature}`" in table
    for _, sig, _ in L.FUNCTIONS.values():
        assert f"`{sig}`" in table
    rows = [r for r in table.splitlines() if r.startswith("|")]
    assert all(r.count("|") == 4 for r in rows), [r for r in rows if r.count("|") != 4]  # 3 columns


# --------------------------------------------------------------------------- the evaluator's refusals
@pytest.mark.parametrize("expr, named", [
    ("__import__('os')", "__import__"),
    ("os.system('ls')", "attribute access"),
    ("sigma('x').real", "attribute access"),
    ("().__class__", "attribute access"),
    ("2 ** 1000", "1000"),
    ("2 ** (10 * 20)", "200"),
    ("abs(" * 20 + "1" + ")" * 20, "deep"),
    ("-" * 30 + "1", "deep"),
    ("sigmaa('x')", "sigmaa"),
    ("T3 + 1", "T3"),
    ("sigma('z')", "'z'"),
    ("[1, 2][0]", "subscript"),
    ("[1, 2]", "a list"),
    ("{'a': 1}['a']", "subscript"),
    ("(lambda: 1)()", "lambda"),
    ("[x for x in 'ab']", "comprehension"),
    ("'a' * 1000", "arithmetic on 'a'"),
    ("1 + " * 200 + "1", "characters"),
    ("eval('1')", "eval"),
    ("sigma", "call it"),
    ("sigma('x') < 1", "comparison"),
    ("rmse('x', after=500)", "after = 500"),
    ("rmse('x', bogus=1)", "bogus"),
    ("sigma('x'", "does not parse"),
    ("'x' < 'y'", "orders strings"),
    ("outage_sigma('x')", "outage"),
])
def test_the_evaluator_refuses_and_names_what(run, expr, named):
    with pytest.raises(L.ExpressionError) as e:
        evaluate(expr, run)
    assert named in str(e.value), str(e.value)
    assert str(e.value).endswith("."), str(e.value)


def test_before_is_only_for_predictions_and_reads_the_run_before(run):
    with pytest.raises(L.ExpressionError, match="before"):
        L.parse_expression("before(sigma('x'))")
    with pytest.raises(L.ExpressionError, match="before"):
        L.parse_expression("before(before(T1))", allow_before=True)
    after = run_values({"seed": 1, "T1": 5.0})
    assert evaluate("T1 - before(T1)", after, before=run) == pytest.approx(4.5)
    with pytest.raises(L.ExpressionError, match="needs the run before"):
        evaluate("before(T1)", after)


def test_the_evaluator_never_calls_eval(run, monkeypatch):
    import builtins

    def no(*a, **k):
        raise AssertionError("eval/exec called")

    monkeypatch.setattr(builtins, "eval", no)
    monkeypatch.setattr(builtins, "exec", no)
    assert evaluate("'b1' if sigma('b1') < 2 * sigma('x') else max(1, 2) ** 2", run) == 4.0


# --------------------------------------------------------------------------- checks
def _question(**kw) -> L.Question:
    base = {"id": "q", "kind": "numeric", "ask": "?"}
    base.update(kw)
    return L.Question(**base)


def test_a_numeric_check_uses_the_runs_value_and_its_tolerance(run):
    q = _question(answer="sigma('x', 'steady')", tolerance=0.05)
    want = math.sqrt(run.est.P[-1, 0, 0])
    v = check(q, want * 1.04, run)
    assert v.correct and v.expected == pytest.approx(want, rel=1e-6)
    assert check(q, f"{want * 0.97:.5f}".replace(".", ","), run).correct  # a decimal comma
    wrong = check(q, want * 1.2, run)
    assert not wrong.correct and "too high" in wrong.message and f"{want:.4g}" not in wrong.message
    assert "too low" in check(q, want * 0.5, run).message
    assert not check(q, "five", run).correct
    q_abs = _question(answer="rmse('b1', after=10)", tolerance=0.01, tolerance_kind="absolute")
    r = evaluate("rmse('b1', after=10)", run)
    assert check(q_abs, r + 0.009, run).correct and not check(q_abs, r + 0.011, run).correct


def test_a_prediction_is_checked_on_the_run_after_its_change(run):
    q = _question(kind="prediction", answer="'wider' if bias_sigma('b1') > before(bias_sigma('b1')) "
                  "else 'narrower'", options=(L.Option("wider"), L.Option("narrower")), change={"T1": 5.0})
    after = run_values(step_values({"seed": 1}, q.change))
    assert after.scenario.stationary_variances()[0] > run.scenario.stationary_variances()[0]  # the engine's
    right = check(q, "wider", after, before=run)
    assert right.correct and right.expected == "wider"
    assert check(q, 0, after, before=run).correct  # by index
    wrong = check(q, "Narrower", after, before=run)
    assert not wrong.correct and "'wider'" in wrong.message
    with pytest.raises(inscore.InscoreValueError, match="before"):
        check(q, "wider", after)
    num = _question(kind="prediction", answer="sigma('b1')", tolerance=0.1, change={"T1": 5.0})
    assert check(num, evaluate("sigma('b1')", after), after, before=run).correct


def test_a_choice_is_checked_by_its_options_correct_flag():
    q = _question(kind="choice", options=(L.Option("a", False, "No: a."), L.Option("b", True, "Yes: b.")))
    v = check(q, 1, None)
    assert v.correct and v.expected == "b" and v.message == "Yes: b."
    v = check(q, "a", None)
    assert not v.correct and v.message == "No: a." and v.expected == "b"
    assert not check(q, "c", None).correct


def test_a_question_that_cannot_be_computed_on_this_run_is_not_right(run):
    q = _question(answer="outage_sigma('x')", tolerance=0.1)
    v = check(q, 1.0, run)
    assert not v.correct and v.expected is None and "outage" in v.message


# --------------------------------------------------------------------------- the parser
GOOD = '''\
+++
title = "A small lab"
+++
The introduction.

+++
id = "s1"
title = "Step one"
tab = "Estimates"
figures = ["estimates.est_x"]
controls = ["T1", "q1"]

[scenario]
seed = 2
T1 = 5
outage = true
outage_window = [10, 20]
mode = "compare"

[[question]]
id = "n"
kind = "numeric"
ask = "sigma?"
answer = "sigma('x', 'steady')"
tolerance = 0.05
hint = "h"
worked = "w"

[[question]]
id = "p"
kind = "prediction"
ask = "predict"
options = ["up", "down"]
change = { T1 = 50.0 }
answer = "'up' if sigma('b1') > before(sigma('b1')) else 'down'"

[[question]]
id = "c"
kind = "choice"
ask = "why?"
[[question.option]]
text = "one"
correct = true
feedback = "yes"
[[question.option]]
text = "two"
feedback = "no"
+++
Step one's text.

```
+++
```

+++
id = "s2"
title = "Step two"
+++
'''


def test_a_good_file_is_parsed():
    lab = parse_lab(GOOD, source="good.md", tabs=TABS, figures=FIGURES)
    assert (lab.title, lab.source, lab.text) == ("A small lab", "good.md", "The introduction.")
    assert lab.id == "a-small-lab"
    s1, s2 = lab.steps
    assert s1.tab == "Estimates (Fig. 6-9)" and s1.figures == ("estimates.est_x",)
    assert s1.controls == ("T1", "q1") and s1.line == 6 and s2.line == GOOD.splitlines().index("id = \"s2\"")
    assert s1.scenario == {"seed": 2, "T1": 5.0, "outage": True, "outage_window": (10.0, 20.0),
                           "mode": "compare"}
    assert s1.text.startswith("Step one's text.") and "+++" in s1.text  # the fenced +++ is text
    n, p, c = s1.questions
    assert (n.kind, n.tolerance, n.tolerance_kind) == ("numeric", 0.05, "relative")
    assert (n.hint, n.worked) == ("h", "w")
    assert p.options == (L.Option("up"), L.Option("down")) and p.change == {"T1": 50.0}
    assert c.answer is None and [o.correct for o in c.options] == [True, False]
    assert c.options[1].feedback == "no" and n.line == GOOD.splitlines().index("[[question]]") + 1
    assert s2.questions == () and lab.step("s2") is s2
    assert lab.to_dict()["steps"][0]["scenario"]["outage_window"] == [10.0, 20.0]
    assert parse_lab("\ufeff" + GOOD.replace("\n", "\r\n")).steps[0].questions == s1.questions


def _bad(replace: str, with_: str, **kw) -> LabFileError:
    assert replace in GOOD, replace
    text = GOOD.replace(replace, with_, 1)
    with pytest.raises(LabFileError) as e:
        parse_lab(text, source="lab.md", **kw)
    err = e.value
    assert str(err).startswith(f"lab.md line {err.line}: "), str(err)
    assert str(err).endswith("."), str(err)
    return err


def _line_of(text: str) -> int:
    return GOOD.splitlines().index(text) + 1


#: (replace, with, the line the error names (its text in the changed file; "#n": the n-th
#: [[question]]), the field, words of the sentence)
BAD = [
    ('tolerance = 0.05', 'tolerance = "five"', 'tolerance = "five"', "tolerance", "'five'"),
    ('tolerance = 0.05', 'tolerance = 5', 'tolerance = 5', "tolerance", "fraction"),
    ('hint = "h"', 'hint = "h"\ntolerence = 1', 'tolerence = 1', "tolerence", "did you mean 'tolerance'"),
    ('controls = ["T1", "q1"]', 'controls = ["T1", "q1"]\nbogus = 1', 'bogus = 1', "bogus", "unknown key"),
    ('feedback = "no"', 'feedback = "no"\nright = true', 'right = true', "right", "unknown key"),
    ('title = "A small lab"', 'title = "A small lab"\nname = "x"', 'name = "x"', "name", "unknown key"),
    ('title = "Step one"', 'title = 5', 'title = 5', "title", "string"),
    ('figures = ["estimates.est_x"]', 'figures = "x"', 'figures = "x"', "figures", "list"),
    ('controls = ["T1", "q1"]', 'controls = ["T1", "q9"]', 'controls = ["T1", "q9"]', "controls", "'q9'"),
    ('T1 = 5\n', 'T3 = 5\n', 'T3 = 5', "scenario.T3", "'T3'"),
    ('T1 = 5\n', 'T1 = 1e6\n', 'T1 = 1e6', "scenario.T1", "between 0.01 and 10000 s"),
    ('seed = 2', 'seed = 2.5', 'seed = 2.5', "scenario.seed", "whole number"),
    ('mode = "compare"', 'mode = "indirect"', 'mode = "indirect"', "scenario.mode", "'indirect'"),
    ('outage = true', 'outage = 1', 'outage = 1', "scenario.outage", "true or false"),
    ('outage_window = [10, 20]', 'outage_window = [20, 10]', 'outage_window = [20, 10]',
     "scenario.outage_window", "start < end"),
    ('T1 = 5\n', 'T1 = 5\nh = 0.1\nT2 = 0.04\n', '[scenario]', "scenario", "unstable"),
    ('change = { T1 = 50.0 }', 'change = { T9 = 50.0 }', 'change = { T9 = 50.0 }', "change.T9", "'T9'"),
    ('change = { T1 = 50.0 }', 'change = { h = 0.1, T2 = 0.04 }', 'change = { h = 0.1, T2 = 0.04 }', "change",
     "unstable"),
    ('kind = "numeric"', 'kind = "essay"', 'kind = "essay"', "kind", "'essay'"),
    ('answer = "sigma(\'x\', \'steady\')"\n', '', '#1', "answer", "needs answer"),
    ('tolerance = 0.05\n', '', '#1', "tolerance", "needs tolerance"),
    ('text = "one"\ncorrect = true', 'text = "one"\ncorrect = false', '#3', "correct", "correct = true"),
    ('text = "one"\ncorrect = true', 'text = "one"\ncorrect = "yes"', 'correct = "yes"', "correct",
     "true or false"),
    ("answer = \"sigma('x', 'steady')\"", "answer = \"sigma('x'\"", "answer = \"sigma('x'\"", "answer",
     "does not parse"),
    ("answer = \"sigma('x', 'steady')\"", "answer = \"sgma('x')\"", "answer = \"sgma('x')\"", "answer",
     "'sgma'"),
    ("answer = \"sigma('x', 'steady')\"", "answer = \"sigma('y')\"", "answer = \"sigma('y')\"", "answer",
     "'y'"),
    ("answer = \"sigma('x', 'steady')\"", "answer = \"before(T1)\"", "answer = \"before(T1)\"", "answer",
     "prediction"),
    ('change = { T1 = 50.0 }\n', '', '#2', "change", "needs change"),
    ('options = ["up", "down"]', 'options = ["up"]', 'options = ["up"]', "options", "two"),
    ('id = "p"', 'id = "n"', 'id = "n"\nkind = "prediction"', "id", "twice"),
    ('id = "s2"', 'id = "s1"', 'id = "s1"\ntitle = "Step two"', "id", "twice"),
    ('id = "s2"', 'id = "s 2"', 'id = "s 2"', "id", "letters"),
    ('title = "Step two"', 'title = "Step two"\nlist = [1,', '+++\n', "toml", "valid TOML"),
]


@pytest.mark.parametrize("replace, with_, line_text, field, words", BAD)
def test_a_bad_file_is_refused_with_its_line_and_field(replace, with_, line_text, field, words):
    err = _bad(replace, with_, tabs=TABS, figures=FIGURES)
    assert err.field == field, str(err)
    assert words in str(err), str(err)
    text = GOOD.replace(replace, with_, 1)
    if line_text.startswith("#"):  # the n-th question's [[question]] line
        starts = [i for i, x in enumerate(text.splitlines()) if x == "[[question]]"]
        want = starts[int(line_text[1:]) - 1] + 1
    elif field == "toml":  # the unterminated list: TOML finds it at the closing +++ of that step
        want = text.index(with_) and text[:text.index(with_)].count("\n") + 3
    else:
        pos = text.index(line_text) if line_text.count("\n") == 0 else text.rindex(line_text)
        want = text[:pos].count("\n") + 1
    assert err.line == want, (str(err), want)


def test_tabs_and_figures_are_checked_against_the_given_names():
    err = _bad('tab = "Estimates"', 'tab = "Estimations"', tabs=TABS)
    assert err.field == "tab" and "'Estimations'" in str(err) and err.line == _line_of('tab = "Estimates"')
    err = _bad('figures = ["estimates.est_x"]', 'figures = ["estimates.nope"]', figures=FIGURES)
    assert err.field == "figures" and "'estimates.nope'" in str(err)
    err = _bad('figures = ["estimates.est_x"]', 'figures = ["nodot"]')  # no list: word.word
    assert err.field == "figures"
    parse_lab(GOOD.replace('tab = "Estimates"', 'tab = "anything"'))  # no tabs given: any tab


@pytest.mark.parametrize("text, words, line", [
    ("Hello\n+++\ntitle = \"x\"\n+++\n", "begins with its own front matter", 1),
    ("+++\ntitle = \"x\"\n", "never closed", 1),
    ("", "empty", 1),
    ("+++\ntitle = \"x\"\n+++\nno steps\n", "no step", 1),
    ("+++\ntitle = \"x\"\n+++\n+++\nid = \"a\"\ntitle = \"A\"\n[[question]]\nid = \"q\"\nkind = \"choice\"\n"
     "ask = \"?\"\n[[question.option]]\ntext = \"only\"\ncorrect = true\n+++\n", "at least two", 7),
])
def test_the_files_shape_is_checked(text, words, line):
    with pytest.raises(LabFileError) as e:
        parse_lab(text, source="f.md")
    assert words in str(e.value) and e.value.line == line, str(e.value)


def test_read_lab_reads_a_file_and_refuses_one_it_cannot_read(tmp_path):
    good = tmp_path / "good.md"
    good.write_text(GOOD, encoding="utf-8")
    assert L.read_lab(good).source == str(good)
    with pytest.raises(LabFileError, match="cannot be read") as e:
        L.read_lab(tmp_path / "missing.md")
    assert e.value.line == 0
    binary = tmp_path / "bin.md"
    binary.write_bytes(b"\xff\xfe+++")
    with pytest.raises(LabFileError, match="not UTF-8"):
        L.read_lab(binary)


# --------------------------------------------------------------------------- the shipped lab
@pytest.fixture(scope="module")
def shipped():
    return L.default_lab(tabs=TABS, figures=FIGURES)


def test_the_shipped_lab_has_the_tasks_and_the_next_steps(shipped):
    assert [s.id for s in shipped.steps] == ["task1", "task2", "task3", "task4", "task5", "outage",
                                             "mistuning", "allan", "equivalence"]
    kinds = set()
    for s in shipped.steps:
        assert s.text and s.tab in TABS and 1 <= len(s.questions) <= 3, s.id
        sentences = len(re.findall(r"[.!?](?:\s+(?=[A-Z`])|\s*$)", s.text))
        assert 2 <= sentences <= 4, (s.id, sentences)
        for q in s.questions:
            assert q.hint and q.worked, (s.id, q.id)
            kinds.add(q.kind)
            if q.kind == "choice":
                assert all(o.feedback for o in q.options), (s.id, q.id)
    assert kinds == {"numeric", "prediction", "choice"}
    assert inscore.default_lab() is L.default_lab() and inscore.default_lab().title == shipped.title


def test_the_tab_titles_are_the_dashboards():
    from app.views.registry import TABS as VIEWS

    titles = {cls.title for cls in VIEWS}
    assert set(TABS) <= titles, set(TABS) - titles


def _wrong_number(q: L.Question, expected: float) -> float:
    return expected * (1 + 5 * q.tolerance) + (5 * q.tolerance if q.tolerance_kind == "absolute" else 0.0)


@pytest.mark.parametrize("step_id", ["task1", "task2", "task3", "task4", "task5", "outage", "mistuning",
                                     "allan", "equivalence"])
def test_every_answer_of_the_shipped_lab_computes_and_checks(shipped, step_id):
    step = shipped.step(step_id)
    run = run_values(step_values(step.scenario))
    for q in step.questions:
        if q.kind == "choice":
            right = next(i for i, o in enumerate(q.options) if o.correct)
            wrong = next(i for i, o in enumerate(q.options) if not o.correct)
            assert check(q, right, run).correct
            v = check(q, wrong, run)
            assert not v.correct and v.message == q.options[wrong].feedback
            continue
        if q.kind == "numeric":
            expected = evaluate(q.answer, run)
            assert isinstance(expected, float) and math.isfinite(expected), (step_id, q.id, expected)
            assert check(q, expected, run).correct, (step_id, q.id)
            assert not check(q, _wrong_number(q, expected), run).correct, (step_id, q.id)
            continue
        after = run_values(step_values(step.scenario, q.change))
        expected = evaluate(q.answer, after, before=run)
        assert expected in [o.text for o in q.options], (step_id, q.id, expected)
        assert check(q, expected, after, before=run).correct
        other = next(o.text for o in q.options if o.text != expected)
        assert not check(q, other, after, before=run).correct


# --------------------------------------------------------------------------- reproduce
def _exec(snippet: str) -> dict:
    ns: dict = {}
    with contextlib.redirect_stdout(io.StringIO()) as out:
        exec(compile(snippet, "<snippet>", "exec"), ns)  # the test runs the student's snippet
    ns["_printed"] = out.getvalue()
    return ns


@pytest.mark.parametrize("values, tuning", [
    ({"seed": 4, "discretization": "euler", "duration": 20.0}, None),
    ({"seed": 5, "discretization": "exact", "h": 0.005, "duration": 15.0, "T1": 3.0}, None),
    ({"seed": 6, "duration": 30.0}, inscore.Tuning(q_scale=0.3, Q=(0.02, 0.1, 0.003, 0.2), R=(0.002, 5e-5))),
    ({"seed": 7, "duration": 40.0, "outage": True, "outage_window": (10.0, 22.5),
      "mode": "indirect-feedback"}, None),
    ({"seed": 8, "duration": 25.0, "mode": "compare", "tuning": "mistuned", "r_scale": 3.0}, None),
])
def test_the_reproduce_snippet_recreates_the_run_to_the_last_bit(values, tuning):
    sc, tu, mode, seed = L.scenario_of(values)
    tu = tuning or tu
    sim = inscore.simulate(sc, seed=seed)
    modes = inscore.MODES if mode == "compare" else (mode,)
    ests = {m: inscore.run_filter(sim, m, tu) for m in modes}
    snippet = L.reproduce_snippet(sc, tu, mode, seed)
    assert "inscore.Scenario(" in snippet and "inscore.summarize" in snippet
    ns = _exec(snippet)
    assert ns["scenario"] == sc and ns["tuning"] == tu
    assert np.array_equal(ns["sim"].y, sim.y) and np.array_equal(ns["sim"].u, sim.u)
    for m, est in ests.items():
        got = ns["ests"][m] if mode == "compare" else ns["est"]
        assert np.array_equal(got.x_hat, est.x_hat), m
    assert "rmse=" in ns["_printed"]
    for f in ("q1", "r2", "profile"):  # only the fields that differ from the defaults
        assert f"{f}=" not in snippet.split("tuning =")[0]


def test_the_snippet_runs_the_smoother_when_asked():
    sc = inscore.Scenario(duration=10.0, outages=((3.0, 6.0),))
    ns = _exec(L.reproduce_snippet(sc, None, "direct", 3, smooth=True))
    want = inscore.smooth(inscore.run_filter(inscore.simulate(sc, seed=3)))
    assert np.array_equal(ns["smoothed"].x_s, want.x_s) and "smoothed RMSE" in ns["_printed"]


def test_the_snippet_names_only_changed_fields():
    snippet = L.reproduce_snippet(inscore.Scenario(), inscore.Tuning(), "direct", 0)
    assert "scenario = inscore.Scenario()" in snippet and "tuning = inscore.Tuning()" in snippet
    with pytest.raises(inscore.InscoreValueError, match="mode"):
        L.reproduce_snippet(inscore.Scenario(), None, "sideways", 0)


# --------------------------------------------------------------------------- --lab FILE
def test_a_bad_lab_file_stops_the_dashboard_with_its_sentence(tmp_path):
    bad = tmp_path / "bad.md"
    bad.write_text(GOOD.replace("tolerance = 0.05", 'tolerance = "five"'), encoding="utf-8")
    p = subprocess.run([sys.executable, "-m", "inscore.cli", "dashboard", "--lab", str(bad), "--port", "1"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, (p.stdout, p.stderr)
    line = _line_of("tolerance = 0.05")
    assert f"{bad} line {line}: step 's1', question 'n': tolerance = 'five' is not allowed" in p.stderr
    assert "open http" not in p.stdout
    env = {**__import__("os").environ, "INSCORE_LAB": str(tmp_path / "missing.md")}
    p = subprocess.run([sys.executable, "-m", "app", "--num-procs", "1"], capture_output=True, text=True,
                       timeout=120, env=env)
    assert p.returncode == 2 and "missing.md: the lab file cannot be read" in p.stderr


def test_the_server_keeps_the_lab_it_read(tmp_path, monkeypatch):
    from app.server import serve

    assert serve._OPTIONS["lab"][0] == "INSCORE_LAB"
    assert "--lab" in serve.build_parser().format_help()
    good = tmp_path / "mine.md"
    good.write_text(GOOD, encoding="utf-8")
    monkeypatch.setattr(serve, "_LAB", [])
    assert serve.resolve_settings(["--lab", str(good)], env={}).lab == str(good)
    assert serve.resolve_settings([], env={"INSCORE_LAB": str(good)}).lab == str(good)
    lab = serve.load_lab(str(good), lambda: (TABS, FIGURES))
    assert serve.current_lab() is lab and lab.title == "A small lab"
    monkeypatch.setattr(serve, "_LAB", [])
    monkeypatch.delenv("INSCORE_LAB", raising=False)
    assert serve.current_lab() is L.default_lab()


def test_inscore_lab_checks_a_file_and_prints_the_expected_values(tmp_path, capsys):
    from inscore.cli import main

    assert main(["lab", "--answers"]) == 0
    out = capsys.readouterr().out
    assert "9 steps" in out and "numeric 'sigma_x': 0.0539782" in out and "'they still agree'" in out
    bad = tmp_path / "bad.md"
    bad.write_text(GOOD.replace("seed = 2", "seed = -2"), encoding="utf-8")
    assert main(["lab", str(bad)]) == 2
    assert f"inscore lab: error: {bad} line {_line_of('seed = 2')}: step 's1': scenario: seed = -2" in \
        capsys.readouterr().err
    no_outage = tmp_path / "no_outage.md"
    no_outage.write_text(GOOD.replace("outage = true", "outage = false").replace(
        "sigma('x', 'steady')", "outage_sigma('x')"), encoding="utf-8")
    assert main(["lab", str(no_outage), "--answers"]) == 1
    assert "cannot be computed: outage_sigma() needs an outage" in capsys.readouterr().out


def test_the_teachers_doc_lists_every_quantity():
    doc = (pathlib.Path(__file__).parent.parent / "docs" / "lab-files.md").read_text(encoding="utf-8")
    assert L.quantity_table() in doc  # regenerate the table in docs/lab-files.md when a quantity changes


def test_every_public_name_of_the_lab_is_documented():
    import inspect

    for name in L.__all__:
        obj = getattr(L, name)
        if inspect.isclass(obj) or inspect.isfunction(obj):
            assert (obj.__dict__.get("__doc__") if inspect.isclass(obj) else obj.__doc__), name


def test_the_package_data_holds_the_shipped_lab():
    from importlib import resources

    text = resources.files("inscore.lab").joinpath("labs", "ttk5-lab2.md").read_text(encoding="utf-8")
    assert textwrap.dedent(text).startswith("+++\ntitle = ")


def test_the_dashboards_run_gives_the_same_answers(shipped):
    """The dashboard's own run (app.page.results.compute of the step's values) and the engine's
    (inscore.lab.run_values) are the same run: every answer has the same value on both."""
    from app.page.results import compute

    for step in shipped.steps:
        values = step_values(step.scenario)
        mine, theirs = run_values(values), compute(values)
        assert theirs.scenario == mine.scenario and theirs.tuning == mine.tuning, step.id
        for q in step.questions:
            if q.kind == "numeric":
                assert evaluate(q.answer, theirs) == evaluate(q.answer, mine), (step.id, q.id)
            elif q.kind == "prediction":
                after = step_values(step.scenario, q.change)
                assert evaluate(q.answer, compute(after), before=theirs) == \
                    evaluate(q.answer, run_values(after), before=mine), (step.id, q.id)
