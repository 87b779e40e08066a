"""The actuator edge's own safety rules on the Modbus path (issue 12): the virtual rig (a real
Modbus TCP server on loopback) and the I/O bridge in real time, and a selector -- real processes
over real DDS (the simulator's edge: test_edge_safety_dds.py).

Rule 3: the selector, driving the piston (manual override in mode 1, 5 V re-sent at 20 Hz), is
SIGKILLed mid-move; the bridge writes 0 V and the mode-2 pattern within its `actuator_timeout_s`,
the piston stops and holds, /diagnostics has the count and the cause. Figures printed (pytest -s).
Rule 7: /hyd/io/zero_encoder and writes of sensors.encoder_offset (and the virtual rig's /hyd/sim/reset)
are refused with the reason in mode 1, accepted in mode 2 or latched.
"""
import os

import pytest
from support.isolation import DOMAIN_ID, node_echo
from support.edge_testing import SELECTOR_PARAMS, settled, ALLOWED, REFUSED, Operator, check_the_stop, figures, hears, kill_selector_mid_move, \
    last_verdict
from sensor_msgs.msg import JointState

from hyd_msgs_util import contract, diagnostics, messages
from hyd_msgs_util.config_files import config_path, read_parameter_file
from hyd_msgs_util.launcher import ProcessGroup, param_args

PORT = 15600 + DOMAIN_ID   # a port of this module's own
BRIDGE_TIMEOUT_S = read_parameter_file(config_path("io_bridge.yaml"), "io_bridge")["actuator_timeout_s"]


# ------------------------------------------------------------------ the Modbus edge
@pytest.fixture(scope="module")
def modbus_graph(ros):
    """Virtual rig and I/O bridge in real time on a port of this module's, and a selector."""
    group = ProcessGroup(env=dict(os.environ), echo=node_echo())
    io = {"io.modbus.port": PORT, "lockstep": False}
    rig = group.start("hyd_io_bridge", "virtual_rig", param_args(io))
    assert rig.wait_for_output("virtual rig serving", 20.0), rig.output()
    br = group.start("hyd_io_bridge", "io_bridge", param_args(io))
    assert br.wait_for_output("I/O bridge up", 20.0), br.output()
    sel = group.start("hyd_io_bridge", "selector", param_args(SELECTOR_PARAMS))
    assert sel.wait_for_output("selector up", 20.0), sel.output()
    settled(rig, br, sel)
    yield group, rig, br, sel
    group.stop_all()


def test_bridge_refuses_zeroing_and_the_offset_while_the_selector_runs(modbus_graph, probe):
    _, rig, br, sel = modbus_graph
    op = Operator(probe, (rig, br, sel))
    op.manual_on_and_unlatched()
    op.mode(1)
    # (what the selector said then goes into a timeout: a trip meanwhile -- its mode 2 --
    # allows moving the rig, and the cause tells which)
    probe.spin_until(lambda: hears(br, REFUSED) and hears(rig, REFUSED), 5.0,
                     lambda: f"the bridge and the virtual rig hearing mode 1 (selector: "
                             f"{op.values()}; bridge: {last_verdict(br)!r}; virtual rig: "
                             f"{last_verdict(rig)!r})")
    reply = op.trigger("/hyd/io/zero_encoder")
    # (accepted: the bridge heard mode 1, so the selector left it meanwhile -- a trip, which the
    # state's cause and the graph's warnings name)
    assert not reply.success and "mode 1" in reply.message, \
        (reply.message, op.values(), last_verdict(br), op.trouble())
    refusals = [reply.message]
    r, = probe.set_parameters("io_bridge", {"sensors.encoder_offset": 0.2})
    # (an acceptance here: what the selector said then -- a trip meanwhile would allow it)
    assert not r.successful and "sensors.encoder_offset" in r.reason and "mode 1" in r.reason, \
        (r.reason, op.values(), br.output()[-1500:])
    refusals.append(r.reason)
    sim_reset = op.trigger(contract.SIM_RESET_SERVICE)   # the virtual rig is the simulator's node
    assert not sim_reset.success and "mode 1" in sim_reset.message, sim_reset.message
    mark = len(br.output())
    op.mode(2)
    probe.spin_until(lambda: hears(br, ALLOWED, mark), 5.0, "the bridge hearing mode 2")
    reply = op.trigger("/hyd/io/zero_encoder")
    assert reply.success and "x = 0 here" in reply.message, reply.message
    mark = len(br.output())
    op.mode(1)
    probe.spin_until(lambda: hears(br, REFUSED, mark), 5.0, "the bridge hearing mode 1 again")
    mark = len(br.output())
    assert op.trigger(contract.SELECTOR_ALL_STOP_SERVICE).success
    probe.spin_until(lambda: hears(br, ALLOWED, mark), 5.0, "the bridge hearing the stop")
    r, = probe.set_parameters("io_bridge", {"sensors.encoder_offset": 0.1234})
    assert r.successful, r.reason
    print("\n  refused in mode 1:\n  " + "\n  ".join(refusals))


def test_bridge_selector_killed_mid_move_0_v_and_mode_2_within_its_timeout(modbus_graph, probe):
    _, rig, br, sel = modbus_graph
    op = Operator(probe, (rig, br, sel))
    # the instant (this PC's clock) the bridge built the first 0 V, mode 2 output image
    f = kill_selector_mid_move(op, sel, "io_bridge", br, BRIDGE_TIMEOUT_S, "actuator_timeout_at_ns")
    rep = f["report"]
    probe.spin_until(lambda: op.report("plant_sim").get("mode") == "2", 3.0, "mode 2 on the rig")
    rig_rep = op.report("plant_sim")
    print(figures("Modbus path", f, BRIDGE_TIMEOUT_S))
    assert int(rep["actuator_timeouts"]) >= 1, rep   # (exactly one since the kill: check_the_stop)
    assert rep["actuator_timeout_active"] == "True", rep
    assert "no actuator pump command" in rep["actuator_timeout_cause"], rep
    assert rep["level"] == diagnostics.ERROR, rep
    assert rig_rep["pump_voltage_v"] == "0", rig_rep   # what the rig got over Modbus
    check_the_stop(f, BRIDGE_TIMEOUT_S)
    pub = probe.publisher(contract.PUMP_VOLTAGE, JointState)
    pub.publish(messages.pump_voltage_msg(0.0, 0))
    assert br.wait_for_output("fresh pump commands again", 5.0), br.output()[-2000:]
    assert rig.running() and br.running()


