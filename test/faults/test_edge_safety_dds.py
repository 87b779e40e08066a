"""The actuator edge's own safety rules over real DDS, real processes (issue 12) -- the
simulator's edge (the Modbus path: test_edge_safety_modbus.py).

Rule 3 -- a dead selector leaves no voltage on the outputs: in real time the selector drives the
piston (manual override in mode 1, the test as the operator re-sending 5 V at 20 Hz) and is
SIGKILLed mid-move; the simulator puts the pump at 0 V and the valves in mode 2 within its
`actuator_timeout_s`, the piston stops and holds, and /diagnostics carries the count and the
cause. Figures printed (pytest -s): kill -> 0 V and kill -> piston at rest, in ms.

Rule 7 -- things that move the rig are refused while it runs: /hyd/sim/reset and writes of
initial.x and sensors.encoder_offset are refused with the reason while the selector is in mode 1,
and accepted in mode 2 or latched (with no selector state, or a malformed one, refused:
test_simulator_node.py, test_edge_safety_core.py).
"""
import os

import pytest
from support.isolation import node_echo
from support.edge_testing import SELECTOR_PARAMS, settled, ALLOWED, REFUSED, Operator, check_the_stop, figures, hears, kill_selector_mid_move
from sensor_msgs.msg import JointState

from hyd_msgs_util import contract, diagnostics, messages
from hyd_msgs_util.config_files import config_path, read_parameter_file
from hyd_msgs_util.launcher import ProcessGroup, param_args

TIMEOUT_S = read_parameter_file(config_path("plant_sim.yaml"), "plant_sim")["actuator_timeout_s"]


# ------------------------------------------------------------------ the simulator's edge
@pytest.fixture(scope="module")
def sim_graph(ros):
    """Simulator and selector in real time (the loop's processes at SCHED_FIFO where allowed)."""
    group = ProcessGroup(env=dict(os.environ), echo=node_echo())
    sim = group.start("hyd_plant_sim", "simulator")
    assert sim.wait_for_output("simulated rig up", 20.0), sim.output()
    sel = group.start("hyd_io_bridge", "selector", param_args(SELECTOR_PARAMS))
    assert sel.wait_for_output("selector up", 20.0), sel.output()
    settled(sim, sel)
    yield group, sim, sel
    group.stop_all()


def test_simulator_refuses_reset_and_moving_parameters_while_the_selector_runs(sim_graph, probe):
    _, sim, sel = sim_graph
    op = Operator(probe, (sim, sel))
    op.manual_on_and_unlatched()   # mode 2, not latched
    op.mode(1)
    probe.spin_until(lambda: hears(sim, REFUSED), 5.0, "the simulator hearing mode 1")
    reply = op.trigger(contract.SIM_RESET_SERVICE)
    # (the selector's state in the message: a reset accepted here was seen once in a full run,
    # most likely after a trip -- which state the simulator had heard says which)
    assert not reply.success and "mode 1" in reply.message and "mode 2" in reply.message, \
        (reply.message, op.values())
    refusals = [reply.message]
    for name, value in (("initial.x", 0.2), ("sensors.encoder_offset", 0.1)):
        r, = probe.set_parameters("plant_sim", {name: value})
        assert not r.successful and name in r.reason and "mode 1" in r.reason, r.reason
        refusals.append(r.reason)
    r, = probe.set_parameters("plant_sim", {"initial.x": 0.7})   # wrong anyway: says so first
    assert not r.successful and "stroke" in r.reason, r.reason
    # mode 2: accepted
    mark = len(sim.output())
    op.mode(2)
    probe.spin_until(lambda: hears(sim, ALLOWED, mark), 5.0, "the simulator hearing mode 2")
    r, = probe.set_parameters("plant_sim", {"initial.x": 0.2})
    assert r.successful, r.reason
    reply = op.trigger(contract.SIM_RESET_SERVICE)
    assert reply.success and "x = 0.2000" in reply.message, reply.message
    # latched (in mode 1): accepted
    mark = len(sim.output())
    op.mode(1)
    probe.spin_until(lambda: hears(sim, REFUSED, mark), 5.0, "the simulator hearing mode 1 again")
    mark = len(sim.output())
    assert op.trigger(contract.SELECTOR_ALL_STOP_SERVICE).success
    probe.spin_until(lambda: hears(sim, ALLOWED, mark), 5.0, "the simulator hearing the stop")
    results = probe.set_parameters("plant_sim", {"sensors.encoder_offset": 0.1, "initial.x": 0.25})
    assert all(r.successful for r in results), [r.reason for r in results]
    assert op.trigger(contract.SIM_RESET_SERVICE).success
    r, = probe.set_parameters("plant_sim", {"sensors.encoder_offset": 0.1234})
    assert r.successful, r.reason
    print("\n  refused in mode 1:\n  " + "\n  ".join(refusals))


def test_simulator_selector_killed_mid_move_0_v_and_mode_2_within_its_timeout(sim_graph, probe):
    _, sim, sel = sim_graph
    op = Operator(probe, (sim, sel))
    # the stamp of the sample after which the plant stepped at 0 V and in mode 2
    f = kill_selector_mid_move(op, sel, "plant_sim", sim, TIMEOUT_S, "actuator_timeout_stamp_ns")
    rep = f["report"]
    print(figures("simulator", f, TIMEOUT_S))
    assert int(rep["actuator_timeouts"]) >= 1, rep   # (exactly one since the kill: check_the_stop)
    assert rep["actuator_timeout_active"] == "True", rep
    assert "no actuator pump command" in rep["actuator_timeout_cause"], rep
    assert rep["level"] == diagnostics.ERROR and rep["mode"] == "2", rep
    assert rep["pump_voltage_v"] == "0"
    check_the_stop(f, TIMEOUT_S)
    # a fresh pump command (as a restarted selector's) clears it
    pub = probe.publisher(contract.PUMP_VOLTAGE, JointState)
    pub.publish(messages.pump_voltage_msg(0.0, 0))
    assert sim.wait_for_output("fresh pump commands again", 5.0), sim.output()[-2000:]
    assert sim.running()


