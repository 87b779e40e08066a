"""The simulated rig's ROS-free core around RigSimulator, shared by the simulator node and the
virtual rig: real-time catch-up (RealTimeStepper), the actuator edge's rule 3 (ActuatorEdge), what
the selector allows (SelectorWatch, rule 7) and the parameter checks (simulator_params)."""
import pytest

from hyd_msgs_util.config_files import read_defaults
from hyd_msgs_util.selector_state import UNHEARD, SelectorState
from hyd_msgs_util.valve_modes import default_mode_table
from hyd_plant_sim.lockstep_pacer import CATCH_UP_S, LockstepPacer
from hyd_plant_sim.realtime_stepper import MAX_CATCH_UP, PHASE_TICKS, RealTimeStepper
from hyd_msgs_util.selector_state import SelectorWatch
from hyd_plant_sim.rig_edge import ActuatorEdge
from hyd_plant_sim.simulator_params import (CONFIG_FILES, NODE_NAME, make_simulator,
                                            moving_params_refusal, values_problem)

VALUES = read_defaults(NODE_NAME, list(CONFIG_FILES))
P = 1_000_000  # the default period, ns
MODE1 = default_mode_table().mode(1).pattern
MODE2 = default_mode_table().mode(2).pattern
HOLDING = SelectorState(stopped=False, mode=2, returning=False)
RUNNING = SelectorState(stopped=False, mode=1, returning=False)


def sim_at(origin_ns: int = 0):
    sim = make_simulator(VALUES)
    sim.reset(origin_ns=origin_ns)
    return sim


def phased(start_ns: int = 5_000_000_000, lateness=lambda i: 0):
    """A stepper whose phase was found from PHASE_TICKS ticks at `start_ns` + i periods + lateness."""
    sim = sim_at(start_ns)
    stepper = RealTimeStepper(sim)
    out = []
    for i in range(PHASE_TICKS):
        stepper.tick(start_ns + i * P + lateness(i), out.append)
    return sim, stepper, out


def test_the_phase_comes_from_the_most_punctual_tick_a_quarter_period_early():
    late = [300_000, 650_000, 0, 120_000] * (PHASE_TICKS // 4)   # tick 2 is on time
    sim, stepper, out = phased(lateness=lambda i: late[i])
    assert not stepper.phasing and sim.step_count == 0
    assert len(out) == 1                                   # the current sample, re-stamped once
    scheduled = 5_000_000_000 + (PHASE_TICKS - 1) * P      # the schedule, not the late ticks
    assert out[0].stamp_ns == scheduled - P // 4 == sim.stamp_ns


def test_nothing_goes_out_while_the_phase_is_found():
    sim = sim_at(0)
    stepper = RealTimeStepper(sim)
    out = []
    for i in range(PHASE_TICKS - 1):
        assert stepper.tick(i * P, out.append) == 0
    assert out == [] and stepper.phasing and sim.step_count == 0


def test_each_due_period_steps_once_and_a_late_tick_catches_up():
    sim, stepper, out = phased()
    t = sim.stamp_ns + P + P // 4 + 30_000    # the next scheduled tick, a little late
    assert stepper.tick(t, out.append) == 1
    assert stepper.tick(t + 400_000, out.append) == 0   # early within the period: nothing due
    assert stepper.tick(t + P + 3 * P + 10_000, out.append) == 4   # late by 3 periods
    assert stepper.catch_ups == 3 and stepper.slipped == 0
    stamps = [s.stamp_ns for s in out[1:]]
    assert all(b - a == P for a, b in zip(stamps, stamps[1:]))   # no gaps, no repeats
    assert sim.step_count == 5


def test_a_stall_beyond_the_catch_up_limit_slips_and_the_gap_shows():
    sim, stepper, out = phased()
    before = sim.stamp_ns
    stall = 2500
    n = stepper.tick(before + stall * P + P // 2, out.append)
    assert n == MAX_CATCH_UP and sim.step_count == MAX_CATCH_UP
    assert stepper.slipped == stall - MAX_CATCH_UP and stepper.catch_ups == MAX_CATCH_UP - 1
    assert out[1].stamp_ns - before == (stall - MAX_CATCH_UP + 1) * P   # the gap, in the stamps
    assert out[-1].stamp_ns == before + stall * P                       # locked again


def test_each_sample_is_emitted_before_the_next_step():
    sim, stepper, _ = phased()
    seen = []
    stepper.tick(sim.stamp_ns + 3 * P, lambda s: seen.append((s.stamp_ns, sim.stamp_ns)))
    assert len(seen) == 3 and all(a == b for a, b in seen)


def test_rephase_after_a_reset_finds_the_phase_again():
    sim, stepper, out = phased()
    sim.reset(origin_ns=9_000_000_000)
    stepper.rephase()
    assert stepper.phasing
    for i in range(PHASE_TICKS):
        stepper.tick(9_000_000_000 + i * P, out.append)
    assert not stepper.phasing and out[-1].stamp_ns == 9_000_000_000 + (PHASE_TICKS - 1) * P - P // 4


def test_actuator_timeout_0_v_mode_2_held_pattern_and_fresh_commands_restore():
    sim = sim_at(0)
    edge = ActuatorEdge(sim, 0.05, MODE2)
    assert not edge.check(100.0)                           # no command yet: nothing judged
    assert edge.valves(MODE1) == ("", False) and sim.mode.number == 1
    assert edge.pump(4.0, 10.0) == ("", False) and sim.u == 4.0
    assert not edge.check(10.049)
    assert edge.check(10.051) and not edge.check(10.2)     # once
    assert sim.u == 0.0 and sim.pattern == MODE2 and edge.timeout_stamp_ns == sim.stamp_ns
    assert "no actuator pump command for 51 ms" in edge.age.cause
    pattern3 = default_mode_table().mode(3).pattern
    assert edge.valves(pattern3) == ("", True) and sim.pattern == MODE2   # held in mode 2
    assert edge.valves([9] * 7)[0] and sim.pattern == MODE2               # invalid: refused
    reason, fresh = edge.pump(99.0, 10.3)                  # out of range: not fresh, still held
    assert reason and not fresh and edge.age.timed_out
    assert edge.pump(-2.0, 10.3) == ("", True)
    assert sim.u == -2.0 and sim.pattern == pattern3 and edge.age.count == 1


def test_a_timeout_before_any_pattern_returns_the_one_in_effect():
    sim = sim_at(0)
    edge = ActuatorEdge(sim, 0.05, MODE2)
    before = sim.pattern
    edge.pump(1.0, 0.0)
    assert edge.check(1.0) and sim.pattern == MODE2
    edge.pump(1.0, 1.1)
    assert sim.pattern == before


def test_selector_watch_fails_closed_and_says_when_moving_is_allowed():
    watch = SelectorWatch("reset, initial.x, encoder offset")
    assert watch.state is UNHEARD and watch.refusal()
    assert watch.update(RUNNING) == ("info", "selector mode 1: moving the rig refused from now on "
                                             "(reset, initial.x, encoder offset)")
    assert watch.update(RUNNING) == ("", "")               # no change: nothing to say
    level, line = watch.update(HOLDING)
    assert level == "info" and "moving the rig allowed" in line and watch.refusal() == ""
    level, line = watch.update(SelectorState(problem="malformed"))
    assert level == "warning" and line.endswith("moving the rig refused") and watch.refusal()


def test_moving_parameters_only_while_the_selector_holds_the_rig():
    moved = {**VALUES, "initial.x": VALUES["initial.x"] + 0.01}
    assert moving_params_refusal(moved, None, RUNNING) == ""        # start-up values
    assert moving_params_refusal(VALUES, VALUES, RUNNING) == ""     # nothing that moves it
    assert moving_params_refusal(moved, VALUES, RUNNING).startswith("initial.x refused: the rig runs")
    assert moving_params_refusal(moved, VALUES, HOLDING) == ""


@pytest.mark.parametrize("change, words", [
    ({"initial.x": 9.0}, "outside the stroke"),
    ({"initial.p_b": 40e5}, "cracking pressure"),
    ({"initial.pattern": [2, 0, 0, 0, 0, 0, 0]}, "initial.pattern"),
])
def test_inconsistent_values_are_refused_with_the_reason(change, words):
    assert values_problem(VALUES) == ""
    assert words in values_problem({**VALUES, **change})


def test_a_paced_lockstep_waits_out_each_period_of_wall_time():
    pacer = LockstepPacer(1e-3, 1.0)
    assert pacer.delay_s(10.0) == 0.0                          # the first goes at once
    assert pacer.delay_s(10.0002) == pytest.approx(0.0008)     # answered in 0.2 ms: wait 0.8
    assert pacer.delay_s(10.0045) == 0.0                       # 2.5 ms late: at once, and
    assert pacer.delay_s(10.0046) == 0.0                       # no wait while the lag is
    assert pacer.delay_s(10.0047) == 0.0                       # caught up ...
    assert pacer.delay_s(10.0048) == pytest.approx(0.0002)     # ... then on the grid again
    assert pacer.given_up_s == 0.0


def test_at_half_speed_a_period_takes_two_of_wall_time():
    pacer = LockstepPacer(1e-3, 0.5)
    pacer.delay_s(0.0)
    assert pacer.delay_s(0.0) == pytest.approx(0.002)


def test_a_long_stall_is_given_up_beyond_the_catch_up_and_never_rushed():
    pacer = LockstepPacer(1e-3, 1.0)
    pacer.delay_s(0.0)
    assert pacer.delay_s(1.0) == 0.0                           # stalled 1 s
    assert pacer.given_up_s == pytest.approx(1.0 - 1e-3 - CATCH_UP_S)
    # of the lag, CATCH_UP_S is made up by answering at once; then one period each again
    sent = 0
    while pacer.delay_s(1.0) == 0.0:
        sent += 1
    assert sent == round(CATCH_UP_S / 1e-3)


def test_unpaced_never_waits_and_a_restart_sends_at_once():
    free = LockstepPacer(1e-3, 0.0)
    assert not free.paced and free.delay_s(0.0) == 0.0 and free.delay_s(0.0) == 0.0
    pacer = LockstepPacer(1e-3, 1.0)
    pacer.delay_s(0.0)
    pacer.restart()
    assert pacer.delay_s(0.0) == 0.0


@pytest.mark.parametrize("period,speed", [(0.0, 1.0), (1e-3, -1.0), (1e-3, float("nan")),
                                          (float("inf"), 1.0)])
def test_a_pacer_refuses_what_cannot_pace(period, speed):
    with pytest.raises(ValueError):
        LockstepPacer(period, speed)
