"""The selector's rules without ROS (rig.md §4): modes, manual precedence, all-stop latch and
reset, every automatic trip, return to start."""
import math

import pytest

from hyd_io_bridge.selector import SafetyLimits, Selector
from hyd_msgs_util.sample import MeasuredSample
from hyd_msgs_util.valve_modes import default_mode_table

TABLE = default_mode_table()
MS = 1_000_000
MODE2 = TABLE.mode(2).pattern


def sample(k, x=0.25, p_a=52e5, left=False, right=False):
    return MeasuredSample(k * MS, x, p_a, 2e5, 50e5, 0.0, left, right, x)


def running(mode=1, **limits):
    """A selector in automatic operation, mode `mode`, with a sample and a controller command seen."""
    sel = Selector(TABLE, SafetyLimits(**limits), 50e5)
    sel.on_sample(sample(0), 0, 0.0)
    assert sel.request_mode(mode)[0] == ""
    sel.on_controller(0, 1.0, 0, 0.0)
    return sel


def test_each_mode_applies_its_pattern_and_unknown_modes_are_refused():
    sel = running()
    for n in (1, 2, 3, 4, 5):
        reason, act = sel.request_mode(n)
        assert reason == "" and act.pattern == TABLE.mode(n).pattern
    reason, act = sel.request_mode(7)
    assert "unknown mode" in reason and act is None
    assert sel.mode == 5


def test_controller_command_is_forwarded_at_once_with_its_stamp():
    sel = running()
    act = sel.on_controller(5 * MS, 3.5, 5 * MS, 0.005)
    assert (act.u, act.stamp_ns, act.pattern) == (3.5, 5 * MS, TABLE.mode(1).pattern)
    assert sel.on_sample(sample(6), 6 * MS, 0.006) is None  # the controller answers samples


def test_manual_override_takes_precedence_and_switching_back_is_bumpless_or_refused():
    sel = running()
    sel.on_controller(1 * MS, 2.0, MS, 0.001)
    assert sel.set_manual(True) == ""
    _, act = sel.on_manual(4.0)
    assert act.u == 4.0
    assert sel.on_controller(2 * MS, 2.0, 2 * MS, 0.002) is None   # ignored
    assert sel.on_sample(sample(3), 3 * MS, 0.003).u == 4.0          # answered with manual
    assert "not bumpless" in sel.set_manual(False)
    assert sel.manual
    sel.on_manual(2.2)
    assert sel.set_manual(False) == ""                                # within 0.5 V: bumpless
    assert sel.on_controller(4 * MS, 2.1, 4 * MS, 0.004).u == 2.1


def test_out_of_range_manual_command_is_refused():
    sel = running()
    sel.set_manual(True)
    reason, act = sel.on_manual(12.0)
    assert "outside" in reason and act is None and sel.u_manual == 0.0


def test_all_stop_is_immediate_latched_and_answers_samples_with_zero():
    sel = running()
    act = sel.all_stop("test request")
    assert act.u == 0.0 and act.pattern == MODE2
    assert sel.stopped and sel.cause == "test request"
    sel.all_stop("second request")
    assert sel.cause == "test request"                      # the first cause stays
    assert sel.on_controller(1 * MS, 5.0, MS, 0.001) is None
    assert sel.on_sample(sample(2), 2 * MS, 0.002).u == 0.0
    reason, _ = sel.request_mode(1)
    assert "reset first" in reason
    assert sel.request_mode(2)[0] == ""


def test_reset_rules():
    sel = running()
    sel.set_manual(True)
    sel.on_manual(1.5)
    sel.all_stop("operator")
    assert "manual command" in sel.reset(MS)
    sel.on_manual(0.0)
    sel.on_sample(sample(1, p_a=260e5), MS, 0.001)         # the pressure is still too high
    assert "system limit" in sel.reset(MS)
    sel.on_sample(sample(2), 2 * MS, 0.002)
    assert "stale" in sel.reset(500 * MS)                   # samples stopped coming
    sel.on_sample(sample(501), 501 * MS, 0.501)
    assert sel.reset(501 * MS) == ""
    assert not sel.stopped and sel.mode == 2                # valves stay in mode 2 after a reset
    texts = [e.text for e in sel.take_events()]
    assert any("reset" in t and "operator" in t for t in texts)  # the reset names what it cleared
    assert "no all-stop" in sel.reset(502 * MS)


def test_controller_watchdog_trips_in_automatic_operation():
    sel = running()
    sel.on_controller(1 * MS, 1.0, MS, 0.001)
    for k in range(2, 40):
        sel.on_sample(sample(k), k * MS, k * 1e-3)
        assert sel.tick(k * MS, k * 1e-3) is None
    sel.on_sample(sample(60), 60 * MS, 0.060)
    act = sel.tick(60 * MS, 0.060)                          # 59 ms without a command > 50 ms
    assert act is not None and act.u == 0.0 and "watchdog" in sel.cause


def test_watchdog_names_missing_samples_when_the_controller_answered_every_one():
    sel = running(sample_timeout_s=0.1)   # as configured: the 50 ms controller watchdog is first
    for k in range(1, 20):
        sel.on_sample(sample(k), k * MS, k * 1e-3)
        sel.on_controller(k * MS, 1.0, k * MS + MS // 2, k * 1e-3 + 5e-4)
        assert sel.tick(k * MS + MS // 2, k * 1e-3 + 5e-4) is None
    # the plant is gone: no sample, so nothing for the controller to answer
    assert sel.tick(69 * MS, 0.069) is None
    act = sel.tick(70 * MS, 0.070)
    assert act is not None and act.u == 0.0
    assert sel.cause.startswith("no sample for 51 ms") and "watchdog" in sel.cause, sel.cause


def test_wall_watchdog_trips_when_simulated_time_stands_still():
    sel = running()
    sel.on_controller(1 * MS, 1.0, MS, 0.0)
    sel.on_sample(sample(2), 2 * MS, 0.0)
    assert sel.tick(2 * MS, 0.5) is None
    assert sel.tick(2 * MS, 1.5) is not None and sel.stopped


def test_wall_watchdog_names_what_stopped_while_simulated_time_stands_still():
    """Lockstep: simulated time moves only with answers. A controller gone while its sample is
    sent again every 0.2 s is the controller's fault; the plant's side gone with its last sample
    unanswered (it never reached the controller) is the samples' -- seen when the I/O bridge
    was killed."""
    for samples_go_on, words in ((True, "controller command stale"), (False, "no sample for 2.9 s")):
        sel = running(wall_watchdog_s=3.0)
        sel.on_sample(sample(1), MS, 0.0)
        sel.on_controller(1 * MS, 1.0, MS, 0.001)
        sel.on_sample(sample(2), 2 * MS, 0.1)            # unanswered from here on
        wall, act = 0.1, None
        while act is None and wall < 5.0:
            wall += 0.01
            if samples_go_on and round(wall * 100) % 20 == 0:
                sel.on_sample(sample(2), 2 * MS, wall)   # the re-sent sample
            act = sel.tick(2 * MS, wall)
        assert act is not None and act.u == 0.0 and wall == pytest.approx(3.01, abs=0.011)
        assert sel.cause.startswith(words) and "wall-clock watchdog" in sel.cause, sel.cause


def test_sample_timeout_trips():
    sel = running()
    sel.set_manual(True)                                    # no controller watchdog in manual
    sel.on_sample(sample(1), MS, 0.001)
    assert sel.tick(50 * MS, 0.05) is None
    assert sel.tick(200 * MS, 0.2) is not None and "no sample" in sel.cause


def test_timing_trips_are_told_from_the_others_by_their_cause():
    """The main job repeats a run after a timing all-stop only (a stall of the machine)."""
    from hyd_io_bridge.selector import is_timing_cause
    causes = {}
    sel = running()
    sel.tick(200 * MS, 0.2)
    causes["sample timeout"] = sel.cause
    sel = running()
    for k in range(1, 100):                     # samples go on, the controller stays silent
        if sel.on_sample(sample(k), k * MS, k * 0.001) or sel.tick(k * MS, k * 0.001):
            break
    causes["watchdog"] = sel.cause
    sel = running()
    sel.on_sample(sample(1, p_a=251e5), MS, 0.001)
    causes["pressure"] = sel.cause
    sel = running()
    sel.on_controller(1 * MS, math.nan, MS, 0.001)
    causes["bad command"] = sel.cause
    timing = {k: is_timing_cause(c) for k, c in causes.items()}
    assert timing == {"sample timeout": True, "watchdog": True, "pressure": False,
                      "bad command": False}, causes


@pytest.mark.parametrize("u", [math.nan, math.inf, 10.5])
def test_bad_controller_commands_trip(u):
    sel = running()
    act = sel.on_controller(1 * MS, u, MS, 0.001)
    assert act.u == 0.0 and sel.stopped


def test_pressure_above_the_limit_trips():
    sel = running()
    act = sel.on_sample(sample(1, p_a=251e5), MS, 0.001)
    assert act.u == 0.0 and "p_A = 251.0 bar" in sel.cause


def test_end_switch_trips_only_in_the_direction_of_motion():
    sel = running()
    sel.on_controller(1 * MS, -2.0, MS, 0.001)             # retracting at the right end: fine
    assert sel.on_sample(sample(2, x=0.4998, right=True), 2 * MS, 0.002) is None
    assert not sel.stopped
    sel.on_controller(3 * MS, 2.0, 3 * MS, 0.003)          # extending into it: trip
    act = sel.on_sample(sample(4, x=0.4998, right=True), 4 * MS, 0.004)
    assert act.u == 0.0 and "right end switch" in sel.cause
    sel = running(mode=4)                                   # mode 4, +u retracts
    sel.on_controller(1 * MS, 3.0, MS, 0.001)
    sel.on_sample(sample(2, x=0.0002, left=True), 2 * MS, 0.002)
    assert "left end switch" in sel.cause


def test_clock_going_back_does_not_trip():
    sel = running()
    sel.on_controller(900 * MS, 1.0, 900 * MS, 0.9)
    sel.on_sample(sample(900), 900 * MS, 0.9)
    assert sel.tick(0, 0.91) is None                        # a lockstep reset: time restarts
    sel.on_controller(1 * MS, 1.0, MS, 0.92)
    assert sel.tick(2 * MS, 0.93) is None and not sel.stopped


def test_return_to_start_runs_mode3_until_the_start():
    sel = running()
    sel.start_position = 0.01
    sel.on_sample(sample(1, x=0.2), MS, 0.001)
    assert sel.return_to_start() == ""
    act = sel.on_sample(sample(2, x=0.1), 2 * MS, 0.002)
    assert act.pattern == TABLE.mode(3).pattern and act.u == 0.0
    act = sel.on_sample(sample(3, x=0.0102), 3 * MS, 0.003)
    assert act.pattern == MODE2 and not sel.returning
    sel.all_stop("x")
    assert "reset first" in sel.return_to_start()
