"""Fault suite, part 3 (issue 7): bad values on every input topic of every node, over real DDS.

NaN, +-inf, wrong-length and renamed arrays, empty messages and out-of-range values, injected on
each topic a node subscribes to. Each is refused (the node says why; the last valid value holds)
or ends in an all-stop with the reason -- and nothing non-finite or out of range ever comes out.
The probe plays the rest of the graph for the node under test.
"""
import math
import time

import pytest
from support.isolation import DOMAIN_ID, FULL_RUN
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import String, UInt8, UInt8MultiArray
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from support.rig_testing import every_message
from hyd_msgs_util.rig_limits import WATCHDOG_MAX_S
from hyd_msgs_util import contract, diagnostics, messages
from hyd_msgs_util.launcher import param_args
from hyd_msgs_util.sample import MeasuredSample
from hyd_msgs_util.valve_modes import default_mode_table

TABLE = default_mode_table()
MODE2 = list(TABLE.mode(2).pattern)
PORT = 15500 + DOMAIN_ID


def good_sample(stamp_ns, x=0.25):
    return messages.sample_to_msg(MeasuredSample(stamp_ns, x, 52.2e5, 1.98e5, 50e5, 0.0,
                                                 False, False, x + 0.1234))


def variants(msg: JointState, out_of_range: dict[str, list[float]]):
    """(label, message) pairs: the array faults every JointState input must survive, plus the
    topic's own out-of-range values (label -> positions)."""
    def copy(names=None, pos=None):
        m = JointState()
        m.header = msg.header
        m.name = list(msg.name if names is None else names)
        m.position = list(msg.position if pos is None else pos)
        return m
    p = list(msg.position)
    out = [("NaN", copy(pos=[math.nan] + p[1:])), ("+inf", copy(pos=p[:-1] + [math.inf])),
           ("-inf", copy(pos=[-math.inf] + p[1:])), ("short", copy(pos=p[:-1])),
           ("long", copy(pos=p + [0.0])), ("empty", copy(names=[], pos=[])),
           ("renamed", copy(names=["bogus"] + list(msg.name)[1:]))]
    out += [(label, copy(pos=values)) for label, values in out_of_range.items()]
    return out


NOT_CDR = b"\x00\x01\x00\x00not a serialized message"
"""Bytes that are no message at all (the loop's nodes read their 1 kHz topics raw)."""


def chunk(points, joint=contract.REFERENCE_JOINT) -> JointTrajectory:
    """A reference chunk as a message, so that a test can make it wrong: points (stamp, pos, vel,
    acc), any of them None to leave that field empty."""
    t0 = points[0][0]
    msg = JointTrajectory(joint_names=[joint])
    msg.header.stamp = messages.time_from_ns(t0)
    for stamp, x, v, a in points:
        p = JointTrajectoryPoint(positions=[] if x is None else [x],
                                 velocities=[] if v is None else [v],
                                 accelerations=[] if a is None else [a])
        p.time_from_start.sec, p.time_from_start.nanosec = divmod(stamp - t0, 1_000_000_000)
        msg.points.append(p)
    return msg


def bad_chunks(stamp):
    """(label, message or bytes): what a controller must ignore on the reference topic."""
    ms = 1_000_000
    return [("NaN position", chunk([(stamp, math.nan, 0.0, 0.0)])),
            ("inf velocity", chunk([(stamp, 0.25, math.inf, 0.0)])),
            ("no acceleration", chunk([(stamp, 0.25, 0.0, None)])),
            ("other joint", chunk([(stamp, 0.25, 0.0, 0.0)], joint="bogus")),
            ("stamps back", chunk([(stamp + ms, 0.25, 0.0, 0.0), (stamp, 0.25, 0.0, 0.0)])),
            ("not CDR", NOT_CDR)]


def finite_in_range(msgs, limit=10.0):
    bad = [list(m.position) for m in msgs
           if len(m.position) != 1 or not math.isfinite(m.position[0]) or abs(m.position[0]) > limit]
    return bad


# ----------------------------------------------------------------------------- the selector
def test_selector_stops_or_refuses_on_every_bad_input_and_never_passes_one_on(processes, probe):
    # The probe plays the rig with a 5 ms timer; a stall of this process must not pass for a
    # fault under test: the read-only sample timeout is given at start-up at the widest the rig
    # allows (rig_limits.WATCHDOG_MAX_S; this test is about bad values, test_selector_dds about
    # the timeouts)
    sel = processes.start("hyd_io_bridge", "selector", param_args(
        {"safety.sample_timeout_s": WATCHDOG_MAX_S}))
    assert sel.wait_for_output("selector up", 20.0), sel.output()
    state = probe.collect(contract.SAFETY_STATE, DiagnosticStatus)
    pump = probe.collect(contract.PUMP_VOLTAGE, JointState, every_message(contract.PUMP_VOLTAGE))
    valves = probe.collect(contract.VALVES, UInt8MultiArray)
    pub = {t.name: probe.publisher(t, ty) for t, ty in (
        (contract.SAMPLE, JointState), (contract.CONTROL_COMMAND, JointState),
        (contract.MANUAL_COMMAND, JointState), (contract.MODE_REQUEST, UInt8))}
    clock = probe.node.get_clock()
    # the probe is the rig: fresh samples every 5 ms (the selector's sample timeout is 0.1 s)
    timer = probe.node.create_timer(0.005, lambda: pub[contract.SAMPLE.name].publish(
        good_sample(clock.now().nanoseconds)))
    probe.spin_until(lambda: state, 20.0, "the selector's state")

    def stopped():
        return diagnostics.values_of(state[-1])["stopped"] == "True"

    def call(srv, name, **kw):
        req = srv.Request()
        for k, v in kw.items():
            setattr(req, k, v)
        return probe.call(srv, name, req)

    # manual operation at 0 V: no controller is needed (no controller watchdog)
    assert call(SetBool, contract.SELECTOR_MANUAL_SERVICE, data=True).success
    stamp = 1_000_000
    cases = []
    for label, m in variants(good_sample(stamp), {"p_A 300 bar": [0.25, 300e5, 2e5, 50e5, 0, 0, 0, 0.37],
                                                  "p_A below vacuum": [0.25, -5e5, 2e5, 50e5, 0, 0, 0, 0.37]}):
        cases.append((contract.SAMPLE.name, f"sample {label}", m, "stop"))
    for label, m in variants(messages.pump_voltage_msg(1.0, stamp), {"50 V": [50.0]}):
        cases.append((contract.CONTROL_COMMAND.name, f"controller {label}", m, "stop"))
    for label, m in variants(messages.pump_voltage_msg(0.0, stamp), {}):
        cases.append((contract.MANUAL_COMMAND.name, f"manual {label}", m, "stop"))
    for topic in (contract.SAMPLE, contract.CONTROL_COMMAND):   # the raw 1 kHz inputs
        cases.append((topic.name, f"{topic.name} not CDR", NOT_CDR, "stop"))
    cases.append((contract.MANUAL_COMMAND.name, "manual 50 V", messages.pump_voltage_msg(50.0, 0),
                  "refused"))
    cases.append((contract.MODE_REQUEST.name, "mode 9", UInt8(data=9), "refused"))
    outcomes = []
    try:
        for topic, label, msg, expect in cases:
            end = time.monotonic() + 10.0
            while stopped():     # reset from the previous case (refused while samples are stale)
                assert time.monotonic() < end, f"reset before {label}: {diagnostics.values_of(state[-1])}"
                call(Trigger, contract.SELECTOR_RESET_SERVICE)
                probe.spin_for(0.05)
            before = sel.output()
            pub[topic].publish(msg)
            if expect == "stop":
                probe.spin_until(stopped, 5.0, f"an all-stop on {label}")
                values = diagnostics.values_of(state[-1])
                cause = values["cause"]
                want = ("OVERPRESSURE" if label == "sample p_A 300 bar" else
                        "COMMAND_RANGE" if label == "controller 50 V" else "BAD_INPUT")
                assert values["cause_code"] == want, (label, values)
                outcomes.append(f"{label}: ALL STOP ({cause[:60]})")
            else:
                probe.spin_for(0.3)
                assert not stopped(), (label, diagnostics.values_of(state[-1]))
                new = sel.output()[len(before):]
                assert "refused" in new, (label, new)
                outcomes.append(f"{label}: refused")
    finally:
        probe.node.destroy_timer(timer)
    print("\n  " + "\n  ".join(outcomes))
    assert finite_in_range(pump) == []
    assert all(len(v.data) == 7 and set(v.data) <= {0, 1} for v in valves)
    assert sel.running()


# ----------------------------------------------------------------------------- the controller
# The PID runs on the same pump-command shell and loop (nodes/pump_command_node.py,
# control/loop.py) as the backstepping controller: over DDS the default run checks the shell once;
# the loop's bad-input rules with the PID law are in test/unit/test_control_loop.py, and
# HYD_TEST_FULL=1 runs the PID node here too.
@pytest.mark.parametrize("node, ready", [("controller", "backstepping controller up")]
                         + ([("pid_controller", "controller up")] if FULL_RUN else []))
def test_controller_ignores_bad_samples_and_references_and_sends_only_finite_commands(
        processes, probe, node, ready):
    proc = processes.start("hyd_backstepping", node)
    assert proc.wait_for_output(ready, 20.0), proc.output()
    cmds = probe.collect(contract.CONTROL_COMMAND, JointState,
                         every_message(contract.CONTROL_COMMAND))
    diag = probe.collect(contract.DIAGNOSTICS, DiagnosticArray)
    pub_s = probe.publisher(contract.SAMPLE, JointState)
    pub_r = probe.publisher(contract.REFERENCE, JointTrajectory)
    pub_st = probe.publisher(contract.REFERENCE_STATUS, String)
    clock = probe.node.get_clock()
    last = [0]

    def feed(n=1):
        for _ in range(n):
            stamp = max((clock.now().nanoseconds // 1_000_000) * 1_000_000, last[0] + 1_000_000)
            last[0] = stamp
            pub_r.publish(messages.reference_chunk_bytes([(stamp, (0.25, 0.0, 0.0, 0.0))]))
            pub_s.publish(good_sample(stamp))
            probe.spin_for(0.001)

    def answering():
        feed(20)   # until it answers: the first pairs may go out before discovery matched
        return len(cmds) > 100
    probe.spin_until(answering, 30.0, "the controller answering")
    bad = [("sample", m) for _, m in variants(good_sample(last[0] + 1_000_000),
                                              {"x 42 m": [42.0, 52.2e5, 1.98e5, 50e5, 0, 0, 0, 42.1]})]
    bad += [("sample", NOT_CDR)]
    bad += [("reference", m) for _, m in bad_chunks(last[0] + 1_000_000)]
    for kind, m in bad:
        (pub_s if kind == "sample" else pub_r).publish(m)
        probe.spin_for(0.02)  # the controller reads only the newest sample: let it take this one
        feed(5)
    for text in ("", "garbage", "a:b:c:d:e", "poly:running:not-a-number"):
        pub_st.publish(String(data=text))
        feed(5)
    n = len(cmds)

    def answering_again():
        feed(20)
        return len(cmds) > n + 100
    probe.spin_until(answering_again, 30.0, "answers to good samples after the faults")
    probe.spin_for(1.2)  # the next diagnostics report

    def report():
        for arr in reversed(diag):
            for st in arr.status:
                if st.name.startswith(proc.name if node == "pid_controller" else "backstepping"):
                    return diagnostics.values_of(st)
        return {}
    # every bad reference is counted; a bad sample may be overtaken by the next good one in the
    # controller's newest-only sample queue before it is read (then it never reaches the law)
    n_ref = sum(1 for kind, _ in bad if kind == "reference")
    assert n_ref < int(report().get("bad_inputs", 0)) <= len(bad), report()
    assert finite_in_range(cmds) == []
    assert "ignoring sample" in proc.output() and "ignoring reference chunk" in proc.output()
    assert proc.running()


# ----------------------------------------------------------------------------- reference, identification
def test_reference_and_identification_ignore_bad_samples(processes, probe):
    ref = processes.start("hyd_backstepping", "reference")
    ident = processes.start("hyd_backstepping", "identification")
    assert ref.wait_for_output("reference up", 20.0), ref.output()
    assert ident.wait_for_output("up", 20.0), ident.output()
    refs = probe.collect(contract.REFERENCE, JointTrajectory)
    cmds = probe.collect(contract.CONTROL_COMMAND, JointState,
                         every_message(contract.CONTROL_COMMAND))
    pub_s = probe.publisher(contract.SAMPLE, JointState)              # the identification's
    pub_b = probe.publisher(contract.SAMPLE_BATCH, JointTrajectory)   # the reference node's
    pub_safety = probe.publisher(contract.SAFETY_STATE, DiagnosticStatus)
    stamp, k = 1_000_000_000, [0]

    def as_batch(m: JointState):
        return messages.series_bytes(m.name, [(messages.ns_from_time(m.header.stamp), m.position)])

    def feed_until_referenced():
        # samples until references come back (the first ones may precede discovery)
        for _ in range(10):
            m = good_sample(stamp + k[0] * 1_000_000)
            pub_s.publish(m)
            pub_b.publish(as_batch(m))
            k[0] += 1
            probe.spin_for(0.001)
        return len(refs) > 20 and len(cmds) > 100   # both nodes answer good samples
    probe.spin_until(feed_until_referenced, 20.0, "references and identification answers")
    bad = variants(good_sample(stamp + (k[0] + 100) * 1_000_000),
                   {"alpha 1 m": [0.25, 52e5, 2e5, 50e5, 1.0, 0, 0, 0.37]})
    for label, m in bad:
        pub_s.publish(m)
        if len(m.name) == len(m.position):   # a batch cannot even hold the others
            pub_b.publish(as_batch(m))
        probe.spin_for(0.02)
    pub_s.publish(NOT_CDR)
    pub_b.publish(NOT_CDR)
    # a safety state without the keys, and one with nonsense values
    pub_safety.publish(DiagnosticStatus(name="selector", message="?", values=[]))
    pub_safety.publish(DiagnosticStatus(name="selector", values=[KeyValue(key="stopped", value="maybe")]))
    probe.spin_for(0.5)
    assert all(len(p.positions) == len(p.velocities) == len(p.accelerations) == 1
               and all(math.isfinite(v) for v in (*p.positions, *p.velocities, *p.accelerations))
               for r in refs for p in r.points)
    assert finite_in_range(cmds) == []
    assert "ignoring sample batch" in ref.output() and "ignoring sample" in ident.output()
    assert ref.running() and ident.running()


# ----------------------------------------------------------------------------- actuator inputs
def actuator_cases():
    pump = [(f"pump {label}", contract.PUMP_VOLTAGE, m)
            for label, m in variants(messages.pump_voltage_msg(2.0, 0), {"50 V": [50.0], "-11 V": [-11.0]})]
    pump.append(("pump not CDR", contract.PUMP_VOLTAGE, NOT_CDR))
    valves = [(f"valves {label}", contract.VALVES, UInt8MultiArray(data=bytes(d)))
              for label, d in (("value 2", [2, 0, 0, 0, 0, 0, 0]), ("6 entries", [0] * 6),
                               ("8 entries", [0] * 8), ("empty", []))]
    load = [(f"load {label}", contract.LOAD_PRESSURE, FluidPressure(fluid_pressure=p))
            for label, p in (("NaN", math.nan), ("inf", math.inf), ("-1 bar", -1e5),
                             ("10000 bar", 1e9))]
    return pump + valves + load


def plant_report(diag):
    for arr in reversed(diag):
        for st in arr.status:
            if st.name.startswith("plant_sim"):
                return diagnostics.values_of(st)
    return {}


HOLD_S = 0.1
"""After a bad command the valid pump commands pause this long (or until the bad one's refusal is
seen): the pump topic keeps only the newest message (LOOP_COMMAND_QOS, depth 1), so the next valid
one would supersede a bad pump command in the node's queue unless the node took it in the 0-20 ms
to the probe's next tick -- in CI an I/O bridge busy that long never saw 'pump not CDR' and the
test waited 5 s for its refusal."""
VALID_BETWEEN = 3
"""Valid pump commands sent between two bad ones. A bad command sent right after a valid one
supersedes that one the same way (a stalled simulator then counted 'no actuator pump command for
245 ms' across two holds); with three between, the newest valid command a node has taken is at
most HOLD_S + 40 ms old -- inside the actuator edge's 0.2 s command-age limit."""


def inject_actuator_faults(probe, diag, refused=None):
    """Valid commands first (2 V, mode 2, 50 bar), then every bad one; the plant's report after.
    `refused(n)`, if given, is true once the node under test has refused n bad commands: each bad
    command then waits for its own refusal (up to 5 s) before the next goes out. Without it they
    go at least HOLD_S apart (the latched topics keep last 1: in CI a busy receiver of two bad
    valve patterns 50 ms apart took only the newer, and the probe the newer of two all-stop
    requests). Either way no valid pump command follows a bad one within HOLD_S unless it was
    refused, and VALID_BETWEEN valid ones go out between two bad ones."""
    pubs = {t.name: probe.publisher(t, ty) for t, ty in (
        (contract.PUMP_VOLTAGE, JointState), (contract.VALVES, UInt8MultiArray),
        (contract.LOAD_PRESSURE, FluidPressure))}
    pubs[contract.VALVES.name].publish(messages.valves_msg(MODE2))
    pubs[contract.LOAD_PRESSURE.name].publish(messages.load_pressure_msg(50e5))

    def valid_2v_on_the_plant():
        # re-sent until it is there: the first ones go out before discovery has matched
        pubs[contract.PUMP_VOLTAGE.name].publish(messages.pump_voltage_msg(2.0, 0))
        probe.spin_for(0.05)
        return float(plant_report(diag).get("pump_voltage_v", "nan")) == pytest.approx(2.0, abs=0.01)
    probe.spin_until(valid_2v_on_the_plant, 15.0, "the valid 2 V command on the plant")
    # the valid command goes on every 20 ms, as a selector's would (the actuator edge has its own
    # command-age limit, 0.2 s: a command not repeated falls to 0 V), paused after each bad one
    pending = {"n": 0, "until": 0.0, "valid_sent": 0}

    def keep_alive():
        if time.monotonic() < pending["until"] and not (refused is not None and refused(pending["n"])):
            return
        pubs[contract.PUMP_VOLTAGE.name].publish(messages.pump_voltage_msg(2.0, 0))
        pending["valid_sent"] += 1
    keep = probe.node.create_timer(0.02, keep_alive)
    cases = actuator_cases()
    try:
        for n, (label, topic, m) in enumerate(cases, 1):
            pending.update(n=n, until=time.monotonic() + HOLD_S)
            sent = pending["valid_sent"]
            pubs[topic.name].publish(m)
            if refused is not None:
                probe.spin_until(lambda: refused(n), 5.0, f"the refusal of bad command {n} ({label})")
            # valid commands between two bad ones: the bad one sent right after the last of them
            # may supersede it in turn, so three (the command age stays within HOLD_S + 40 ms)
            probe.spin_until(lambda: pending["valid_sent"] >= sent + VALID_BETWEEN, 1.0,
                             f"{VALID_BETWEEN} valid commands after bad command {n}")
        probe.spin_for(1.3)   # the next 1 Hz report
    finally:
        probe.node.destroy_timer(keep)
    rep = plant_report(diag)
    assert rep.get("actuator_timeouts") == "0", rep   # the valid command held throughout
    return cases, rep


def test_simulator_refuses_every_bad_actuator_command_and_the_last_valid_holds(processes, probe):
    sim = processes.start("hyd_plant_sim", "simulator")
    assert sim.wait_for_output("simulated rig up", 20.0), sim.output()
    diag = probe.collect(contract.DIAGNOSTICS, DiagnosticArray)
    truth = probe.collect(contract.GROUND_TRUTH, JointTrajectory)
    cases, rep = inject_actuator_faults(probe, diag)
    refused = sum(int(rep[k]) for k in ("refused_pump", "refused_valves", "refused_load"))
    print(f"\n  simulator: {refused} of {len(cases)} bad commands refused; last: {rep['last_refusal']}")
    assert refused == len(cases), rep
    assert float(rep["pump_voltage_v"]) == 2.0 and float(rep["load_setpoint_pa"]) == 50e5
    assert truth and all(math.isfinite(v) for m in truth[-25:] for p in m.points for v in p.positions)
    assert sim.running()


def test_io_bridge_refuses_every_bad_actuator_command_requests_all_stop_and_never_writes_it(
        processes, probe):
    io = {"io.modbus.port": PORT, "lockstep": False}
    rig = processes.start("hyd_io_bridge", "virtual_rig", param_args(io))
    assert rig.wait_for_output("virtual rig serving", 20.0), rig.output()
    br = processes.start("hyd_io_bridge", "io_bridge", param_args(io))
    assert br.wait_for_output("I/O bridge up", 20.0), br.output()
    diag = probe.collect(contract.DIAGNOSTICS, DiagnosticArray)
    stops = probe.collect(contract.ALL_STOP_REQUEST, String, every_message(contract.ALL_STOP_REQUEST))
    cases, rep = inject_actuator_faults(
        probe, diag, refused=lambda n: sum("refused" in s.data for s in stops) >= n)
    refusals = [s.data for s in stops if "refused" in s.data]
    print(f"\n  I/O bridge: {len(refusals)} of {len(cases)} bad commands refused with an all-stop "
          f"request; on the rig's outputs: {rep['pump_voltage_v']} V, "
          f"{float(rep['load_setpoint_pa']) / 1e5:g} bar")
    assert len(refusals) == len(cases), refusals
    # what reached the plant through the Modbus outputs: still the valid commands
    assert float(rep["pump_voltage_v"]) == pytest.approx(2.0, abs=0.01)
    assert float(rep["load_setpoint_pa"]) == pytest.approx(50e5, abs=0.1e5)
    assert rig.running() and br.running()
