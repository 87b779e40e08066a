"""The identification job: relay identification over the stroke, then the Ziegler-Nichols PID and
the backstepping controller on the same test set, compared.

    ros2 run hyd_backstepping baseline_job [--lockstep] [--out log/baseline] [--kind PID]

1. simulator, selector and the relay identification node: the sweep (config/identification.yaml),
   its result and plot in OUT/identification/;
2. the identification node replaced by the reference node and the PID controller, tuned from that
   result (tuning.kind, tuning.position = the middle of the stroke): the test set;
3. the PID replaced by the backstepping controller: the test set again;
then a table of both controllers' max / RMS errors per trajectory, and the tracking plots in OUT/.
Each controller is exchanged with the selector in mode 2 (idle: no controller watchdog), so the
exchange trips nothing and the next session finds the selector idle, as a fresh graph.
Every process it starts is stopped, also on Ctrl-C or SIGTERM.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path
from typing import Optional, Sequence

import rclpy

from hyd_msgs_util import contract
from hyd_msgs_util.config_files import config_path, load_yaml
from hyd_msgs_util.launcher import LaunchError, ProcessGroup
from hyd_msgs_util.node_main import default_discovery_to_localhost

from hyd_backstepping.experiments.identification_run import run_identification
from hyd_backstepping.experiments.session import CONTROLLER_NODE, RigSession
from hyd_backstepping.experiments.errors import SessionError
from hyd_backstepping.experiments.plots import plot_result
from hyd_backstepping.experiments.acceptance import LOAD_PRESSURE, REQUIREMENT
from hyd_backstepping.graph.start import start_controller, start_graph
from hyd_backstepping.reference.trajectories import load_trajectory_file


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _run_set(group, lockstep, controller, params, node_name, names, trajectories, plots, label):
    proc = start_controller(group, lockstep, controller, params)
    session = RigSession(f"baseline_{controller}", controller=node_name)
    results = []
    try:
        session.wait_for_graph()
        session.prepare_rig(LOAD_PRESSURE)
        for name in names:
            r = session.run_trajectory(trajectories[name])
            plot_result(r, plots / f"{label}-{name}.png")
            print(f"baseline job: {label}: {r.line()}", flush=True)
            results.append(r)
        session.idle()   # mode 2 before the controller goes: no watchdog trip, nothing to reset
    finally:
        session.close()
        proc.stop()
    return results


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lockstep", action="store_true",
                        help="simulator advances one period per command (faster than real time)")
    parser.add_argument("--out", default="log/baseline", help="results and plots go here")
    parser.add_argument("--kind", default="PID", choices=("P", "PI", "PD", "PID"),
                        help="Ziegler-Nichols controller type (seed 004 Table 2)")
    parser.add_argument("--quiet", action="store_true", help="do not echo the nodes' output")
    return parser


def _identify(group: ProcessGroup, lockstep: bool, out: Path) -> dict:
    """The relay identification sweep on a graph with the identification node; its result
    (SessionError unless it is done). The identification node is stopped after it."""
    start_graph(group, lockstep, controller="identification",
                controller_params={"output_dir": str(out / "identification")})
    session = RigSession("baseline_identification")
    try:
        session.wait_for_nodes([contract.SIMULATOR_NODE, contract.SELECTOR_NODE,
                                contract.IDENTIFICATION_NODE])
        session.wait_until_the_selector_hears(contract.IDENTIFICATION_NODE)   # before mode 1
        session.prepare_rig(LOAD_PRESSURE)
        result = run_identification(
            session, progress=lambda text: print(f"baseline job: identification: {text}", flush=True))
        session.idle()   # mode 2 before the relay node is replaced
    finally:
        session.close()
    if result["state"] != "done":
        raise SessionError(f"identification {result['state']}: {result['reason']}")
    print(f"baseline job: identification done in {result['rig_time_s']:.1f} s rig time: "
          f"{out / 'identification' / 'result.yaml'} and result.png", flush=True)
    for node in list(group.nodes):
        if node.executable == "identification":
            node.stop()
    return result


def _print_table(table: dict[str, list], names: Sequence[str], out: Path) -> None:
    print("\nbaseline job: max |e| / RMS e [um], true position minus reference, 50 bar load")
    print(f"  {'trajectory':<16}" + "".join(f"{k:>24}" for k in table))
    for i, name in enumerate(names):
        cells = []
        for rs in table.values():
            cells.append(f"{rs[i].max_error * 1e6:9.1f} / {rs[i].rms_error * 1e6:6.1f}"
                         f"{'  ' if rs[i].max_error < REQUIREMENT else ' !'}"
                         if i < len(rs) else "")
        print(f"  {name:<16}" + "".join(f"{c:>24}" for c in cells))
    print(f"  plots: {out}/  (! = above 0.1 mm)")


def main(argv: Optional[Sequence[str]] = None) -> int:
    opts = _parser().parse_args(argv)
    signal.signal(signal.SIGTERM, _interrupt)
    out = Path(opts.out).resolve()
    (out / "identification").mkdir(parents=True, exist_ok=True)
    trajectories = load_trajectory_file(config_path("trajectories.yaml"))
    names = load_yaml(config_path("trajectories.yaml"))["test_set"]
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    mode = "lockstep" if opts.lockstep else "real time at 1 kHz"
    print(f"baseline job: relay identification, then Z-N {opts.kind} and backstepping on the test "
          f"set; simulator, {mode}, 50 bar load; ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0')}",
          flush=True)
    code = 0
    default_discovery_to_localhost()  # this process joins the graph too
    rclpy.init()
    table: dict[str, list] = {}
    try:
        with ProcessGroup(env=env, echo=None if opts.quiet else sys.stdout) as group:
            result = _identify(group, opts.lockstep, out)
            group.start("hyd_backstepping", "reference",
                        ["-p", f"use_sim_time:={'true' if opts.lockstep else 'false'}"])
            positions = [p["position_m"] for p in result["positions"]]
            middle = positions[len(positions) // 2]
            table[f"Z-N {opts.kind}"] = _run_set(
                group, opts.lockstep, "pid",
                {"tuning.file": str(out / "identification" / "result.yaml"),
                 "tuning.kind": opts.kind, "tuning.position": middle},
                contract.PID_NODE, names, trajectories, out, f"zn-{opts.kind.lower()}")
            table["backstepping"] = _run_set(group, opts.lockstep, "backstepping", None,
                                             CONTROLLER_NODE, names, trajectories, out,
                                             "backstepping")
    except (LaunchError, SessionError) as exc:
        print(f"baseline job: {exc}", file=sys.stderr, flush=True)
        code = 2
    except KeyboardInterrupt:
        print("baseline job: interrupted; all nodes stopped", flush=True)
        code = 130
    finally:
        rclpy.try_shutdown()
    if table:
        _print_table(table, names, out)
    print("baseline job: done" if code == 0 else f"baseline job: FAILED ({code})", flush=True)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
