"""The parameter table (inscore.fields) agrees with the engine's dataclasses."""

import dataclasses

import pytest

import inscore
from inscore.fields import FIELDS, GROUPS, fields_in


def test_every_scenario_and_tuning_field_default_matches_the_table():
    sc, tu = inscore.Scenario(), inscore.Tuning()
    for f in FIELDS.values():
        if f.target == "scenario":
            assert getattr(sc, f.name) == pytest.approx(f.default), f.name
        elif f.target == "tuning":
            assert getattr(tu, f.name) == f.default, f.name


def test_table_names_are_real_fields_and_defaults_lie_in_bounds():
    sc_names = {f.name for f in dataclasses.fields(inscore.Scenario)}
    tu_names = {f.name for f in dataclasses.fields(inscore.Tuning)}
    for f in FIELDS.values():
        if f.target == "scenario":
            assert f.name in sc_names
        if f.target == "tuning":
            assert f.name in tu_names
        assert f.scale in ("log", "linear")
        assert f.group in GROUPS
        assert f.help.endswith("."), f.name
        if f.kind == "float":
            assert f.in_bounds(f.default), f.name
        if f.choices:
            assert f.default in f.choices
        if f.scale == "log":
            assert f.bounds[0] > 0, f.name


def test_groups_follow_the_lab_order():
    assert [f.name for f in fields_in("imu")] == ["sensor", "q1", "q2", "q3", "q4", "T1", "T2", "h"]
    assert [f.name for f in fields_in("aiding")][:2] == ["aiding", "aid_interval"]
    assert sum(len(fields_in(g)) for g in GROUPS) == len(FIELDS)
    with pytest.raises(ValueError, match="group"):
        fields_in("nope")


def test_every_sensor_and_aiding_grade_lies_inside_the_control_bounds():
    for g in inscore.SENSOR_GRADES.values():
        for k, v in g.fields().items():
            assert FIELDS[k].in_bounds(v), (g.name, k, v)
    for a in inscore.AIDING_GRADES.values():
        for k, v in a.fields(h=0.01).items():
            assert FIELDS[k].in_bounds(v), (a.name, k, v)


def test_check_value_takes_each_fields_default_and_refuses_values_outside_the_table():
    from inscore.fields import check_value

    for name, f in FIELDS.items():
        default = list(f.default) if f.kind == "range" else f.default
        assert check_value(name, default) == (tuple(f.default) if f.kind == "range" else f.default), name
    assert check_value("T1", 5) == 5.0 and isinstance(check_value("T1", 5), float)
    assert check_value("seed", 3.0) == 3 and isinstance(check_value("seed", 3.0), int)
    assert check_value("mode", "compare", choices=("direct", "compare")) == "compare"
    for name, value, words in (("mode", "compare", "choose one of"), ("T1", True, "a number"),
                               ("T1", 1e6, "between 0.01 and 10000 s"), ("seed", -1, "whole number"),
                               ("seed", 1.5, "whole number"), ("h", float("nan"), "finite"),
                               ("outage", 1, "true or false"), ("outage_window", [5, 1], "start < end"),
                               ("outage_window", [1, 2, 3], "[start, end]"), ("nope", 1, "not a field")):
        with pytest.raises(inscore.InscoreValueError, match=name) as e:
            check_value(name, value)
        assert words in str(e.value) and e.value.param == name, str(e.value)


def test_check_value_reads_what_a_link_sends_only_when_asked():
    from inscore.fields import check_value

    assert check_value("smooth", "1", text=True) is True
    assert check_value("smooth", "false", text=True) is False
    assert check_value("T1", "5", text=True) == 5.0
    assert check_value("outage_window", ("1", "2"), text=True) == (1.0, 2.0)
    for name, value in (("smooth", "1"), ("T1", "5"), ("outage_window", ("1", "2"))):
        with pytest.raises(inscore.InscoreValueError, match=f"^{name} = "):
            check_value(name, value)
    with pytest.raises(inscore.InscoreValueError, match=r"^T1 \(s\) = 'abc' is not allowed: give a number"):
        check_value("T1", "abc", text=True, title="T1 (s)")
    with pytest.raises(inscore.InscoreValueError, match="the first 40 of 100,000 characters"):
        check_value("T1", "x" * 100_000, text=True)
