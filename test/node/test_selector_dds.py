"""The selector over real DDS with real processes (issue 4 acceptance, issue 12): each mode's
pattern reaches the simulated rig, manual precedence, all-stop within one control period and
latched (also for a subscriber that starts later), reset rules, and each automatic trip with its
cause code. Every selector here starts idle (mode 2, not latched): the tests assert that instead
of resetting whatever they find."""
import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import JointState
from std_msgs.msg import String, UInt8, UInt8MultiArray
from std_srvs.srv import SetBool, Trigger

from hyd_msgs_util import contract, diagnostics, messages
from hyd_msgs_util.launcher import param_args
from hyd_msgs_util.sample import MeasuredSample
from hyd_msgs_util.valve_modes import default_mode_table
from support.rig_testing import every_message

TABLE = default_mode_table()


class Panel:
    """The operator's side of the selector, on the test's probe node."""

    def __init__(self, probe):
        self.probe = probe
        self.state = probe.collect(contract.SAFETY_STATE, DiagnosticStatus)
        self.valves = probe.collect(contract.VALVES, UInt8MultiArray)
        self.pump = probe.collect(contract.PUMP_VOLTAGE, JointState,
                                  every_message(contract.PUMP_VOLTAGE))
        self.pub_ctrl = probe.publisher(contract.CONTROL_COMMAND, JointState)
        self.pub_manual = probe.publisher(contract.MANUAL_COMMAND, JointState)
        self.pub_sample = probe.publisher(contract.SAMPLE, JointState)
        probe.spin_until(lambda: self.state, 20.0, "the selector's latched state")

    def call(self, name, srv=Trigger, data=None):
        req = srv.Request()
        if data is not None:
            req.data = data
        return self.probe.call(srv, name, req)

    def values(self):
        return diagnostics.values_of(self.state[-1])

    def assert_idle(self):
        """A fresh selector: mode 2, not latched (issue 12 rule 4)."""
        v = self.values()
        assert (v["stopped"], v["mode"], v["cause_code"]) == ("False", "2", "NONE"), v

    def wait_for_rig(self):
        """Until the idle selector answers samples (0 V stamped with a sample's stamp): it hears
        the rig, so a mode request is not refused for want of samples."""
        self.probe.spin_until(lambda: any(messages.ns_from_time(m.header.stamp) > 0
                                          for m in self.pump[-5:]), 20.0, "the selector hearing the rig")

    def manual_heartbeat(self, u):
        """Send the manual command `u` [V] every 0.1 s from now on (the selector's dead-man);
        returns the timer (destroy it to let go)."""
        self.pub_manual.publish(messages.pump_voltage_msg(u, 0))
        return self.probe.node.create_timer(
            0.1, lambda: self.pub_manual.publish(messages.pump_voltage_msg(u, 0)))

    def stopped(self):
        return self.values()["stopped"] == "True"

    def mode(self, n):
        return self.call(contract.SELECTOR_MODE_SERVICE.format(n=n))

    def reset(self):
        return self.call(contract.SELECTOR_RESET_SERVICE)


# The test's probe plays rig and controller at the normal priority, and this VM pauses a process
# for 45-190 ms now and then (measured, issue 2): the configured 50/100 ms would trip on the
# probe, not on the case under test. The rule's widest (rig_limits.WATCHDOG_MAX_S), given at
# start as for a slower rig; the configured limits are tested with the real graph's processes
# at their real-time priorities (test_fault_processes.py).
STALL_TOLERANT = {"safety.watchdog_s": 0.2, "safety.sample_timeout_s": 0.2}


def start_selector(processes, **params):
    sel = processes.start("hyd_io_bridge", "selector", param_args(params))
    assert sel.wait_for_output("selector up", 20.0), sel.output()
    return sel


def sample_msg(stamp_ns, x=0.25, p_a=52e5, right=False):
    return messages.sample_to_msg(MeasuredSample(stamp_ns, x, p_a, 2e5, 50e5, 0.0, False, right, x))


def test_modes_reach_the_rig_and_manual_takes_precedence(processes, probe):
    sim = processes.start("hyd_plant_sim", "simulator")
    assert sim.wait_for_output("simulated rig up", 20.0)
    sel = start_selector(processes, **STALL_TOLERANT)
    panel = Panel(probe)
    diag = probe.collect(contract.DIAGNOSTICS, DiagnosticArray)
    panel.assert_idle()
    panel.wait_for_rig()
    assert panel.call(contract.SELECTOR_MANUAL_SERVICE, SetBool, True).success  # no controller here
    for n in (1, 2, 3, 4, 5):
        want = list(TABLE.mode(n).pattern)
        # one request per mode, no retry: the selector runs with 1 s limits (STALL_TOLERANT) and,
        # as the simulator, at SCHED_FIFO on its core -- a trip here is a failure to look into
        n_valves = len(panel.valves)
        assert panel.mode(n).success
        probe.spin_until(lambda: any(list(v.data) == want for v in panel.valves[n_valves:])
                         and not panel.stopped(), 15.0, f"mode {n}'s pattern on the actuator topic")

        def sim_mode():
            for arr in reversed(diag):
                for st in arr.status:
                    if st.name.startswith("plant_sim"):
                        return diagnostics.values_of(st)["mode"]
        # (its diagnostics come once a second; late in a long test run this process has been
        # seen to take seconds to get them)
        probe.spin_until(lambda: sim_mode() == str(n), 15.0, f"the simulator in mode {n}")
    # an unknown mode on the request topic: refused (the selector says so), the valves stay
    probe.node.create_publisher(UInt8, contract.MODE_REQUEST.name, contract.MODE_REQUEST.qos).publish(UInt8(data=9))
    assert sel.wait_for_output("mode request refused: unknown mode 9", 10.0), sel.output()[-500:]
    assert list(panel.valves[-1].data) == list(TABLE.mode(5).pattern)
    # manual precedence: the manual 3 V drives the pump, the controller's 1 V is ignored
    assert panel.mode(1).success
    beat = panel.manual_heartbeat(3.0)
    for _ in range(100):
        panel.pub_ctrl.publish(messages.pump_voltage_msg(1.0, 0))
        probe.spin_for(0.002)
    probe.spin_until(lambda: panel.pump and panel.pump[-1].position[0] == 3.0, 5.0, "3 V on the pump")
    assert all(m.position[0] != 1.0 for m in panel.pump[-50:])
    back = panel.call(contract.SELECTOR_MANUAL_SERVICE, SetBool, False)
    assert not back.success and "not bumpless" in back.message
    probe.node.destroy_timer(beat)


def test_all_stop_within_one_period_latched_and_reset_rules(processes, probe):
    sim = processes.start("hyd_plant_sim", "simulator", param_args({"lockstep": True}))
    assert sim.wait_for_output("simulated rig up", 20.0)
    start_selector(processes, **{"use_sim_time": True})
    panel = Panel(probe)
    samples = probe.collect(contract.SAMPLE, JointState,
                            callback=lambda m: panel.pub_ctrl.publish(  # the probe is the controller
                                messages.pump_voltage_msg(6.0, messages.ns_from_time(m.header.stamp))))
    probe.spin_until(lambda: len(samples) > 50, 20.0, "the lockstep loop")
    panel.assert_idle()
    panel.wait_for_rig()
    assert panel.mode(1).success
    probe.spin_until(lambda: len(samples) > 600 and panel.pump[-1].position[0] == 6.0, 20.0,
                     "the rig moving at 6 V")
    n_pump, n_valves = len(panel.pump), len(panel.valves)
    t0 = time.monotonic()
    assert panel.call(contract.SELECTOR_ALL_STOP_SERVICE).success
    probe.spin_until(lambda: len(panel.pump) > n_pump and len(panel.valves) > n_valves, 5.0,
                     "0 V and mode 2")
    latency_ms = (time.monotonic() - t0) * 1e3
    probe.spin_for(0.3)
    after = panel.pump[n_pump:]
    first_zero = next(i for i, m in enumerate(after) if m.position[0] == 0.0)
    stop_stamp = messages.ns_from_time(after[first_zero].header.stamp)
    # commands still in flight may answer samples up to the stop's; every later one is 0 V:
    # the stop takes effect within the control period in which it arrived
    assert all(m.position[0] == 0.0 for m in after if messages.ns_from_time(m.header.stamp) > stop_stamp)
    assert all(m.position[0] == 0.0 for m in after[first_zero:])
    assert list(panel.valves[-1].data) == list(TABLE.mode(2).pattern)
    assert panel.stopped() and panel.values()["cause_code"] == "REQUEST"
    assert "all-stop service" in panel.values()["cause"]
    print(f"all-stop: service call -> 0 V and mode 2 seen by another process in {latency_ms:.1f} ms")
    # the latch survives a subscriber restart: a new node sees it at once
    from support.rig_testing import Probe
    late = Probe("late_subscriber")
    try:
        got = late.collect(contract.SAFETY_STATE, DiagnosticStatus)
        late.spin_until(lambda: got, 20.0, "the latched state")  # discovery first, under load
        assert diagnostics.values_of(got[-1])["stopped"] == "True"
    finally:
        late.close()
    # reset rules: refused while the manual command is nonzero, then accepted
    assert panel.call(contract.SELECTOR_MANUAL_SERVICE, SetBool, True).success
    beat = panel.manual_heartbeat(2.0)
    probe.spin_for(0.2)
    refused = panel.reset()
    assert not refused.success and "manual command" in refused.message
    probe.node.destroy_timer(beat)
    panel.pub_manual.publish(messages.pump_voltage_msg(0.0, 0))
    probe.spin_for(0.2)
    assert panel.reset().success
    # the latched state follows the reply (another message, on another topic)
    probe.spin_until(lambda: not panel.stopped(), 5.0, "the reset on the latched safety state")


TRIPS = {
    "stale controller": dict(controller=False, code="WATCHDOG"),
    "stale sample": dict(stop_samples=True, code="NO_SAMPLE"),
    "non-finite controller command": dict(u=math.nan, code="BAD_INPUT"),
    "end switch ahead": dict(right=True, u=2.0, code="END_SWITCH"),
    "pressure above 250 bar": dict(p_a=260e5, code="OVERPRESSURE"),
    "malformed sample": dict(bad_sample=True, code="BAD_INPUT"),
    "all-stop request topic": dict(request=True, code="REQUEST", words="e-stop button"),
}


def test_each_automatic_trip(processes, probe):
    """One selector, every trip in turn: healthy automatic operation (the probe as rig and
    controller), the fault, the trip with its code, 0 V and mode 2; then the operator's reset
    (which must succeed: the fault is gone) before the next case. The request case is last: its
    request stays on the transient-local topic."""
    start_selector(processes, **STALL_TOLERANT)
    panel = Panel(probe)
    clock = probe.node.get_clock()
    stop_pub = probe.publisher(contract.ALL_STOP_REQUEST, String)
    run = {"case": {}, "on": False, "requested": False}

    def feed():  # a timer on the probe plays rig and controller, also during service calls
        case, bad = run["case"], run["on"]
        stamp = (clock.now().nanoseconds // 1_000_000) * 1_000_000
        if bad and case.get("bad_sample"):
            m = sample_msg(stamp)
            m.position = [math.nan] + list(m.position)[1:]
            panel.pub_sample.publish(m)
        elif not (bad and case.get("stop_samples")):
            panel.pub_sample.publish(sample_msg(stamp, p_a=case.get("p_a", 52e5) if bad else 52e5,
                                                right=bad and case.get("right", False)))
        if not (bad and case.get("controller") is False):
            panel.pub_ctrl.publish(messages.pump_voltage_msg(case.get("u", 1.0) if bad else 1.0, stamp))
        if bad and case.get("request") and not run["requested"]:
            run["requested"] = True
            stop_pub.publish(String(data="e-stop button"))
    timer = probe.node.create_timer(0.001, feed)
    outcomes = []
    try:
        probe.spin_for(0.3)
        panel.assert_idle()
        panel.wait_for_rig()
        for name, case in TRIPS.items():
            run["case"], run["on"] = case, False
            probe.spin_for(0.1)   # the previous case's fault gone: good samples again
            if panel.stopped():   # the previous case's trip
                reply = panel.reset()
                assert reply.success, (name, reply.message)
                probe.spin_until(lambda: not panel.stopped(), 5.0, "the reset on the safety state")
            # healthy automatic operation first, once: a trip here is a failure
            assert panel.mode(1).success
            probe.spin_for(0.3)
            assert not panel.stopped(), (name, panel.values())
            run["on"] = True
            probe.spin_until(panel.stopped, 5.0, f"a trip on {name}")
            assert panel.values()["cause_code"] == case["code"], (name, panel.values())
            assert case.get("words", "") in panel.values()["cause"], (name, panel.values())
            probe.spin_for(0.1)
            assert panel.pump[-1].position[0] == 0.0, name
            assert list(panel.valves[-1].data) == list(TABLE.mode(2).pattern), name
            outcomes.append(f"{name}: [{case['code']}] {panel.values()['cause'][:70]}")
    finally:
        probe.node.destroy_timer(timer)
    print("\n  " + "\n  ".join(outcomes))
