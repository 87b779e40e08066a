"""The selector's rules without ROS (rig.md §4, issue 12): start-up state, modes, manual
precedence and dead-man, all-stop latch and reset, the fence after a reset, every automatic trip
with its cause code, return to start, the limits' bounds."""
import math

import pytest

from hyd_io_bridge.selector import SafetyLimits, Selector
from hyd_msgs_util import rig_limits
from hyd_msgs_util.sample import MeasuredSample
from hyd_msgs_util.stop_causes import StopCause
from hyd_msgs_util.valve_modes import default_mode_table

TABLE = default_mode_table()
MS = 1_000_000
MODE2 = TABLE.mode(2).pattern


def sample(k, x=0.25, p_a=52e5, left=False, right=False):
    return MeasuredSample(k * MS, x, p_a, 2e5, 50e5, 0.0, left, right, x)


def at_last_sample(sel):
    """(clock, wall time) of the selector's newest sample: a request made just after it came."""
    return sel.last.sample_time or 0, sel.last.sample_wall or 0.0


def running(mode=1, **limits):
    """A selector in automatic operation, mode `mode`, with a sample and a controller command seen."""
    sel = Selector(TABLE, SafetyLimits(**limits), 50e5)
    sel.on_sample(sample(0), 0, 0.0)
    assert sel.request_mode(mode, *at_last_sample(sel))[0] == ""
    return sel


def test_each_mode_applies_its_pattern_and_unknown_modes_are_refused():
    sel = running()
    for n in (1, 2, 3, 4, 5):
        reason, act = sel.request_mode(n, *at_last_sample(sel))
        assert reason == "" and act.pattern == TABLE.mode(n).pattern
    reason, act = sel.request_mode(7, *at_last_sample(sel))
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
    _, act = sel.on_manual(4.0, 0.0)
    assert act.u == 4.0
    assert sel.on_controller(2 * MS, 2.0, 2 * MS, 0.002) is None   # ignored
    assert sel.on_sample(sample(3), 3 * MS, 0.003).u == 4.0          # answered with manual
    assert "not bumpless" in sel.set_manual(False)
    assert sel.manual
    sel.on_manual(2.2, 0.0)
    assert sel.set_manual(False) == ""                                # within 0.5 V: bumpless
    assert sel.on_controller(4 * MS, 2.1, 4 * MS, 0.004).u == 2.1


def test_out_of_range_manual_command_is_refused():
    sel = running()
    sel.set_manual(True)
    reason, act = sel.on_manual(12.0, 0.0)
    assert "outside" in reason and act is None and sel.u_manual == 0.0


def test_all_stop_is_immediate_latched_and_answers_samples_with_zero():
    sel = running()
    act = sel.all_stop("test request")
    assert act.u == 0.0 and act.pattern == MODE2
    assert sel.stopped and sel.cause == "test request"
    sel.all_stop("second request")
    assert sel.cause == "test request"                      # the first cause stays
    assert sel.also == ("second request",)                  # the others beside it
    sel.all_stop("second request")
    sel.all_stop("test request")
    assert sel.also == ("second request",)                  # each once, the first not again
    for k in range(5):
        sel.all_stop(f"request {k}")
    assert sel.also == ("request 2", "request 3", "request 4")   # the newest ALSO_KEPT
    assert [e.kind for e in sel.take_events()].count("also") == 6
    assert sel.on_controller(1 * MS, 5.0, MS, 0.001) is None
    assert sel.on_sample(sample(2), 2 * MS, 0.002).u == 0.0
    reason, _ = sel.request_mode(1, *at_last_sample(sel))
    assert "reset first" in reason
    assert sel.request_mode(2, *at_last_sample(sel))[0] == ""


def test_reset_rules():
    sel = running()
    sel.set_manual(True)
    sel.on_manual(1.5, 0.0)
    sel.all_stop("operator")
    assert "manual command" in sel.reset(MS)
    sel.on_manual(0.0, 0.0)
    sel.on_sample(sample(1, p_a=260e5), MS, 0.001)         # the pressure is still too high
    assert "system limit" in sel.reset(MS)
    sel.on_sample(sample(2), 2 * MS, 0.002)
    assert "stale" in sel.reset(500 * MS)                   # samples stopped coming
    sel.on_sample(sample(501), 501 * MS, 0.501)
    sel.all_stop("a second source")
    assert sel.reset(501 * MS) == ""
    assert sel.also == ()                                   # a reset clears them with the cause
    assert not sel.stopped and sel.mode == 2                # valves stay in mode 2 after a reset
    texts = [e.text for e in sel.take_events()]
    assert any("reset" in t and "operator" in t for t in texts)  # the reset names what it cleared
    assert "no all-stop" in sel.reset(502 * MS)
    # the reset service's answer is idempotent: not latched is done already, a refusal stays one
    again = sel.request_reset(502 * MS)
    assert (again.done, again.changed, again.message) == (True, False, "no all-stop is latched")
    assert not sel.take_events()                            # and it did nothing
    sel.all_stop("test", StopCause.REQUEST)
    refused = sel.request_reset(900 * MS)                   # samples stopped coming again
    assert not refused.done and "stale" in refused.message and sel.stopped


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


def test_watchdog_names_missing_samples_when_the_last_one_never_reached_the_controller():
    """The plant killed between the deliveries of its last sample: the selector has it, the
    controller does not -- still the samples that stopped, not the controller."""
    sel = running(sample_timeout_s=0.1)
    for k in range(1, 20):
        sel.on_sample(sample(k), k * MS, k * 1e-3)
        sel.on_controller(k * MS, 1.0, k * MS + MS // 2, k * 1e-3 + 5e-4)
    sel.on_sample(sample(20), 20 * MS, 0.020)               # unanswered, and the last one
    act = sel.tick(70 * MS, 0.070)
    assert act is not None and act.u == 0.0
    assert sel.cause_code is StopCause.NO_SAMPLE and sel.cause.startswith("no sample for 50 ms"), sel.cause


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


def test_every_trip_carries_its_cause_code_and_timing_trips_are_told_by_it():
    """The main job repeats a run after a timing all-stop only (a stall of the machine); a
    session matches the code, not the text."""
    codes = {}
    sel = running()
    sel.tick(200 * MS, 0.2)
    codes["sample timeout"] = sel.cause_code
    sel = running()
    for k in range(1, 100):                     # samples go on, the controller stays silent
        if sel.on_sample(sample(k), k * MS, k * 0.001) or sel.tick(k * MS, k * 0.001):
            break
    codes["watchdog"] = sel.cause_code
    sel = running()
    sel.on_sample(sample(1, p_a=251e5), MS, 0.001)
    codes["pressure"] = sel.cause_code
    sel = running()
    sel.on_controller(1 * MS, math.nan, MS, 0.001)
    codes["bad command"] = sel.cause_code
    sel = running()
    sel.on_controller(1 * MS, 10.5, MS, 0.001)
    codes["command range"] = sel.cause_code
    sel = running()
    sel.on_controller(1 * MS, 2.0, MS, 0.001)
    sel.on_sample(sample(2, x=0.4998, right=True), 2 * MS, 0.002)
    codes["end switch"] = sel.cause_code
    sel = running()
    sel.all_stop("operator")
    codes["request"] = sel.cause_code
    assert codes == {"sample timeout": StopCause.NO_SAMPLE, "watchdog": StopCause.WATCHDOG,
                     "pressure": StopCause.OVERPRESSURE, "bad command": StopCause.BAD_INPUT,
                     "command range": StopCause.COMMAND_RANGE, "end switch": StopCause.END_SWITCH,
                     "request": StopCause.REQUEST}
    assert {k for k, c in codes.items() if c.timing} == {"sample timeout", "watchdog"}
    sel.on_sample(sample(3), 3 * MS, 0.003)
    assert sel.reset(3 * MS) == "" and sel.cause_code is StopCause.NONE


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


# ---------------------------------------------------------------------- issue 12
def test_fresh_selector_is_idle_in_mode2_and_does_not_trip_by_itself():
    """Start-up (rule 4): mode 2 at 0 V, not latched; samples answered by the selector, no
    controller needed -- the controller watchdog arms only in a forwarding mode."""
    sel = Selector(TABLE, SafetyLimits(), 50e5)
    assert (sel.mode, sel.stopped, sel.cause_code) == (2, False, StopCause.NONE)
    for k in range(1, 1000):                                # 1 s of samples, no controller
        act = sel.on_sample(sample(k), k * MS, k * 1e-3)
        assert act.u == 0.0 and act.pattern == MODE2 and act.stamp_ns == k * MS
        assert sel.tick(k * MS, k * 1e-3) is None
    assert sel.on_controller(1000 * MS, 4.0, 1000 * MS, 1.0) is None   # mode 2 forwards nothing
    # the samples stop: idle, nothing can move -- no trip; leaving idle needs fresh samples
    for k in range(1000, 1500):
        assert sel.tick(k * MS, k * 1e-3) is None
    reason, act = sel.request_mode(1, 1500 * MS, 1.5)
    assert reason.startswith("samples are stale") and act is None and sel.mode == 2
    assert sel.request_mode(2, 1500 * MS, 1.5)[0] == ""      # mode 2 always
    sel.on_sample(sample(1500), 1500 * MS, 1.5)
    assert sel.request_mode(1, 1500 * MS, 1.5)[0] == "" and sel.mode == 1
    assert not sel.stopped


def test_leaving_idle_arms_the_sample_timeout():
    sel = Selector(TABLE, SafetyLimits(), 50e5)
    assert sel.request_mode(3, 0, 0.0)[0] == "no sample has been received"
    assert sel.tick(0, 0.0) is None
    assert sel.set_manual(True) == ""                       # manual: no longer idle
    assert sel.tick(50 * MS, 0.05) is None                  # the timeout runs from here
    act = sel.tick(51 * MS, 0.051)
    assert act.u == 0.0 and sel.cause_code is StopCause.NO_SAMPLE and "none has been received" in sel.cause
    sel = Selector(TABLE, SafetyLimits(), 50e5)
    sel.on_sample(sample(0), 0, 0.0)
    for k in range(1, 1000):                                # idle, the samples stop: no trip
        assert sel.tick(k * MS, k * 1e-3) is None
    sel.set_manual(True)
    assert sel.tick(1049 * MS, 1.049) is None
    assert sel.tick(1051 * MS, 1.051) is not None and sel.cause.startswith("no sample for 1051 ms")


@pytest.mark.parametrize("mode", [2, 3, 5])
def test_only_modes_1_and_4_forward_and_run_the_controller_watchdog(mode):
    sel = running(mode=mode)
    for k in range(1, 300):
        assert sel.on_controller(k * MS, 3.0, k * MS, k * 1e-3) is None
        act = sel.on_sample(sample(k), k * MS, k * 1e-3)
        assert act.u == 0.0 and act.pattern == TABLE.mode(mode).pattern
    for k in range(300, 600):                              # the controller falls silent
        sel.on_sample(sample(k), k * MS, k * 1e-3)
        assert sel.tick(k * MS, k * 1e-3) is None
    assert not sel.stopped


def test_entering_a_forwarding_mode_arms_the_watchdog():
    sel = running(mode=2)
    sel.on_sample(sample(10), 10 * MS, 0.010)
    sel.request_mode(1, *at_last_sample(sel))
    for k in range(11, 100):                               # no controller at all
        sel.on_sample(sample(k), k * MS, k * 1e-3)
        if sel.tick(k * MS, k * 1e-3):
            break
    # armed at the first tick in mode 1 (11 ms): more than 50 ms without a command at 62 ms
    assert sel.cause_code is StopCause.WATCHDOG and k == 62, (k, sel.cause)


def test_after_a_reset_only_commands_for_later_samples_reach_the_pump():
    """Rule 5: the command from before the stop is not sent at the mode request, and a late
    command for a sample before it never goes through."""
    sel = running()
    assert sel.on_controller(1 * MS, 6.0, MS, 0.001).u == 6.0
    sel.all_stop("operator")
    sel.on_sample(sample(5), 5 * MS, 0.005)
    assert sel.reset(5 * MS) == ""
    reason, act = sel.request_mode(1, *at_last_sample(sel))
    assert reason == "" and act.u == 0.0                   # not the old 6 V
    assert sel.on_controller(4 * MS, 6.0, 6 * MS, 0.006) is None   # for a sample before the fence
    assert sel.on_controller(5 * MS, 6.0, 6 * MS, 0.006) is None   # the fence's own sample
    assert sel.on_sample(sample(6), 6 * MS, 0.006) is None
    assert sel.on_controller(6 * MS, 2.5, 6 * MS, 0.0065).u == 2.5  # after it: through


def test_an_answer_that_came_before_its_sample_goes_out_when_the_sample_comes():
    """Across a mode change the controller may answer a sample the selector has not seen yet
    (lockstep: it would otherwise wait for the simulator's re-send)."""
    sel = running(mode=2)
    sel.on_sample(sample(7), 7 * MS, 0.007)
    assert sel.on_controller(8 * MS, 1.5, 7 * MS, 0.0071) is None   # mode 2: held, not sent
    sel.request_mode(1, *at_last_sample(sel))
    act = sel.on_sample(sample(8), 8 * MS, 0.008)
    assert act is not None and (act.u, act.stamp_ns) == (1.5, 8 * MS)
    assert sel.on_sample(sample(9), 9 * MS, 0.009) is None         # not twice


def test_a_clock_restart_lets_the_new_clocks_commands_through():
    sel = running()
    sel.on_sample(sample(900), 900 * MS, 0.9)
    sel.request_mode(1, *at_last_sample(sel))                                     # fence at 900 ms of the old clock
    sel.on_sample(sample(0), 0, 0.95)                       # a lockstep reset: stamps restart
    assert sel.on_controller(0, 1.0, 0, 0.951).u == 1.0


def test_manual_dead_man_zeroes_a_command_not_repeated_and_stops_the_motion():
    """Rule 6: a manual command holds `manual_timeout_s` of wall time; then 0 V, and mode 2 if
    it was driving the piston; repeated, it holds."""
    sel = running(manual_timeout_s=0.3, wall_watchdog_s=3.0)
    sel.set_manual(True)
    assert sel.on_manual(3.0, 0.0)[1].u == 3.0

    def step(k, wall):  # a sample every 0.05 s of wall time (a slow lockstep graph), then the watchdogs
        assert sel.on_sample(sample(k), k * MS, wall).u in (3.0, 0.0)
        return sel.tick(k * MS, wall)
    for k in range(1, 20):                                  # repeated every 0.1 s: holds
        if k % 2 == 0:
            sel.on_manual(3.0, 0.05 * k)
        assert step(k, 0.05 * k) is None and sel.u_manual == 3.0
    sel.take_events()                                       # last repeat at 0.9 s
    assert step(20, 1.2) is None                            # 0.3 s since: still within
    act = step(21, 1.21)
    assert act is not None and act.u == 0.0 and act.pattern == MODE2
    assert sel.u_manual == 0.0 and sel.mode == 2 and sel.manual and not sel.stopped
    assert any(e.kind == "manual_stale" for e in sel.take_events())


def test_dead_man_clears_a_dead_panels_command_while_stopped_so_reset_can_go_on():
    sel = running(manual_timeout_s=0.3)
    sel.set_manual(True)
    sel.on_manual(2.0, 0.0)
    sel.all_stop("operator")
    sel.on_sample(sample(1), MS, 0.1)
    assert "manual command" in sel.reset(MS)
    sel.on_sample(sample(3), 3 * MS, 0.5)
    sel.tick(3 * MS, 0.5)
    assert sel.reset(3 * MS) == ""


def test_manual_override_ends_a_return_to_start():
    sel = running()
    sel.on_sample(sample(1, x=0.2), MS, 0.001)
    assert sel.return_to_start() == ""
    assert sel.set_manual(True) == ""
    assert not sel.returning and sel.mode == 2
    assert sel.on_sample(sample(2, x=0.19), 2 * MS, 0.002).pattern == MODE2


@pytest.mark.parametrize("name,value", [
    ("u_max", 10.5), ("watchdog_s", 0.5), ("sample_timeout_s", 1.0), ("wall_watchdog_s", 10.0),
    ("pressure_limit", 260e5), ("manual_switch_limit", 2.0), ("manual_timeout_s", 5.0),
    ("watchdog_s", math.nan)])
def test_no_limit_can_be_wider_than_the_rig(name, value):
    problem = SafetyLimits(**{name: value}).problem()
    assert problem.startswith(f"safety.{name} = ") and "what the rig allows" in problem
    assert SafetyLimits().problem() == ""
    assert SafetyLimits(pressure_limit=rig_limits.SYSTEM_PRESSURE_LIMIT_PA,
                        u_max=rig_limits.VALVE_VOLTAGE_MAX_V).problem() == ""
