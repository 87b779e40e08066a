"""The simulator node over real DDS: commands in, samples out, parameters, reset, diagnostics."""
import math
import os
import re
import shutil
import signal
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import UInt8MultiArray
from rclpy.serialization import serialize_message
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from hyd_msgs_util import contract, diagnostics, messages
from hyd_msgs_util.config_files import config_dir
from hyd_msgs_util.launcher import NodeProcess, param_args
from hyd_msgs_util.selector_state import HELD_AFTER_RESET, NO_STATE
from hyd_msgs_util.valve_modes import default_mode_table

MODE1 = default_mode_table().mode(1).pattern
PERIOD_NS = 1_000_000


def start_sim(processes, **params):
    sim = processes.start("hyd_plant_sim", "simulator", param_args(params))
    assert sim.wait_for_output("simulated rig up", 20.0), sim.output()
    return sim


class Rig:
    """The probe's side of the contract: publishes commands, collects samples."""

    def __init__(self, probe):
        self.probe = probe
        self.samples = probe.collect(contract.SAMPLE, JointState)
        self.truth = probe.collect(contract.GROUND_TRUTH, JointTrajectory)
        self.pub_u = probe.publisher(contract.PUMP_VOLTAGE, JointState)
        self.pub_valves = probe.publisher(contract.VALVES, UInt8MultiArray)
        self.pub_load = probe.publisher(contract.LOAD_PRESSURE, FluidPressure)

    def truth_at(self, stamp_ns: int):
        """The true state of the sample stamped `stamp_ns` (from its 50 Hz batch), or None."""
        for m in reversed(self.truth):
            for st, values in messages.ground_truth_from_bytes(serialize_message(m)):
                if st == stamp_ns:
                    return values
        return None

    def last(self):
        return messages.sample_from_msg(self.samples[-1])

    def answer(self, u: float, n: int, timeout: float = 20.0):
        """Lockstep: answer n consecutive new samples with voltage u; the samples seen."""
        seen = []
        self.probe.spin_until(lambda: self.samples, 10.0, "a first sample")
        stamp = self.last().stamp_ns
        for _ in range(n):
            self.pub_u.publish(messages.pump_voltage_msg(u, stamp))
            self.probe.spin_until(lambda: self.last().stamp_ns > stamp, timeout, "the next sample")
            s = self.last()
            seen.append(s)
            stamp = s.stamp_ns
        return seen


def test_lockstep_command_in_sample_out(probe, processes):
    start_sim(processes, lockstep=True)
    rig = Rig(probe)
    clock = probe.collect(contract.CLOCK, Clock)
    rig.pub_valves.publish(messages.valves_msg(MODE1))
    rig.pub_load.publish(messages.load_pressure_msg(50e5))
    rest = rig.answer(0.0, 200)  # 0.2 s at rest while the latched valves arrive
    moving = rig.answer(5.0, 500)
    stamps = [s.stamp_ns for s in rest + moving]
    # exactly one period per answered sample, no gaps, no repeats
    assert all(b - a == PERIOD_NS for a, b in zip(stamps, stamps[1:]))
    # 5 V for 0.5 s: the pump's stroke builds up, then about 6.4 mm/s
    dx = moving[-1].x - moving[0].x
    assert 2.0e-3 < dx < 3.2e-3, dx
    assert moving[-1].p_a > rest[-1].p_a + 5e5  # viscous load adds pressure in motion
    assert all(s.x_raw - s.x == pytest.approx(0.1234) for s in moving[-5:])
    # the true state carries the same stamps (in its batches, the last one within 0.1 s);
    # /clock follows the simulated time every 20 ms of it
    probe.spin_until(lambda: rig.truth_at(stamps[-1]) is not None, 5.0,
                     "ground truth of the last sample")
    probe.spin_until(lambda: clock and stamps[-1] - 20 * PERIOD_NS
                     < messages.ns_from_time(clock[-1].clock) <= stamps[-1], 5.0,
                     "/clock within 20 ms of the last sample")
    assert len(clock) < len(stamps) / 10    # the clock is not a 1 kHz topic
    truth = rig.truth_at(stamps[-1])
    assert abs(truth["x"] - moving[-1].x) <= 10.5e-6  # the encoder is within half a step
    assert truth["v"] == pytest.approx(6.36e-3, rel=0.03)


def test_paced_lockstep_runs_no_faster_than_its_speed(probe, processes):
    """lockstep_speed 0.25: 200 periods answered as fast as the probe can take no less than
    199 x 4 ms of wall time less the lag the pacer may catch up (0.746 s; unpaced they took
    0.27 s here); the stamps stay one period apart."""
    import time
    from hyd_plant_sim.lockstep_pacer import CATCH_UP_S
    start_sim(processes, lockstep=True, lockstep_speed=0.25)
    rig = Rig(probe)
    rig.answer(0.0, 5)
    t0 = time.monotonic()
    seen = rig.answer(0.0, 200)
    wall = time.monotonic() - t0
    stamps = [s.stamp_ns for s in seen]
    assert all(b - a == PERIOD_NS for a, b in zip(stamps, stamps[1:]))
    least = 199 * PERIOD_NS * 1e-9 / 0.25 - CATCH_UP_S
    assert wall >= least, f"200 paced periods in {wall:.3f} s"
    print(f"\n  200 periods at lockstep_speed 0.25: {wall:.3f} s of wall time (at least {least})")


def test_bad_commands_refused_last_valid_holds(probe, processes):
    start_sim(processes, lockstep=True)
    rig = Rig(probe)
    diag = probe.collect(contract.DIAGNOSTICS, DiagnosticArray)
    rig.pub_valves.publish(messages.valves_msg(MODE1))
    rig.answer(0.0, 100)
    rig.answer(8.0, 300)
    v_before = _velocity(rig, 50)
    for bad in (math.nan, math.inf, 12.0):
        rig.answer(bad, 100)  # refused: time advances with 8 V held
    s = rig.answer(math.nan, 50)
    v_after = (s[-1].x - s[0].x) / ((s[-1].stamp_ns - s[0].stamp_ns) * 1e-9)
    assert v_after == pytest.approx(v_before, rel=0.02)
    assert v_after == pytest.approx(8 * 0.0017 * 0.0235 / 0.0314, rel=0.03)
    rig.pub_valves.publish(UInt8MultiArray(data=bytes([1, 0, 0])))  # wrong length
    rig.pub_load.publish(messages.load_pressure_msg(-5e5))          # out of range

    def refused_counts():
        for arr in reversed(diag):
            for st in arr.status:
                if st.name.startswith("plant_sim"):
                    return diagnostics.values_of(st), diagnostics.level_of(st)
        return None
    probe.spin_until(lambda: (r := refused_counts()) is not None and int(r[0]["refused_pump"]) >= 300
                     and int(r[0]["refused_valves"]) >= 1 and int(r[0]["refused_load"]) >= 1,
                     5.0, "diagnostics reporting the refused commands")
    values, level = refused_counts()
    assert level == diagnostics.WARN
    assert values["mode"] == "1"  # the bad pattern did not replace mode 1


def _velocity(rig, n):
    s = rig.answer(8.0, n)
    return (s[-1].x - s[0].x) / ((s[-1].stamp_ns - s[0].stamp_ns) * 1e-9)


def test_parameters_accepted_refused_and_reset(probe, processes):
    sim = start_sim(processes, lockstep=True)
    rig = Rig(probe)
    # No selector here. The initial position and the reset move the rig: refused unless the
    # selector holds it (issue 12 rule 7, with a selector: test_edge_safety_dds.py) -- fail
    # closed with no state heard, or a malformed one ...
    reply = probe.call(Trigger, contract.SIM_RESET_SERVICE, Trigger.Request())
    assert not reply.success and NO_STATE in reply.message, reply.message
    refused, = probe.set_parameters("plant_sim", {"initial.x": 0.1})
    assert not refused.successful and NO_STATE in refused.reason, refused.reason
    state = probe.publisher(contract.SAFETY_STATE, DiagnosticStatus)
    state.publish(diagnostics.status("selector: safety state", diagnostics.OK, "mode 2",
                                     {"stopped": "False", "mode": "two", "returning": "False"}))
    assert sim.wait_for_output("malformed state", 10.0), sim.output()
    reply = probe.call(Trigger, contract.SIM_RESET_SERVICE, Trigger.Request())
    assert not reply.success and "malformed" in reply.message and "mode" in reply.message, reply.message
    # ... and accepted once the probe says what a selector would: mode 2
    state.publish(diagnostics.status(
        "selector: safety state", diagnostics.OK, "mode 2",
        {"stopped": False, "cause": "", "mode": 2, "manual": False, "returning": False}))
    assert sim.wait_for_output("moving the rig allowed", 10.0), sim.output()
    ok, = probe.set_parameters("plant_sim", {"initial.x": 0.1})
    assert ok.successful, ok.reason
    bad, = probe.set_parameters("plant_sim", {"initial.x": 0.7})
    assert not bad.successful and "0.7" in bad.reason
    ro, = probe.set_parameters("plant_sim", {"model.A1": 0.05})
    assert not ro.successful and "read-only" in ro.reason
    wrong_type, = probe.set_parameters("plant_sim", {"sensors.pressure_noise_std": "loud"})
    assert not wrong_type.successful
    pattern, = probe.set_parameters("plant_sim", {"initial.pattern": [1, 0, 0]})
    assert not pattern.successful and "7" in pattern.reason
    now = probe.get_parameters("plant_sim", ["initial.x", "model.A1", "sensors.pressure_noise_std"])
    assert now == {"initial.x": 0.1, "model.A1": 0.0314, "sensors.pressure_noise_std": 5000.0}
    # the accepted initial position applies at the next reset
    rig.answer(0.0, 20)
    reply = probe.call(Trigger, contract.SIM_RESET_SERVICE, Trigger.Request())
    assert reply.success, reply.message
    probe.spin_until(lambda: rig.last().stamp_ns == 0, 5.0, "the reset sample")
    assert rig.last().x == pytest.approx(0.1, abs=10.5e-6)
    # Lockstep holds after a reset while the selector holds the rig: an answer is kept, no
    # period passes (the sample is sent again) -- whenever the operator's requests come, a run
    # starts from the same period
    assert HELD_AFTER_RESET in reply.message, reply.message
    since = len(rig.samples) - 1   # the reset sample
    rig.pub_u.publish(messages.pump_voltage_msg(0.0, 0))
    probe.spin_for(0.5)
    # (re-sent every lockstep_resend_s, as an unanswered one: how often in 0.5 s is the machine's)
    assert {messages.sample_from_msg(m).stamp_ns for m in rig.samples[since:]} == {0}
    # the selector runs (mode 1): the kept answer steps the plant, and lockstep goes on
    state.publish(diagnostics.status(
        "selector: safety state", diagnostics.OK, "mode 1",
        {"stopped": False, "cause": "", "mode": 1, "manual": False, "returning": False}))
    probe.spin_until(lambda: rig.last().stamp_ns == PERIOD_NS, 5.0, "the kept answer's step")
    assert [s.stamp_ns for s in rig.answer(0.0, 3)] == [2 * PERIOD_NS, 3 * PERIOD_NS, 4 * PERIOD_NS]


def test_real_time_mode_publishes_on_its_own(probe, processes):
    start_sim(processes, lockstep=False)
    rig = Rig(probe)
    rig.pub_valves.publish(messages.valves_msg(MODE1))
    probe.spin_until(lambda: len(rig.samples) > 300, 10.0, "300 samples")
    for _ in range(400):  # commands need no stamp match in real time
        rig.pub_u.publish(messages.pump_voltage_msg(10.0, 0))
        probe.spin_for(0.005)
    s = [messages.sample_from_msg(m) for m in rig.samples[-200:]]
    assert all((b.stamp_ns - a.stamp_ns) % PERIOD_NS == 0 for a, b in zip(s, s[1:]))
    assert s[-1].x - s[0].x > 0.5e-3  # moving at full flow


def test_a_held_up_simulator_says_so_and_catches_up(probe, processes):
    """The process stopped 0.3 s (SIGSTOP, as a stalled PC would hold it): its log says how long
    it went without a step, and the stamps go on without a gap (the periods caught up)."""
    sim = start_sim(processes, lockstep=False)
    rig = Rig(probe)
    probe.spin_until(lambda: len(rig.samples) > 100, 10.0, "100 samples")
    os.kill(sim.proc.pid, signal.SIGSTOP)
    time.sleep(0.3)
    os.kill(sim.proc.pid, signal.SIGCONT)
    assert sim.wait_for_output("held up:", 5.0), sim.output()[-1500:]
    held_ms = float(re.search(r"held up: \d+ periods due at one tick \((\d+) ms", sim.output()).group(1))
    assert 250 <= held_ms <= 1000, sim.output()[-1500:]
    # (the true state's batches are reliable; the 1 kHz samples' queue drops in a burst)
    def stamps():
        return [t for m in rig.truth for t, _ in messages.ground_truth_from_bytes(serialize_message(m))]
    probe.spin_until(lambda: len(stamps()) > 700, 5.0, "the true state past the stall")
    s = stamps()
    assert all(b - a == PERIOD_NS for a, b in zip(s, s[1:])), \
        "caught up: no stamp missing"


def test_broken_parameter_exits_with_message(processes):
    sim = processes.start("hyd_plant_sim", "simulator", param_args({"initial.x": 0.9}))
    assert sim.wait(20.0) == 2
    assert "initial.x" in sim.output() and "stroke" in sim.output()


def test_malformed_config_file_exits_naming_file_and_key(tmp_path):
    bad = tmp_path / "config"
    shutil.copytree(config_dir(), bad)
    text = (bad / "rig_model.yaml").read_text().replace("Dv: 3.403e6", "Dv: lots")
    (bad / "rig_model.yaml").write_text(text)
    env = dict(os.environ, HYD_RIG_CONFIG_DIR=str(bad))
    sim = NodeProcess("hyd_plant_sim", "simulator", env=env, echo=None)
    assert sim.wait(20.0) == 2
    out = sim.output()
    assert "rig_model.yaml" in out and "model.Dv" in out
