"""Validation: every bad input gives InscoreValueError with a message a student can act on."""

from __future__ import annotations

import math
import warnings

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import inscore

INF, NAN = math.inf, math.nan

# (fields, words the message must contain: the parameter, the value, the allowed range)
CASES = [
    ({"h": 0.0}, ["h = 0.0", "greater than 0"]),
    ({"h": -0.01}, ["h = -0.01", "greater than 0"]),
    ({"duration": 0}, ["duration = 0", "greater than 0"]),
    ({"duration": -5.0}, ["duration = -5.0", "greater than 0"]),
    ({"aid_interval": 0.005}, ["aid_interval = 0.005", ">= h = 0.01"]),
    ({"aid_interval": 200.0}, ["aid_interval = 200.0", "<= duration = 100 s"]),
    ({"aid_interval": 0.105}, ["aid_interval = 0.105", "whole multiple of h = 0.01", "0.1", "0.11"]),
    ({"T1": 0.0}, ["T1 = 0.0", "greater than 0"]),
    ({"T2": -1.0}, ["T2 = -1.0", "greater than 0"]),
    ({"q1": -1e-3}, ["q1 = -0.001", ">= 0"]),
    ({"q4": -2.0}, ["q4 = -2.0", ">= 0"]),
    ({"r1": -1.0}, ["r1 = -1.0", "greater than 0"]),
    ({"r2": 0.0}, ["r2 = 0.0", "greater than 0"]),
    ({"h": NAN}, ["h = nan", "finite"]),
    ({"q2": INF}, ["q2 = inf", "finite"]),
    ({"duration": INF}, ["duration = inf", "finite"]),
    ({"amplitude": NAN}, ["amplitude = nan", "finite"]),
    ({"x0": (0, 0, NAN, 0, 0)}, ["x0[2] = nan", "finite"]),
    ({"P0": (1, 1, 1, 1)}, ["P0", "exactly 5 entries"]),
    ({"P0": (1, 1, 0, 1, 1)}, ["P0[2] = 0", "greater than 0"]),
    ({"outages": ((50.0, 40.0),)}, ["outages[0] = (50.0, 40.0)", "0 <= start < end <= duration = 100 s"]),
    ({"outages": ((90.0, 120.0),)}, ["outages[0]", "end <= duration = 100 s"]),
    ({"outages": ((-1.0, 3.0),)}, ["outages[0]", "0 <= start"]),
    ({"outages": ((1.0, NAN),)}, ["outages[0] end = nan", "finite"]),
    ({"outages": ((1.0, 2.0, 3.0),)}, ["outages[0]", "(start, end) pair"]),
    ({"duration": 1e6, "h": 0.001}, ["1,000,000,001 steps", "limit of 20,000,000 steps", "GB"]),
    ({"h": 0.4, "aid_interval": 0.4}, ["h = 0.4", "T2 = 0.2", "unstable", "h >= 2*T2 = 0.4",
                                       'discretization="exact"']),
    ({"h": 1.0, "aid_interval": 1.0, "T1": 0.5, "T2": 5}, ["T1 = 0.5", "unstable"]),
    ({"profile": "zigzag"}, ["profile = 'zigzag'", "'lab'", "'still'"]),
    ({"discretization": "rk4"}, ["discretization = 'rk4'", "euler", "exact"]),
    ({"frequency": -1.0}, ["frequency = -1.0", ">= 0 Hz"]),
    ({"h": "fast"}, ["h = 'fast'", "number"]),
]


@pytest.mark.parametrize("kw,words", CASES, ids=[str(c[0]) for c in CASES])
def test_each_bad_value_names_parameter_value_and_range(kw, words):
    with pytest.raises(inscore.InscoreValueError) as exc:
        inscore.Scenario(**kw)
    msg = str(exc.value)
    for w in words:
        assert w in msg, (w, msg)
    assert isinstance(exc.value, ValueError)


@pytest.mark.parametrize("kw,words", [
    ({"q_scale": 0.0}, ["q_scale = 0.0", "greater than 0"]),
    ({"r_scale": NAN}, ["r_scale = nan", "finite"]),
    ({"Q": (1, 2, 3)}, ["Q", "exactly 4 entries"]),
    ({"R": (1.0, -1.0)}, ["R[1] = -1.0", "greater than 0"]),
    ({"P0": (1, 1, 1, 1, INF)}, ["P0[4] = inf", "finite"]),
])
def test_tuning_validation(kw, words):
    with pytest.raises(inscore.InscoreValueError) as exc:
        inscore.Tuning(**kw)
    for w in words:
        assert w in str(exc.value)


def test_euler_variance_inflation_is_a_note_not_a_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # notes are data: making the scenario never warns
        sc = inscore.Scenario(h=0.05, aid_interval=0.1, T1=5.0)
        exact = inscore.Scenario(h=0.05, aid_interval=0.1, discretization="exact")
    assert sc.n_steps == 2001
    (note,) = sc.notes()
    assert "inflates the b2 variance by 14.3%" in note
    assert exact.notes() == ()
    assert inscore.Scenario().notes() == ()  # the lab's h/2T2 = 2.5%: below the 5% threshold


def test_aid_interval_is_snapped_to_a_whole_multiple():
    sc = inscore.Scenario(h=0.01, aid_interval=0.1000000001)
    assert sc.aid_every == 10 and sc.aid_interval == pytest.approx(0.1)


def test_step_count_keeps_the_last_sample_through_binary_rounding():
    assert 0.3 / 0.1 < 3 and inscore.step_count(0.3, 0.1) == 4  # t = 0, 0.1, 0.2, 0.3
    assert inscore.step_count(100, 0.01) == 10_001 and inscore.step_count(0.35, 0.1) == 4
    sc = inscore.Scenario(duration=0.3, h=0.1, aid_interval=0.1)
    assert sc.n_steps == inscore.step_count(sc.duration, sc.h) == 4


def test_snap_aid_interval_is_the_nearest_whole_multiple_of_at_least_one_step():
    assert inscore.snap_aid_interval(0.01, 0.1) == pytest.approx(0.1)
    assert inscore.snap_aid_interval(0.1, 0.26) == pytest.approx(0.3)
    assert inscore.snap_aid_interval(0.1, 0.01) == pytest.approx(0.1)  # never less than h
    grade = inscore.aiding_grade("gnss")  # 1 Hz
    assert grade.fields(h=0.3)["aid_interval"] == inscore.snap_aid_interval(0.3, 1.0)


def test_replace_validates_and_dict_round_trip():
    sc = inscore.Scenario(outages=[(1, 2)], P0=[1, 1, 1, 1, 1])
    assert sc.outages == ((1.0, 2.0),) and sc.P0 == (1.0,) * 5
    assert inscore.Scenario.from_dict(sc.to_dict()) == sc
    with pytest.raises(inscore.InscoreValueError, match="h = -1"):
        sc.replace(h=-1)
    with pytest.raises(inscore.InscoreValueError, match="unknown scenario field.*speed"):
        inscore.Scenario.from_dict({"speed": 1})


floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.floats(min_value=1e-4, max_value=10), st.just(0.0))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(h=floats, duration=floats, aid=floats, T1=floats, T2=floats, q=floats, r=floats,
       disc=st.sampled_from(["euler", "exact"]), profile=st.sampled_from(sorted(inscore.PROFILES)),
       out=st.lists(st.tuples(floats, floats), max_size=2))
def test_no_scenario_fails_with_anything_but_the_validation_error(h, duration, aid, T1, T2, q, r,
                                                                  disc, profile, out):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", inscore.InscoreWarning)
            sc = inscore.Scenario(h=h, duration=duration, aid_interval=aid, T1=T1, T2=T2, q1=q,
                                  q2=q, r1=r, discretization=disc, profile=profile, outages=out)
    except inscore.InscoreValueError as exc:
        assert str(exc) and "=" in str(exc)
        return
    if sc.n_steps <= 50_000:
        sim = inscore.simulate(sc, seed=0)
        est = inscore.run_filter(sim)
        assert est.x_hat.shape == (sc.n_steps, 5)
        assert sim.y.shape[0] == est.innovation.shape[0]
