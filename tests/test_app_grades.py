"""The sensor and aiding grade selects: controls, one run, "custom", URL, side texts."""

from __future__ import annotations

import numpy as np
import pytest
from panel.io.location import Location

import inscore
from app.page.dashboard import Dashboard
from app.page.grades import matching_grade, with_grades
from inscore.fields import FIELDS
from inscore.sensors import AIDING_GRADES, SENSOR_GRADES, datasheet_figures

SENSOR = ("q1", "q2", "q3", "q4", "T1", "T2")
AIDING = ("aid_interval", "r1", "r2")


def at_url(search: str) -> tuple[Dashboard, list[str]]:
    """A dashboard built as a served session whose page URL is ``search``."""
    d = Dashboard()
    d.link.location = Location(search=search)
    return d, d.read_url()


@pytest.fixture
def dash():
    return Dashboard()


def test_the_selects_are_fields_with_custom_and_every_grade_and_show_the_lab_at_first(dash):
    assert FIELDS["sensor"].choices == ("custom", *SENSOR_GRADES)
    assert FIELDS["aiding"].choices == ("custom", *AIDING_GRADES)
    assert (dash.state.sensor, dash.state.aiding) == ("lab", "lab")
    spec = {f["name"]: f for g in dash.controls.spec for f in g["fields"]}
    assert spec["sensor"]["label"] == "sensor grade" and spec["aiding"]["label"] == "aiding grade"
    by_group = {g["name"]: [f["name"] for f in g["fields"]] for g in dash.controls.spec}
    assert by_group["imu"][0] == "sensor" and by_group["aiding"][0] == "aiding"


@pytest.mark.parametrize("grade", ["consumer", "tactical", "navigation", "gis-high"])
def test_choosing_a_sensor_grade_sets_its_six_fields_in_one_run(dash, grade):
    drawn = dash.runs_drawn
    dash.set("sensor", grade)
    assert dash.error == ""
    want = SENSOR_GRADES[grade].fields()
    assert {k: getattr(dash.state, k) for k in SENSOR} == want
    assert {k: getattr(dash.last.scenario, k) for k in SENSOR} == want  # the run used them
    assert {k: dash.controls.param.values()[k] for k in SENSOR} == want  # the page shows them
    assert dash.runs_drawn == drawn + 1 and dash.state.sensor == dash.controls.sensor == grade


def test_choosing_an_aiding_grade_uses_the_current_h(dash):
    dash.set("h", 0.003)
    drawn = dash.runs_drawn
    dash.set("aiding", "gnss")
    want = AIDING_GRADES["gnss"].fields(h=0.003)
    assert want["aid_interval"] == pytest.approx(0.999)  # 333 steps of h, not 1 s
    assert {k: getattr(dash.state, k) for k in AIDING} == want and dash.error == ""
    assert dash.runs_drawn == drawn + 1 and dash.state.aiding == "gnss"


def test_moving_a_control_afterwards_shows_custom_and_lab_values_show_lab_again(dash):
    dash.set("sensor", "tactical")
    dash.set("aiding", "rtk")
    drawn = dash.runs_drawn
    dash.set("q1", 2e-6)
    assert (dash.state.sensor, dash.controls.sensor, dash.state.aiding) == ("custom", "custom", "rtk")
    assert dash.runs_drawn == drawn + 1  # the select follows in the same update
    dash.set("r2", 1e-4)
    assert dash.state.aiding == "custom" and dash.controls.state["side"]["aiding"].startswith("your own")
    dash.set("q1", SENSOR_GRADES["tactical"].fields()["q1"])  # back on the grade's values
    assert dash.state.sensor == "tactical"
    dash.controls.press_reset()
    assert (dash.state.sensor, dash.state.aiding) == ("lab", "lab")


def test_choosing_custom_keeps_the_values(dash):
    dash.set("sensor", "industrial")
    before = {k: getattr(dash.state, k) for k in SENSOR}
    dash.set("sensor", "custom")
    assert dash.state.sensor == "custom" and {k: getattr(dash.state, k) for k in SENSOR} == before


def test_loading_a_scenario_shows_the_grade_it_is(dash):
    dash.load(SENSOR_GRADES["consumer"].scenario(**AIDING_GRADES["compass"].fields(h=0.01)))
    assert (dash.state.sensor, dash.state.aiding) == ("consumer", "compass")
    dash.load(inscore.Scenario(q1=0.02))
    assert (dash.state.sensor, dash.state.aiding) == ("custom", "lab")


def test_with_grades_adds_the_values_and_lets_explicit_ones_win():
    current = {f.name: f.default for f in FIELDS.values()}
    out = with_grades(current, {"sensor": "tactical", "q1": 3e-6})
    assert out["q1"] == 3e-6 and out["T1"] == 3600.0 and out["sensor"] == "custom"
    assert matching_grade("sensor", current) == "lab" and matching_grade("aiding", current) == "lab"


def test_the_url_carries_the_grade_names_both_ways():
    d, errors = at_url("?sensor=tactical&aiding=gnss")
    assert errors == [] and (d.state.sensor, d.state.aiding) == ("tactical", "gnss")
    assert {k: getattr(d.state, k) for k in SENSOR} == SENSOR_GRADES["tactical"].fields()
    assert {k: getattr(d.state, k) for k in AIDING} == AIDING_GRADES["gnss"].fields(h=0.01)
    d.write_url()
    q = d.link.location.query_params
    assert (q["sensor"], q["aiding"]) == ("tactical", "gnss")
    again, errors = at_url(d.link.location.search)  # the written link, 6 digits, opens the same
    assert errors == [] and (again.state.sensor, again.state.aiding) == ("tactical", "gnss")
    d.set("sensor", "consumer")
    d.write_url()
    assert d.link.location.query_params["sensor"] == "consumer"
    q1 = SENSOR_GRADES["consumer"].fields()["q1"]
    assert float(d.link.location.query_params["q1"]) == pytest.approx(q1, rel=1e-5)


def test_two_links_consumer_and_tactical_give_two_different_runs():
    a, _ = at_url("?sensor=consumer")
    b, _ = at_url("?sensor=tactical")
    assert (a.state.sensor, b.state.sensor) == ("consumer", "tactical")
    assert a.last.scenario.q1 != b.last.scenario.q1 and a.last.scenario.T2 == 100.0 != b.last.scenario.T2
    gyro_err = [np.std(d.last.sim.omega_m - d.last.sim.omega) for d in (a, b)]
    assert gyro_err[0] > gyro_err[1]  # the phone's gyro is noisier than the STIM300's


def test_explicit_field_keys_in_the_link_win_over_the_grade():
    d, errors = at_url("?sensor=tactical&T1=10&r1=0.5&aiding=gnss")
    assert errors == [] and d.state.T1 == 10.0 and d.state.r1 == 0.5
    assert d.state.q1 == SENSOR_GRADES["tactical"].fields()["q1"]  # the rest from the grade
    assert (d.state.sensor, d.state.aiding) == ("custom", "custom")  # the values are not the grades'


@pytest.mark.parametrize("key, allowed", [("sensor", SENSOR_GRADES), ("aiding", AIDING_GRADES)])
def test_an_unknown_grade_name_in_the_link_is_one_sentence_naming_key_and_names(key, allowed):
    d = Dashboard(location=Location(search=f"?{key}=phone"))  # read while the dashboard is built
    assert d.alert.visible and getattr(d.state, key) == "lab"
    msg = d.error
    assert f"{key} grade = 'phone' is not allowed" in msg and msg.count("not allowed") == 1
    assert all(repr(n) in msg for n in allowed)


def test_the_datasheet_side_texts_are_the_engines(dash):
    for grade in ("lab", "consumer", "navigation"):
        dash.set("sensor", grade)
        v = dash.state.values()
        want = datasheet_figures(*(v[k] for k in SENSOR)).side_texts()
        assert dash.controls.state["datasheet"] == want
        assert dash.controls.state["side"]["sensor"] == SENSOR_GRADES[grade].label
    assert "ARW" in want["q3"] and "VRW" in want["q1"] and "°/h" in want["q4"] and "µg" in want["q2"]
