"""The two ways to start the whole graph (issue 7): the process launcher `graph` runs the nodes of
graph_spec and stops them all on Ctrl-C; the launch file for native installs builds its nodes from
the same graph_spec (it is checked as far as it can be without the `launch` package)."""
import ast
import signal
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticStatus

from hyd_backstepping.graph.spec import CONTROLLERS, RIG_SIDE, GraphError, graph_nodes
from hyd_msgs_util import contract
from hyd_msgs_util.launcher import NodeProcess, find_executable

LAUNCH = Path(__file__).resolve().parents[2] / "src/hyd_backstepping/launch/hyd_rig.launch.py"


def test_graph_variants():
    names = [s.executable for s in graph_nodes()]
    assert names == ["simulator", "selector", "reference", "controller"]
    assert [s.executable for s in graph_nodes(virtual_rig=True)][:2] == ["virtual_rig", "io_bridge"]
    assert [s.executable for s in graph_nodes(controller="identification")] == [
        "simulator", "selector", "identification"]
    assert graph_nodes(recorder_params={"output_dir": "x"})[0].executable == "recorder"
    lock = graph_nodes(lockstep=True)
    assert lock[0].params == {"lockstep": True}
    assert all(s.params["use_sim_time"] for s in lock[1:])
    assert all("realtime.thread_priority" not in s.params for s in graph_nodes())
    paced = {s.executable: s.params for s in graph_nodes(lockstep=True, paced=True)}
    assert paced["simulator"]["lockstep_speed"] == 1.0
    assert [e for e, p in paced.items() if p.get("realtime.paced_lockstep")] == [
        "simulator", "selector", "controller"]          # the loop's processes, not the reference
    assert graph_nodes(lockstep=True, composed=True, paced=True)[0].args == ("--lockstep", "--paced")
    with pytest.raises(GraphError, match="needs lockstep"):
        graph_nodes(paced=True)
    with pytest.raises(GraphError, match="unknown controller"):
        graph_nodes(controller="lqr")
    with pytest.raises(GraphError, match="composed"):
        graph_nodes(composed=True, controller="pid")
    for exe in CONTROLLERS.values():   # every controller choice is an installed executable
        find_executable("hyd_backstepping", exe)


def test_graph_sides_split_it_between_a_rig_pc_and_a_control_pc():
    """Issue 16: the rig side holds the plant's edge and the selector (the all-stop never
    depends on the network), the control side everything else; together the whole graph, in
    its start order."""
    kinds = dict(recorder_params={"output_dir": "x"}, desk_params={})
    for variant in ({}, {"virtual_rig": True}, {"lockstep": True, "paced": True},
                    {"controller": "identification"}):
        whole = graph_nodes(**variant, **kinds)
        rig = graph_nodes(**variant, **kinds, side="rig")
        control = graph_nodes(**variant, **kinds, side="control")
        assert sorted(rig + control, key=whole.index) == whole
        assert {s.executable for s in rig} <= RIG_SIDE
        assert "selector" in {s.executable for s in rig}
        assert not {s.executable for s in control} & RIG_SIDE
    assert [s.executable for s in graph_nodes(virtual_rig=True, side="rig")] == [
        "virtual_rig", "io_bridge", "selector"]
    assert [s.executable for s in graph_nodes(side="control", **kinds)] == [
        "recorder", "reference", "controller", "control_desk"]
    with pytest.raises(GraphError, match="cannot be split"):
        graph_nodes(composed=True, side="rig")
    with pytest.raises(GraphError, match="unknown side"):
        graph_nodes(side="both")


def test_main_job_runs_on_the_control_side_only(capsys):
    from hyd_backstepping.jobs.main_job import _options
    assert _options(["--side", "control"]).side == "control"
    with pytest.raises(SystemExit) as exc:
        _options(["--side", "rig"])
    assert exc.value.code == 2
    assert "graph --side rig" in capsys.readouterr().err


def test_launch_file_is_installed_and_builds_its_nodes_from_graph_spec():
    installed = find_executable("hyd_backstepping", "graph").parents[2] / "share/hyd_backstepping/launch"
    assert (installed / LAUNCH.name).read_text() == LAUNCH.read_text()
    tree = ast.parse(LAUNCH.read_text())
    funcs = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert "generate_launch_description" in funcs
    imports = {(n.module, a.name) for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
               for a in n.names}
    assert ("hyd_backstepping.graph.spec", "graph_nodes") in imports
    assert ("launch_ros.actions", "Node") in imports
    # its arguments are the graph variants the process launcher offers
    args = next(n for n in tree.body if isinstance(n, ast.Assign) and n.targets[0].id == "ARGUMENTS")
    keys = {k.value for k in args.value.keys}
    assert {"lockstep", "virtual_rig", "composed", "controller", "record", "side"} <= keys


def test_process_launcher_starts_the_graph_and_stops_every_node_on_ctrl_c(probe):
    graph = NodeProcess("hyd_backstepping", "graph", args=["--lockstep"], echo=None)
    try:
        state = probe.collect(contract.SAFETY_STATE, DiagnosticStatus)
        probe.spin_until(lambda: state, 60.0, "the selector of the launched graph")
        for name in ("plant_sim", "reference", "backstepping_controller"):
            probe.get_parameters(name, ["use_sim_time"], timeout=30.0)
    finally:
        graph.send(signal.SIGINT)
        code = graph.wait(30.0)
    out = graph.output()
    assert code == 0, out
    stopped = next(line for line in out.splitlines() if line.startswith("graph: stopped"))
    assert all(f"{n} 0" in stopped for n in ("controller", "reference", "selector", "simulator")), stopped
