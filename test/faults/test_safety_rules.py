"""Issue 12's selector rules over real DDS with a real selector process: a fresh start is idle,
an old all-stop request latches a restarted selector (harmless, by design), nothing from before
a reset reaches the pump, and the manual command has a dead-man. Figures are printed (pytest -s).

The test's probe plays the rig (samples every 1 ms) and the controller; it runs at the normal
priority, so the selector gets the rule's widest watchdog and sample timeout (0.2 s) for the
probe's stalls -- the configured limits are tested with the real graph in test_fault_processes.
"""
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import JointState
from std_msgs.msg import String, UInt8MultiArray
from std_srvs.srv import SetBool, Trigger

from hyd_msgs_util import contract, diagnostics, messages
from hyd_msgs_util.config_files import config_path, read_parameter_file
from hyd_msgs_util.launcher import param_args
from hyd_msgs_util.sample import MeasuredSample
from hyd_msgs_util.valve_modes import default_mode_table
from support.rig_testing import every_message

MODE2 = list(default_mode_table().mode(2).pattern)
TOLERANT = {"safety.watchdog_s": 0.2, "safety.sample_timeout_s": 0.2}
MANUAL_TIMEOUT_S = read_parameter_file(config_path("selector.yaml"), "selector")["safety.manual_timeout_s"]


class Rig:
    """The probe as the rig (a sample every 1 ms) and, while `controller_u` is set, as the
    controller answering every sample with it."""

    def __init__(self, probe):
        self.probe = probe
        self.controller_u = None
        self.state = probe.collect(contract.SAFETY_STATE, DiagnosticStatus)
        self.pump = probe.collect(contract.PUMP_VOLTAGE, JointState,
                                  every_message(contract.PUMP_VOLTAGE))
        self.valves = probe.collect(contract.VALVES, UInt8MultiArray)
        self.pub_sample = probe.publisher(contract.SAMPLE, JointState)
        self.pub_ctrl = probe.publisher(contract.CONTROL_COMMAND, JointState)
        self.pub_manual = probe.publisher(contract.MANUAL_COMMAND, JointState)
        self.clock = probe.node.get_clock()
        self.stamp = 0
        self.timer = probe.node.create_timer(0.001, self._feed)
        probe.spin_until(lambda: self.state, 20.0, "the selector's safety state")
        # the idle selector answers each sample with 0 V: once it does, it hears this rig
        probe.spin_until(lambda: any(messages.ns_from_time(m.header.stamp) > 0 for m in self.pump[-5:]),
                         20.0, "the selector hearing the rig")

    def _feed(self):
        self.stamp = (self.clock.now().nanoseconds // 1_000_000) * 1_000_000
        self.pub_sample.publish(messages.sample_to_msg(
            MeasuredSample(self.stamp, 0.25, 52e5, 2e5, 50e5, 0.0, False, False, 0.25)))
        if self.controller_u is not None:
            self.pub_ctrl.publish(messages.pump_voltage_msg(self.controller_u, self.stamp))

    def values(self):
        return diagnostics.values_of(self.state[-1])

    def call(self, name, srv=Trigger, data=None):
        req = srv.Request()
        if data is not None:
            req.data = data
        return self.probe.call(srv, name, req)

    def close(self):
        self.probe.node.destroy_timer(self.timer)


def start_selector(processes, **params):
    sel = processes.start("hyd_io_bridge", "selector", param_args({**TOLERANT, **params}))
    assert sel.wait_for_output("selector up", 20.0), sel.output()
    return sel


def selector_report(diag):
    for arr in reversed(diag):
        for st in arr.status:
            if st.name.startswith("selector:"):
                return diagnostics.values_of(st)
    return {}


def test_a_fresh_selector_is_idle_and_an_old_stop_request_latches_its_restart(processes, probe):
    """Rule 4: up with the configured limits and samples coming, no controller: mode 2 at 0 V,
    no trip in 1 s. Rule 9: an all-stop request kept on the transient-local topic latches a
    selector that starts later, with that request's cause; a deliberate reset clears it."""
    sel = processes.start("hyd_io_bridge", "selector")      # the configured 50/100 ms
    assert sel.wait_for_output("selector up", 20.0), sel.output()
    rig = Rig(probe)
    diag = probe.collect(contract.DIAGNOSTICS, DiagnosticArray)
    try:
        probe.spin_for(1.0)
        v = rig.values()
        assert (v["stopped"], v["mode"], v["cause_code"]) == ("False", "2", "NONE"), v
        probe.spin_until(lambda: selector_report(diag).get("commands", "0") != "0", 5.0,
                         "a selector report")
        assert selector_report(diag)["stops"] == "0"
        answered = [m for m in rig.pump if messages.ns_from_time(m.header.stamp) > 0]
        assert len(answered) > 300 and all(m.position[0] == 0.0 for m in rig.pump)
        assert list(rig.valves[-1].data) == MODE2
        print(f"\n  fresh selector, 1 s: mode 2, not latched, {len(answered)} samples answered with 0 V")
        # an operator's stop request, kept by its publisher (transient local), then a new selector
        request = probe.publisher(contract.ALL_STOP_REQUEST, String)
        request.publish(String(data="panel e-stop"))
        probe.spin_until(lambda: rig.values()["stopped"] == "True", 5.0, "the request's all-stop")
        sel.stop()
        sel2 = start_selector(processes)
        n = len(rig.state)
        probe.spin_until(lambda: len(rig.state) > n and rig.values()["stopped"] == "True"
                         and "panel e-stop" in rig.values()["cause"], 20.0,
                         "the restarted selector latched by the kept request")
        assert rig.values()["cause_code"] == "REQUEST" and rig.values()["mode"] == "2"
        reply = rig.call(contract.SELECTOR_RESET_SERVICE)
        assert reply.success, reply.message
        probe.spin_for(0.5)   # the kept request is delivered once per subscription: no re-latch
        assert rig.values()["stopped"] == "False", rig.values()
        assert sel2.running()
    finally:
        rig.close()


def test_after_a_reset_nothing_from_before_it_reaches_the_pump(processes, probe):
    """Rule 5: the controller drove 6 V, the rig was stopped, the controller died. After the
    reset, the mode request sends 0 V (not the held 6 V), a late command for a sample from before
    the reset does not get through, and the watchdog trips for the dead controller."""
    start_selector(processes)
    rig = Rig(probe)
    try:
        probe.spin_for(0.3)
        rig.controller_u = 6.0
        assert rig.call(contract.SELECTOR_MODE_SERVICE.format(n=1)).success
        probe.spin_until(lambda: rig.pump and rig.pump[-1].position[0] == 6.0, 5.0, "6 V on the pump")
        assert rig.call(contract.SELECTOR_ALL_STOP_SERVICE).success
        old_stamp = rig.stamp
        rig.controller_u = None                               # the controller dies
        probe.spin_for(0.2)
        assert rig.call(contract.SELECTOR_RESET_SERVICE).success
        n = len(rig.pump)
        assert rig.call(contract.SELECTOR_MODE_SERVICE.format(n=1)).success
        rig.pub_ctrl.publish(messages.pump_voltage_msg(6.0, old_stamp))   # late, from before
        probe.spin_until(lambda: rig.values()["stopped"] == "True", 5.0, "the watchdog trip")
        assert rig.values()["cause_code"] == "WATCHDOG", rig.values()
        after = rig.pump[n:]
        assert after and all(m.position[0] == 0.0 for m in after), \
            [m.position[0] for m in after if m.position[0] != 0.0][:5]
        print(f"\n  after the reset: {len(after)} pump commands, all 0 V; then "
              f"'{rig.values()['cause']}'")
    finally:
        rig.close()


def test_a_manual_command_not_repeated_falls_to_zero(processes, probe):
    """Rule 6: manual override in mode 1 at 3 V, the command repeated every 0.1 s: it holds.
    The panel dies: within the dead-man time the pump gets 0 V and the valves mode 2, reported,
    not latched."""
    start_selector(processes)
    rig = Rig(probe)
    diag = probe.collect(contract.DIAGNOSTICS, DiagnosticArray)
    beat = None
    try:
        probe.spin_for(0.3)
        assert rig.call(contract.SELECTOR_MANUAL_SERVICE, SetBool, True).success
        assert rig.call(contract.SELECTOR_MODE_SERVICE.format(n=1)).success
        sent = []

        def heartbeat():
            rig.pub_manual.publish(messages.pump_voltage_msg(3.0, 0))
            sent.append(time.monotonic())
        heartbeat()
        beat = probe.node.create_timer(0.1, heartbeat)
        probe.spin_for(0.6)   # six repeats
        held = [m.position[0] for m in rig.pump[-300:]]
        assert held and all(u == 3.0 for u in held) and rig.values()["mode"] == "1"
        probe.node.destroy_timer(beat)
        beat = None
        last = sent[-1]
        zero_at = []
        n = len(rig.pump)

        def zero_seen():
            if not zero_at and any(m.position[0] == 0.0 for m in rig.pump[n:]):
                zero_at.append(time.monotonic())
            return bool(zero_at) and rig.values()["mode"] == "2"
        probe.spin_until(zero_seen, 5.0, "0 V and mode 2 after the panel died")
        delay = zero_at[0] - last
        # (the pattern goes out before the state, on another topic: DDS keeps no order across them)
        probe.spin_until(lambda: list(rig.valves[-1].data) == MODE2, 2.0, "mode 2 on the valves")
        assert rig.values()["stopped"] == "False" and float(rig.values()["manual_u_v"]) == 0.0
        probe.spin_until(lambda: selector_report(diag).get("manual_timeouts") == "1", 5.0,
                         "the dead-man in the selector's report")
        print(f"\n  manual dead-man: last 3 V command -> 0 V on the pump after {delay * 1e3:.0f} ms "
              f"(dead-man {MANUAL_TIMEOUT_S * 1e3:.0f} ms)")
        # seen by this process: a 0 V that came later than the dead-man time plus 0.1 s would be
        # the selector missing its own deadline (it judges it at every sample and every 10 ms)
        assert MANUAL_TIMEOUT_S - 0.02 <= delay <= MANUAL_TIMEOUT_S + 0.1, delay
    finally:
        if beat is not None:
            probe.node.destroy_timer(beat)
        rig.close()
