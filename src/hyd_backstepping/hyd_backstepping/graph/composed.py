"""Composed mode: several hyd-rig nodes in one process and one executor.

    ros2 run hyd_backstepping composed [--lockstep [--paced]] [--nodes simulator reference controller]

rclpy pays per message and per process: on a 2-core machine a graph of 1 kHz nodes, one process
each, is CPU-bound (README, Benchmarks). Composed, the nodes are the same classes with the same
parameters, topics and services as when run alone -- only the process is shared, so the graph's
contract does not change. Once up, the process raises itself to real time as any loop process
does (config/realtime.yaml). `--lockstep` runs the simulator in lockstep and the other nodes on its
/clock, `--paced` with it no faster than real time. Without the selector in `--nodes`, the controller's output is remapped straight to the
actuator topic (a bench set-up without the safety gate). Stops cleanly on SIGINT and SIGTERM.
"""
from __future__ import annotations

import argparse
import sys
from typing import Callable, Optional, Sequence

import rclpy
from rclpy.parameter import Parameter

from hyd_msgs_util import contract
from hyd_msgs_util.config_files import ConfigError
from hyd_msgs_util.node_main import (EXIT_CONFIG, EXIT_OK, init_with_signal_stop, make_executor,
                                    raise_when_up, spin_until_shutdown)
from hyd_msgs_util.rig_errors import StartupError

from hyd_backstepping.graph.spec import PACED_SPEED

NODES = ("simulator", "selector", "reference", "controller")


def _factories(lockstep: bool, without_selector: bool,
               paced: bool = False) -> dict[str, Callable[[], rclpy.node.Node]]:
    from hyd_io_bridge.selector_node import SelectorNode
    from hyd_plant_sim.simulator_node import SimulatorNode

    from hyd_backstepping.nodes.controller_node import ControllerNode
    from hyd_backstepping.nodes.reference_node import ReferenceNode
    sim_time = [Parameter("use_sim_time", value=lockstep),
                *([Parameter("realtime.paced_lockstep", value=True)] if paced else [])]
    remap = [] if not without_selector else [
        "--ros-args", "-r", f"{contract.CONTROL_COMMAND.name}:={contract.PUMP_VOLTAGE.name}"]
    return {
        "simulator": lambda: SimulatorNode(parameter_overrides=[
            Parameter("lockstep", value=lockstep),
            *([Parameter("lockstep_speed", value=PACED_SPEED),
               Parameter("realtime.paced_lockstep", value=True)] if paced else [])]),
        "selector": lambda: SelectorNode(parameter_overrides=sim_time),
        "reference": lambda: ReferenceNode(parameter_overrides=sim_time),
        "controller": lambda: ControllerNode(parameter_overrides=sim_time, cli_args=remap),
    }


def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = argv[argv.index("--ros-args"):] if "--ros-args" in argv else []
    own = argv[:len(argv) - len(ros_args)]
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lockstep", action="store_true")
    parser.add_argument("--paced", action="store_true",
                        help="with --lockstep: the simulated rig no faster than real time")
    parser.add_argument("--nodes", nargs="+", choices=NODES, default=list(NODES))
    opts = parser.parse_args(own)
    init_with_signal_stop(["composed", *ros_args])
    nodes = []
    code = EXIT_OK
    try:
        if opts.paced and not opts.lockstep:
            parser.error("--paced needs --lockstep")
        factories = _factories(opts.lockstep, "selector" not in opts.nodes, opts.paced)
        executor = make_executor()
        for name in opts.nodes:
            node = factories[name]()
            nodes.append(node)
            executor.add_node(node)
        print(f"composed: {', '.join(opts.nodes)} in one process "
              f"({'lockstep' if opts.lockstep else 'real time'})", flush=True)
        # the process closes the loop: it is raised to real time as its first loop node's
        # realtime.* parameters say (they are the same config/realtime.yaml for all of them)
        when_up = next((f for f in map(raise_when_up, nodes) if f is not None), None)
        spin_until_shutdown(executor, when_up=when_up)
    except (ConfigError, StartupError) as exc:
        print(f"composed: configuration error: {exc}", file=sys.stderr, flush=True)
        code = EXIT_CONFIG
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
