"""The I/O bridge against the virtual rig on a Modbus port of its own, with no other graph
running (issue 4): the simulator's contract, the encoder offset service, a mode reaching the rig's
valves, and a dropped connection that ends in all-stop and recovers without restarting anyone."""
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger

from support.isolation import DOMAIN_ID
from support.rig_testing import every_message
from hyd_msgs_util import contract, diagnostics, messages
from hyd_msgs_util.launcher import param_args
from hyd_msgs_util.sample import SAMPLE_CHANNELS

PORT = 15300 + DOMAIN_ID


def start_rig(group, lockstep=True, **bridge):
    io = {"io.modbus.port": PORT, "lockstep": lockstep}
    rig = group.start("hyd_io_bridge", "virtual_rig", param_args(io))
    assert rig.wait_for_output("virtual rig serving", 20.0), rig.output()
    br = group.start("hyd_io_bridge", "io_bridge", param_args({**io, **bridge}))
    assert br.wait_for_output("I/O bridge up", 20.0), br.output()
    return rig, br


def latest(diag, prefix):
    for arr in reversed(diag):
        for st in arr.status:
            if st.name.startswith(prefix):
                return diagnostics.values_of(st)
    return {}


def test_contract_encoder_zero_valves_and_a_dropped_connection(processes, probe, tmp_path):
    cal = tmp_path / "calibration.yaml"
    rig, br = start_rig(processes, lockstep=True, calibration_file=str(cal))
    sel = processes.start("hyd_io_bridge", "selector", param_args({"use_sim_time": True}))
    assert sel.wait_for_output("selector up", 20.0)
    samples = probe.collect(contract.SAMPLE, JointState)
    state = probe.collect(contract.SAFETY_STATE, DiagnosticStatus)
    diag = probe.collect(contract.DIAGNOSTICS, DiagnosticArray)
    # the state comes from the selector, another participant than the samples' bridge: wait for
    # both (the state is latched, but its discovery may come after 200 samples)
    probe.spin_until(lambda: len(samples) > 200 and state, 20.0, "samples and the selector's state")
    # the same contract as the simulator: every channel, in SI, the encoder offset applied
    s = messages.sample_from_msg(samples[-1])
    assert list(samples[-1].name) == list(SAMPLE_CHANNELS)
    assert s.x == pytest.approx(0.25, abs=10.5e-6) and s.x_raw == pytest.approx(0.25 + 0.1234, abs=1e-9)
    assert s.p_l == pytest.approx(50e5, abs=0.3e5) and 51e5 < s.p_a < 53.5e5
    # a mode chosen on the selector reaches the rig's valves through the DO word
    idle = diagnostics.values_of(state[-1])   # a fresh selector: idle, not latched
    assert (idle["stopped"], idle["mode"], idle["cause_code"]) == ("False", "2", "NONE"), idle
    assert probe.call(SetBool, contract.SELECTOR_MANUAL_SERVICE, SetBool.Request(data=True)).success
    assert probe.call(Trigger, contract.SELECTOR_MODE_SERVICE.format(n=3), Trigger.Request()).success
    probe.spin_until(lambda: latest(diag, "plant_sim").get("mode") == "3", 5.0, "mode 3 on the rig")
    assert probe.call(Trigger, contract.SELECTOR_MODE_SERVICE.format(n=2), Trigger.Request()).success
    # mode 2 holds: let the piston come to rest -- for 1 s of the rig's time, not of the wall's
    # (lockstep: 0.5 s of wall time was 0.2 s of the rig's on a slow CI run, and the piston still
    # crept three counts after the zeroing)
    rested_from = messages.sample_from_msg(samples[-1]).stamp_ns
    probe.spin_until(lambda: messages.sample_from_msg(samples[-1]).stamp_ns - rested_from >= 1e9,
                     20.0, "1 s of rig time in mode 2")
    # zeroing moves x: the bridge allows it only once it has heard mode 2 (issue 12 rule 7)
    probe.spin_until(lambda: br.output().rfind("moving the rig allowed")
                     > br.output().rfind("moving the rig refused"), 5.0, "the bridge hearing mode 2")
    # zero the encoder here: x becomes 0, the offset is stored
    reply = probe.call(Trigger, "/hyd/io/zero_encoder", Trigger.Request())
    assert reply.success, reply.message
    n = len(samples)
    probe.spin_until(lambda: len(samples) > n + 50, 5.0, "samples after zeroing")
    assert abs(messages.sample_from_msg(samples[-1]).x) <= 20e-6 + 1e-9  # within one count
    # stored as a parameter file of the bridge: its --params-file next time
    stored = yaml.safe_load(cal.read_text())["io_bridge"]["ros__parameters"]["sensors"]
    assert abs(stored["encoder_offset"] - messages.sample_from_msg(samples[-1]).x_raw) <= 20e-6 + 1e-9
    # drop the connection: all-stop, and no sample is published while it is down
    rig.stop()
    probe.spin_until(lambda: diagnostics.values_of(state[-1])["stopped"] == "True", 5.0, "an all-stop")
    assert "Modbus connection lost" in diagnostics.values_of(state[-1])["cause"]
    probe.spin_for(0.3)
    n = len(samples)
    probe.spin_for(1.0)
    assert len(samples) == n, "a sample was published while the rig was gone"
    # the rig comes back: the bridge reconnects by itself, the all-stop stays until reset
    processes.start("hyd_io_bridge", "virtual_rig", param_args({"io.modbus.port": PORT,
                                                                 "lockstep": True}))
    probe.spin_until(lambda: len(samples) > n + 200, 20.0, "samples after the reconnect")
    assert diagnostics.values_of(state[-1])["stopped"] == "True"
    assert probe.call(Trigger, contract.SELECTOR_RESET_SERVICE, Trigger.Request()).success
    probe.spin_until(lambda: diagnostics.values_of(state[-1])["stopped"] == "False", 5.0, "the reset")


def test_real_time_bridge_never_publishes_a_frozen_rig_as_fresh(processes, probe):
    """Real time: the bridge polls at 1 kHz; when the rig stops answering (its process frozen),
    no sample goes out and an all-stop is requested; when it answers again, samples resume."""
    import os
    import signal
    from std_msgs.msg import String
    rig, _ = start_rig(processes, lockstep=False)
    samples = probe.collect(contract.SAMPLE, JointState)
    stops = probe.collect(contract.ALL_STOP_REQUEST, String, every_message(contract.ALL_STOP_REQUEST))
    probe.spin_until(lambda: len(samples) > 300, 20.0, "samples in real time")
    stamps = [messages.ns_from_time(m.header.stamp) for m in samples[-200:]]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))      # every sample newer than the last
    os.kill(rig.proc.pid, signal.SIGSTOP)
    try:
        probe.spin_until(lambda: stops, 5.0, "an all-stop request from the bridge")
        assert "connection lost" in stops[-1].data or "stale" in stops[-1].data
        probe.spin_for(0.3)
        n = len(samples)
        probe.spin_for(1.0)
        assert len(samples) == n, "samples were published while the rig was frozen"
    finally:
        os.kill(rig.proc.pid, signal.SIGCONT)
    probe.spin_until(lambda: len(samples) > n + 200, 20.0, "samples after the rig answered again")


def test_a_virtual_rig_whose_server_cannot_run_ends_with_the_reason(processes):
    """Port taken: the second rig must not stay up looking alive without its I/O."""
    first = processes.start("hyd_io_bridge", "virtual_rig", param_args({"io.modbus.port": PORT + 50}))
    assert first.wait_for_output("virtual rig serving", 20.0), first.output()
    second = processes.start("hyd_io_bridge", "virtual_rig",
                             param_args({"io.modbus.port": PORT + 50}), name="virtual_rig_2")
    code = second.wait(20.0)
    assert code == 2, second.output()
    assert f"Modbus server cannot listen on 127.0.0.1:{PORT + 50}" in second.output(), second.output()
    assert first.running()
