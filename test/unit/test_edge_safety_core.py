"""The actuator edge's safety cores without ROS (issue 12): the pump command's age limit (rule 3)
and the selector state that decides whether the rig may be moved (rule 7)."""
import pytest
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from hyd_msgs_util.command_age import CommandAgeLimit
from hyd_msgs_util.selector_state import (NO_STATE, UNHEARD, SelectorState, rig_may_be_moved,
                                          state_from_status, state_from_values)


def test_no_command_since_power_up_is_never_a_timeout():
    age = CommandAgeLimit(0.2)
    assert not age.check(0.0) and not age.check(1e6)   # 0 V at power-up already: nothing to do
    assert age.count == 0 and not age.timed_out and age.cause == ""


def test_a_command_older_than_the_limit_times_out_once_and_a_fresh_one_clears_it():
    age = CommandAgeLimit(0.2)
    assert not age.fresh(10.0)
    assert not age.check(10.2)              # exactly at the limit: still fresh
    assert age.check(10.2005)               # beyond: the timeout begins, once
    assert age.timed_out and age.count == 1
    assert "200 ms" in age.cause and "0 V" in age.cause and "mode 2" in age.cause
    assert not age.check(10.3) and not age.check(50.0)   # logged once, not every period
    assert age.fresh(50.1) and not age.timed_out         # the selector commands again: cleared
    assert not age.check(50.25)
    assert age.check(50.31) and age.count == 2


@pytest.mark.parametrize("limit", [0.0, -0.1, float("nan")])
def test_a_limit_that_is_not_positive_is_refused(limit):
    with pytest.raises(ValueError, match="limit"):
        CommandAgeLimit(limit)


def values(stopped="False", mode="1", returning="False", **more):
    return {"stopped": stopped, "mode": mode, "returning": returning, "cause": "", **more}


@pytest.mark.parametrize("state, allowed", [
    (values(mode="1"), False),
    (values(mode="3"), False),
    (values(mode="2", returning="True"), False),   # (a return ends in mode 2, not returning)
    (values(mode="2"), True),
    (values(stopped="True", mode="1"), True),      # latched: 0 V and mode 2 whatever `mode` says
    (values(mode="2", cause_code="none"), True),   # keys this module does not know are ignored
])
def test_the_rig_may_be_moved_only_in_mode_2_not_returning_or_latched(state, allowed):
    reason = rig_may_be_moved(state_from_values(state))
    assert (reason == "") is allowed, reason
    if not allowed:
        assert f"mode {state['mode']}" in reason and "mode 2" in reason and "latched" in reason


@pytest.mark.parametrize("bad, words", [
    ({}, "stopped"),
    (values(stopped="true"), "stopped"),
    (values(mode="two"), "mode"),
    (values(mode="7"), "mode"),
    (values(mode=""), "mode"),
    ({"stopped": "False", "mode": "2"}, "returning"),
])
def test_no_or_a_malformed_state_refuses(bad, words):
    state = state_from_values(bad)
    assert state.problem and words in state.problem
    reason = rig_may_be_moved(state)
    assert reason.startswith(NO_STATE) and words in reason
    assert rig_may_be_moved(UNHEARD).startswith(f"{NO_STATE}: nothing on /hyd/safety/state")


def test_read_from_the_selectors_diagnostic_status():
    msg = DiagnosticStatus(name="selector: safety state", values=[
        KeyValue(key=k, value=v) for k, v in values(mode="2", pattern="0000001").items()])
    assert state_from_status(msg) == SelectorState(stopped=False, mode=2, returning=False)
    assert rig_may_be_moved(state_from_status(msg)) == ""
    assert state_from_status(object()).problem   # not a status at all: refused, no exception
