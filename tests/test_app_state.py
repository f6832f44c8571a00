"""The session's state (:class:`app.page.state.SessionState`): one writer, one update per change,
the grade rule applied, the extras beside the fields."""

from __future__ import annotations

import pytest

import inscore
from app.page.state import EXTRAS, SessionState
from inscore.fields import FIELDS
from inscore.sensors import SENSOR_GRADES


def watched(state: SessionState) -> list[list[str]]:
    """The names of each batch of events the state's watchers see."""
    batches: list[list[str]] = []
    state.param.watch(lambda *events: batches.append(sorted(e.name for e in events)), [*FIELDS, *EXTRAS])
    return batches


def test_a_change_is_one_update_with_the_grade_rule_and_only_what_differs():
    s = SessionState()
    batches = watched(s)
    changed = s.change({"sensor": "tactical", "h": 0.01})  # h is the lab's: not set again
    want = SENSOR_GRADES["tactical"].fields()
    assert changed == {"sensor": "tactical", **want}
    assert batches == [sorted(changed)]
    assert s.change({"T1": s.T1}) == {} and len(batches) == 1  # nothing differs: no event


def test_quiet_changes_reach_no_watcher_and_the_values_hold_them():
    s = SessionState()
    batches = watched(s)
    s.change({"T1": 2.0}, quiet=True, more_outages=((70.0, 80.0),))
    assert batches == [] and s.T1 == 2.0 and s.values()["more_outages"] == ((70.0, 80.0),)
    s.change({"T1": 3.0})
    assert batches == [["T1"]]  # the watchers are told again afterwards


def test_load_keeps_what_has_no_control_and_reset_empties_it():
    s = SessionState(mode="compare")
    sc = inscore.Scenario(T1=2.0, outages=((5.0, 10.0), (20.0, 22.0)))
    assert s.load(sc, inscore.Tuning(R=(0.002, 1e-4))) == []
    values, base, tuning_base = s.snapshot()
    assert values["T1"] == 2.0 and values["outage_window"] == (5.0, 10.0) and values["mode"] == "direct"
    assert values["more_outages"] == ((20.0, 22.0),) and base == sc and tuning_base.R == (0.002, 1e-4)
    assert s.query()["R"] == "0.002,0.0001"
    s.reset()
    assert s.snapshot() == (SessionState().values(), inscore.Scenario(), inscore.Tuning())


def test_only_the_states_parameters_can_be_set():
    with pytest.raises(TypeError, match="not a parameter"):
        SessionState().change(previous_run=None)
