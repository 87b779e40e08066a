"""Starting the graph (or one controller of it) as processes, one per node, from the specs in
graph/spec.py; shared by the launcher and the jobs."""
from __future__ import annotations

import argparse
from typing import Optional

from hyd_msgs_util.launcher import LaunchError, ProcessGroup, param_args

from hyd_backstepping.graph.spec import SIDES, GraphError, NodeSpec, controller_spec, graph_nodes


def start_graph(group: ProcessGroup, lockstep: bool, composed: bool = False,
                virtual_rig: bool = False, controller: str = "backstepping",
                controller_params: Optional[dict] = None, paced: bool = False,
                side: str = "all") -> None:
    """Start the graph variant `graph_spec.graph_nodes` defines (see there), one process per
    node, in its start order; `side`: all of it, or one machine's part (graph_spec.SIDES)."""
    try:
        specs = graph_nodes(lockstep, composed, virtual_rig, controller, controller_params,
                            paced=paced, side=side)
    except GraphError as exc:
        raise LaunchError(str(exc)) from None
    for spec in specs:
        start_node(group, spec)


def add_graph_arguments(parser: argparse.ArgumentParser) -> None:
    """--lockstep, --paced, --virtual-rig, --composed, --side: the graph variants every launcher
    offers."""
    parser.add_argument("--lockstep", action="store_true",
                        help="simulated time: the plant advances one period per command")
    parser.add_argument("--paced", action="store_true",
                        help="with --lockstep: the simulated rig no faster than real time (an "
                             "operator's rig on a PC without real-time rights: nothing trips "
                             "on its stalls, the rig runs slower meanwhile)")
    parser.add_argument("--virtual-rig", action="store_true",
                        help="the plant behind Modbus TCP and the I/O bridge (the real rig's path)")
    parser.add_argument("--composed", action="store_true",
                        help="simulator, reference and controller in one process (less CPU)")
    parser.add_argument("--side", choices=SIDES, default="all",
                        help="across two machines: 'rig' on the rig PC (simulator or virtual rig "
                             "+ I/O bridge, selector), 'control' on the control PC (the rest); "
                             "set the same ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET "
                             "(or ROS_STATIC_PEERS) on both (default: all on this machine)")


def start_node(group: ProcessGroup, spec: NodeSpec):
    """Start one node of a graph spec as its own process."""
    return group.start(spec.package, spec.executable, param_args(spec.params), args=spec.args)


def start_controller(group: ProcessGroup, lockstep: bool, controller: str,
                     params: Optional[dict] = None):
    """Start one controller process (a key of CONTROLLERS) with `params` overriding its defaults."""
    return start_node(group, controller_spec(lockstep, controller, params))
