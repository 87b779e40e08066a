"""Fault suite, part 2 (issue 7): on the real rig's path -- the plant behind a Modbus TCP server
on loopback (virtual rig), the I/O bridge, selector, reference and controller, lockstep -- the
virtual rig or the bridge is SIGKILLed: all-stop with the cause, the pump at 0 V, no other node
ends; the killed process restarted, the graph recovers without restarting the others (the bridge
reconnects by itself), the all-stop stays latched until reset, and the loop tracks again."""
import pytest
from support.isolation import DOMAIN_ID
from support.fault_graph import run_short, running_graph, wait_stopped

from hyd_backstepping.experiments.acceptance import REQUIREMENT
from hyd_backstepping.graph.spec import graph_nodes, with_params
from hyd_msgs_util.stop_causes import StopCause

PORT = 15400 + DOMAIN_ID


@pytest.fixture(scope="module")
def modbus(ros):
    with running_graph(with_params(graph_nodes(lockstep=True, virtual_rig=True),
                                   ("virtual_rig", "io_bridge"), **{"io.modbus.port": PORT}),
                       "fault_session_modbus") as g:
        yield g


@pytest.mark.parametrize("victim, code, words", [
    ("virtual_rig", StopCause.REQUEST, "Modbus connection lost"),   # the bridge's request
    ("io_bridge", StopCause.NO_SAMPLE, "")])
def test_modbus_path_process_killed_stops_and_its_restart_recovers(modbus, victim, code, words):
    g, s = modbus, modbus.session
    # (that the graph tracks before any fault: test_io_bridge_dds; after each fault, below)
    g.kill(victim)
    got, cause = wait_stopped(g, f"{victim} was killed", timeout=15.0)
    assert got is code and words in cause, cause
    s._pause(0.3)
    assert g.pump[-1][1] == 0.0
    assert g.others_running(victim) == {}
    g.restart(victim)
    n = len(g.pump)
    s.spin_until(lambda: len(g.pump) > n + 200, 30.0, f"samples answered after {victim} restarted")
    assert g.stopped() and all(u == 0.0 for _, u in g.pump[n:])
    r = run_short(g, code)
    print(f"\n  {victim} SIGKILL -> '{cause}'; after its restart: {r.line()}")
    assert r.max_error < REQUIREMENT, r.line()
    assert g.others_running() == {}
