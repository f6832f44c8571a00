"""The sensor and aiding grade selects in a real browser: controls, URL, two links.

Screenshots (look at them): ``artifacts/grades_{consumer,tactical}_{laptop,phone}.png``.
"""

from __future__ import annotations

import pytest
from playwright.sync_api import expect

from inscore.sensors import AIDING_GRADES, SENSOR_GRADES, datasheet_figures

pytestmark = pytest.mark.browser

NOISE = ("q1 (m^2/s^3)", "q2 (m^2/s^5)", "q3 (rad^2/s)", "q4 (rad^2/s^3)", "T1 (s)", "T2 (s)")


def sheet(page, name: str) -> str:
    """The datasheet-unit text beside control ``name``."""
    return page.pg.locator(f"#ic-{name}-sheet").inner_text()


def wait_url(page, part: str) -> None:
    page.pg.wait_for_function(f"() => location.search.includes({part!r})")


def engine_sheet(grade: str) -> dict[str, str]:
    f = SENSOR_GRADES[grade].fields()
    return datasheet_figures(f["q1"], f["q2"], f["q3"], f["q4"], f["T1"], f["T2"]).side_texts()


def test_the_grade_selects_change_the_controls_and_the_url(page):
    sensor, aiding = page.control("sensor grade"), page.control("aiding grade")
    assert (sensor.input_value(), aiding.input_value()) == ("lab", "lab")
    assert sheet(page, "q3") == engine_sheet("lab")["q3"]
    s = page.sources()
    sensor.select_option("tactical")
    s = page.wait_change("est_x", s)
    wait_url(page, "sensor=tactical")
    assert page.value_text("T1 (s)") == "3600" and page.value_text("q1 (m^2/s^3)") == "1.00e-6"
    for name in ("q1", "q2", "q3", "q4"):
        page.pg.locator(f"#ic-{name}-sheet", has_text=engine_sheet("tactical")[name]).wait_for()
    aiding.select_option("gnss")
    s = page.wait_change("est_x", s)
    wait_url(page, "aiding=gnss")
    assert page.value_text("aiding interval (s)") == "1" and page.value_text("r1 (m^2 s)") == "4"
    page.press("q1 (m^2/s^3)", "ArrowRight")  # moving a control afterwards: "custom"
    wait_url(page, "sensor=custom")
    expect(sensor).to_have_value("custom")
    assert aiding.input_value() == "gnss"
    sensor.focus()  # the keyboard picks a grade too (a native select)
    page.pg.keyboard.press("End")
    wait_url(page, f"sensor={list(SENSOR_GRADES)[-1]}")
    assert page.errors == []


@pytest.mark.parametrize("size, viewport", [("laptop", (1440, 900)), ("phone", (390, 844))])
def test_two_links_consumer_and_tactical_show_different_values(open_page, artifacts, size, viewport):
    shown = {}
    for grade in ("consumer", "tactical"):
        p = open_page(f"?sensor={grade}&aiding=gnss", viewport)
        p.open_controls()  # a phone shows the sidebar closed
        assert p.control("sensor grade").input_value() == grade
        assert p.control("aiding grade").input_value() == "gnss"
        want = engine_sheet(grade)
        for name in ("q1", "q2", "q3", "q4"):
            p.pg.locator(f"#ic-{name}-sheet", has_text=want[name]).wait_for()
        shown[grade] = [p.value_text(label) for label in NOISE]
        aid = p.pg.locator("output[for='ic-aid_interval']").text_content()  # folded away on a phone
        assert aid == f"{AIDING_GRADES['gnss'].aid_interval:g}"
        wait_url(p, f"sensor={grade}")
        assert "aiding=gnss" in p.pg.url
        p.pg.screenshot(path=str(artifacts / f"grades_{grade}_{size}.png"))
        assert p.errors == []
    assert shown["consumer"] != shown["tactical"]
    assert shown["consumer"][4] == "100" and shown["tactical"][4] == "3600"  # T1


def test_an_unknown_grade_in_the_link_is_one_sentence(open_page):
    p = open_page("?sensor=phone")
    assert p.shows("sensor grade = 'phone' is not allowed")
    assert p.control("sensor grade").input_value() == "lab"
