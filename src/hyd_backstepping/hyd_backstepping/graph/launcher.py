"""The process launcher: start the whole hyd-rig graph and keep it running until Ctrl-C.

    ros2 run hyd_backstepping graph [--lockstep [--paced]] [--virtual-rig] [--composed]
                                    [--controller backstepping|pid|identification] [--record DIR]
                                    [--desk] [--desk-port PORT] [--side all|rig|control]

The equivalent of `ros2 launch hyd_backstepping hyd_rig.launch.py` where the `launch` tools are
not installed (this project's venv set-up): the same nodes (graph_spec.graph_nodes), one process
each, found where `ros2 run` finds them, their output prefixed with the node's name. Parameter
defaults come from the config files (config/*.yaml; $HYD_RIG_CONFIG_DIR selects another
directory). The graph only starts: the rig stays in mode 2 until an operator or an experiment
(the main job, `ros2 service call ...`) selects a mode. `--side rig` / `--side control` start
one machine's part of a graph across two (README, "Two machines").

A node that ends by itself is reported with its exit code; the others keep running (the selector
has already stopped the rig if that node mattered), unless --exit-on-failure. Ctrl-C or SIGTERM
stops every node (SIGINT, then SIGTERM, then SIGKILL) in reverse start order.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from pathlib import Path
from typing import Optional, Sequence

from hyd_msgs_util.launcher import LaunchError, ProcessGroup

from hyd_backstepping.graph.spec import CONTROLLERS, GraphError, graph_nodes
from hyd_backstepping.graph.start import add_graph_arguments, start_node


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_graph_arguments(parser)
    parser.add_argument("--controller", choices=sorted(CONTROLLERS), default="backstepping")
    parser.add_argument("--record", metavar="DIR", default="",
                        help="record the graph's topics into a bag under DIR")
    parser.add_argument("--desk", action="store_true",
                        help="the operator's web control desk too (http://127.0.0.1:8090/)")
    parser.add_argument("--desk-port", type=int, default=None,
                        help="the desk's TCP port (default: config/control_desk.yaml)")
    parser.add_argument("--exit-on-failure", action="store_true",
                        help="stop the whole graph when one node ends by itself")
    opts = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, _interrupt)
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    recorder = ({"output_dir": str(Path(opts.record).resolve()), "prefix": "graph"}
                if opts.record else None)
    try:
        desk = None
        if opts.desk or opts.desk_port is not None:
            desk = {} if opts.desk_port is None else {"desk.port": opts.desk_port}
        specs = graph_nodes(opts.lockstep, opts.composed, opts.virtual_rig, opts.controller,
                            recorder_params=recorder, desk_params=desk, paced=opts.paced,
                            side=opts.side)
    except GraphError as exc:
        print(f"graph: {exc}", file=sys.stderr, flush=True)
        return 2
    print(f"graph: {', '.join(s.executable for s in specs)}; "
          f"{('paced lockstep' if opts.paced else 'lockstep') if opts.lockstep else 'real time'}; "
          f"{'' if opts.side == 'all' else opts.side + ' side; '}"
          f"discovery {env['ROS_AUTOMATIC_DISCOVERY_RANGE']}; "
          f"ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0')}; Ctrl-C stops all", flush=True)
    code = 0
    group = ProcessGroup(env=env)
    try:
        for spec in specs:
            start_node(group, spec)
        reported: set[str] = set()
        while True:
            for node in group.nodes:
                if node.name not in reported and not node.running():
                    reported.add(node.name)
                    print(f"graph: {node.name} ended with exit code {node.returncode}",
                          file=sys.stderr, flush=True)
                    if opts.exit_on_failure:
                        code = 1
                        raise KeyboardInterrupt
            if len(reported) == len(group.nodes):
                code = 1
                break
            time.sleep(0.2)
    except LaunchError as exc:
        print(f"graph: {exc}", file=sys.stderr, flush=True)
        code = 2
    except KeyboardInterrupt:
        pass
    finally:
        codes = group.stop_all()
        print("graph: stopped (" + ", ".join(f"{k} {v}" for k, v in codes.items()) + ")", flush=True)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
