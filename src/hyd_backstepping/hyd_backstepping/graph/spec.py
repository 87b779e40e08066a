"""Which nodes make up the hyd-rig graph, with which parameters -- one definition for every launcher.

The process launcher (`ros2 run hyd_backstepping graph`, the main job, the tests) and the launch
file for native installs (`ros2 launch hyd_backstepping hyd_rig.launch.py`) both start exactly the
nodes `graph_nodes` lists. Parameter *defaults* are not here: each node reads them from the
config files (config/*.yaml, installed to share/hyd_msgs_util/config/); a spec carries only what
the chosen graph variant changes (lockstep, the Modbus port of a virtual rig, ...). No rclpy import,
so that a launch file can use it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Optional

CONTROLLERS = {"backstepping": "controller", "pid": "pid_controller",
               "identification": "identification"}
"""Controller choices -> hyd_backstepping executables (one runs at a time: all of them publish
/hyd/control/pump_voltage)."""


SIDES = ("all", "rig", "control")
"""Which part of the graph one machine runs (issue 16): `all` on one machine; across two, `rig`
on the rig PC and `control` on the control PC, joined by DDS over the lab network."""

RIG_SIDE = frozenset({"simulator", "virtual_rig", "io_bridge", "selector"})
"""Executables of the rig side: the plant (or its I/O) and the selector -- the all-stop and
the watchdogs must never depend on the network. Everything else (controller, reference,
recorder, desk, jobs) is the control side."""


PACED_SPEED = 1.0
"""A paced lockstep rig's `lockstep_speed`: real time at most."""


class GraphError(ValueError):
    """A graph variant that cannot be built (unknown controller, impossible combination)."""


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph: `ros2 run <package> <executable> --ros-args -p k:=v ...`."""

    package: str
    executable: str
    params: Mapping[str, Any] = field(default_factory=dict)
    args: tuple[str, ...] = ()
    """Plain command-line arguments before --ros-args (the composed process's --lockstep)."""

    @property
    def name(self) -> str:
        return self.executable


def graph_nodes(lockstep: bool = False, composed: bool = False, virtual_rig: bool = False,
                controller: str = "backstepping", controller_params: Optional[dict] = None,
                recorder_params: Optional[dict] = None,
                desk_params: Optional[dict] = None, paced: bool = False,
                side: str = "all") -> list[NodeSpec]:
    """The nodes of one graph variant, in start order.

    Simulator (or `virtual_rig`: the plant behind a Modbus TCP server and the I/O bridge in front
    of it, the path a real rig takes), selector, reference and controller -- the controller's
    command reaches the pump only through the selector. `composed`: simulator, reference and
    backstepping controller in one process and executor. `controller`: a key of CONTROLLERS (the
    relay identification needs no reference node). `recorder_params`: record the run (the
    recorder starts first, so that it has matched the publishers before anything moves).
    `desk_params`: the operator's control desk too (last: it only requests, through the
    selector and the other nodes' services). `paced` (lockstep only): the simulated rig moves
    no faster than real time (its `lockstep_speed` 1; hyd_plant_sim.lockstep_pacer) -- what an
    operator at the desk wants of a rig simulated on a PC that cannot keep real time.
    `side` (one of SIDES): the whole graph, or the rig PC's part (RIG_SIDE) or the control
    PC's part (the rest) of a graph across two machines."""
    if side not in SIDES:
        raise GraphError(f"unknown side {side!r} (one of {', '.join(SIDES)})")
    if composed and side != "all":
        raise GraphError("the composed graph is one process: it cannot be split across machines")
    if controller not in CONTROLLERS:
        raise GraphError(f"unknown controller {controller!r} (one of {', '.join(CONTROLLERS)})")
    if paced and not lockstep:
        raise GraphError("paced is a lockstep graph's pacing: it needs lockstep")
    if composed and (controller != "backstepping" or virtual_rig):
        raise GraphError("the composed graph runs the simulator and the backstepping controller only")
    nodes: list[NodeSpec] = []
    if recorder_params is not None:
        nodes.append(NodeSpec("hyd_msgs_util", "recorder", dict(recorder_params)))
    desk = [] if desk_params is None else [NodeSpec("hyd_io_bridge", "control_desk",
                                                     dict(desk_params))]
    if composed:
        nodes.append(NodeSpec("hyd_backstepping", "composed", {},
                              ("--lockstep",) * lockstep + ("--paced",) * paced))
        return nodes + desk
    sim_time = {"use_sim_time": lockstep}
    # paced: the loop's processes keep their real-time scheduling (realtime.paced_lockstep)
    keep_rt = {"realtime.paced_lockstep": True} if paced else {}
    loop = {**sim_time, **keep_rt}
    rig = {"lockstep": lockstep, **keep_rt, **({"lockstep_speed": PACED_SPEED} if paced else {})}
    if virtual_rig:
        nodes.append(NodeSpec("hyd_io_bridge", "virtual_rig", rig))
        nodes.append(NodeSpec("hyd_io_bridge", "io_bridge", {"lockstep": lockstep, **keep_rt}))
    else:
        nodes.append(NodeSpec("hyd_plant_sim", "simulator", rig))
    nodes.append(NodeSpec("hyd_io_bridge", "selector", loop))
    if controller != "identification":
        nodes.append(NodeSpec("hyd_backstepping", "reference", sim_time))
    nodes.append(controller_spec(lockstep, controller, controller_params, paced))
    return on_side(nodes + desk, side)


def on_side(specs: list[NodeSpec], side: str) -> list[NodeSpec]:
    """The nodes of `specs` that `side` (one of SIDES) runs, in their start order."""
    if side == "all":
        return list(specs)
    return [s for s in specs if (s.executable in RIG_SIDE) == (side == "rig")]


def controller_spec(lockstep: bool, controller: str = "backstepping",
                    params: Optional[dict] = None, paced: bool = False) -> NodeSpec:
    """One controller node (a key of CONTROLLERS) with `params` overriding its defaults;
    `paced`: in a lockstep graph paced to real time (it keeps its real-time scheduling)."""
    if controller not in CONTROLLERS:
        raise GraphError(f"unknown controller {controller!r} (one of {', '.join(CONTROLLERS)})")
    return NodeSpec("hyd_backstepping", CONTROLLERS[controller],
                    {"use_sim_time": lockstep,
                     **({"realtime.paced_lockstep": True} if paced else {}), **(params or {})})


def with_params(specs: list[NodeSpec], executables: tuple[str, ...], **params: Any) -> list[NodeSpec]:
    """`specs` with `params` added to the nodes run by `executables` (a test's port, a soak's
    switches) -- the others unchanged."""
    return [NodeSpec(s.package, s.executable, {**s.params, **params}, s.args)
            if s.executable in executables else s for s in specs]
