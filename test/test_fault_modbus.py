"""Fault suite, part 2 (issue 7): on the real rig's path -- the plant behind a Modbus TCP server
on loopback (virtual rig), the I/O bridge, selector, reference and controller, lockstep -- the
virtual rig or the bridge is SIGKILLed: all-stop with the cause, the pump at 0 V, no other node
ends; the killed process restarted, the graph recovers without restarting the others (the bridge
reconnects by itself), the all-stop stays latched until reset, and the loop tracks again."""
import pytest
from conftest import DOMAIN_ID
from fault_graph import Graph, run_short, wait_stopped

from hyd_backstepping.graph_spec import NodeSpec, graph_nodes
from hyd_backstepping.main_job import LOAD_PRESSURE

PORT = 15400 + DOMAIN_ID


@pytest.fixture(scope="module")
def modbus(ros):
    specs = graph_nodes(lockstep=True, virtual_rig=True)
    specs = [NodeSpec(sp.package, sp.executable, {**sp.params, "io.modbus.port": PORT}, sp.args)
             if sp.executable in ("virtual_rig", "io_bridge") else sp for sp in specs]
    g = Graph(specs, "fault_session_modbus")
    try:
        g.session.wait_for_graph()
        g.session.prepare_rig(LOAD_PRESSURE)
        yield g
    finally:
        g.close()


@pytest.mark.parametrize("victim, words", [("virtual_rig", "Modbus connection lost"),
                                           ("io_bridge", "no sample")])
def test_modbus_path_process_killed_stops_and_its_restart_recovers(modbus, victim, words):
    g, s = modbus, modbus.session
    # (that the graph tracks before any fault: test_io_bridge_dds; after each fault, below)
    g.kill(victim)
    cause = wait_stopped(g, f"{victim} was killed", timeout=15.0)
    assert words in cause, cause
    s._pause(0.3)
    assert g.pump[-1][1] == 0.0
    assert g.others_running(victim) == {}
    g.restart(victim)
    n = len(g.pump)
    s.spin_until(lambda: len(g.pump) > n + 200, 30.0, f"samples answered after {victim} restarted")
    assert g.stopped() and all(u == 0.0 for _, u in g.pump[n:])
    r = run_short(g)
    print(f"\n  {victim} SIGKILL -> '{cause}'; after its restart: {r.line()}")
    assert r.max_error < 100e-6, r.line()
    assert g.others_running() == {}
