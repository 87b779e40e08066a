"""The main job: the whole graph on the simulated rig, each node in its own process.

    ros2 run hyd_backstepping main_job [--lockstep] [--plots DIR] [--side control]

Starts the recorder (the run goes into a bag in log/bags/), the simulator, the selector, the
reference node and the backstepping controller as separate processes,
runs the controller's test set (config/trajectories.yaml: test_set) from rest at each trajectory's
start under the 50 bar load, and prints per trajectory the max and RMS position error (true
position minus reference) and max |u|, with a PNG plot of each run. Real time at 1 kHz by
default, as a rig runs (the loop's processes raise themselves to SCHED_FIFO on a core of their
own, config/realtime.yaml); `--lockstep` for the deterministic figures. `--retries N` (default 0)
repeats a run cut by a watchdog or sample-timeout all-stop, or one with controller faults, up to
N times, each listed in the summary. Stops every process it started, also on Ctrl-C or SIGTERM.
`--side control`: the control PC's part only (controller, reference, recorder), against a rig
side started on the rig PC (`ros2 run hyd_backstepping graph --side rig`, README "Two machines").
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
from hyd_msgs_util.launcher import LaunchError, ProcessGroup, param_args
from hyd_msgs_util.node_main import default_discovery_to_localhost
from hyd_msgs_util.rig_limits import VALVE_VOLTAGE_MAX_V

from hyd_backstepping.experiments.session import RigSession
from hyd_backstepping.experiments.errors import AllStopDuringRun, SessionError
from hyd_backstepping.experiments.plots import plot_result
from hyd_backstepping.experiments.acceptance import LOAD_PRESSURE, REQUIREMENT
from hyd_backstepping.graph.start import add_graph_arguments, start_graph
from hyd_backstepping.reference.trajectories import load_trajectory_file

def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _run_with_retries(session: RigSession, traj, retries: int, trips: list):
    """Run `traj`; a run cut by a timing all-stop (a watchdog, the sample timeout), or one with
    controller faults, is noted in `trips` and run again, up to `retries` times (an operator on a
    rig PC without real-time rights, where the 1 kHz processes can stall past the 50 ms
    watchdog, may want that). Any other all-stop, or one too many, ends the job."""
    repeated = 0
    reset: tuple = ()
    while True:
        try:
            r = session.run_trajectory(traj, reset=reset)
            if r.faults == 0 or repeated == retries:
                return r
            # the controller answered samples with 0 V (a reference or sample late: the same
            # stalls): not a measurement of the controller
            what = f"{r.faults} controller faults (0 V answers)"
        except AllStopDuringRun as exc:
            if not exc.timing or repeated == retries:
                raise
            what = f"cut by an all-stop [{exc.code.value}] ({exc.cause}): the rig stopped, fail closed"
            reset = (exc.code,)  # this trip, and only this, is reset before the run again
        repeated += 1
        trips.append((traj.name, what))
        print(f"main job: {traj.name} {what}; reset and run again ({repeated} of {retries})",
              flush=True)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_graph_arguments(parser)
    parser.add_argument("--plots", default="log/main_job",
                        help="directory for the tracking plots (PNG)")
    parser.add_argument("--trajectories", nargs="*", help="run these instead of the test set")
    parser.add_argument("--quiet", action="store_true", help="do not echo the nodes' output")
    parser.add_argument("--bags", default="log/bags",
                        help="the run is recorded here (hyd_msgs_util recorder); '' = no recording")
    parser.add_argument("--retries", type=int, default=0,
                        help="run a trajectory again after an all-stop by a watchdog or the sample "
                             "timeout, or after controller faults, up to this often (default 0: "
                             "every run counts)")
    return parser


def _options(argv: Optional[Sequence[str]]) -> argparse.Namespace:
    """The parsed command line; a job runs on the control side, never on the rig side alone
    (SystemExit 2 with the reason, as argparse does)."""
    parser = _parser()
    opts = parser.parse_args(argv)
    if opts.side == "rig":
        parser.error("--side rig: the job runs the experiments, on the control side; start the "
                     "rig side with `ros2 run hyd_backstepping graph --side rig`")
    return opts


def _banner(opts: argparse.Namespace, env: dict) -> str:
    """What the job runs, as its first line says."""
    plant = "virtual rig over Modbus + I/O bridge" if opts.virtual_rig else "simulator"
    return (f"main job: {plant} + selector + reference + backstepping controller "
            f"({'one process' if opts.composed else 'separate processes'}), "
            f"{'lockstep' if opts.lockstep else 'real time at 1 kHz'}, 50 bar load; "
            f"{'control side only (the rig side on another machine); ' if opts.side == 'control' else ''}"
            f"ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0')}")


def _start_recorder(group: ProcessGroup, bags: str):
    """The recorder, first, so that it has matched the graph's publishers before the runs start."""
    recorder = group.start("hyd_msgs_util", "recorder",
                           param_args({"output_dir": str(Path(bags).resolve()), "prefix": "main_job"}))
    if not recorder.wait_for_output("recording", 30.0):
        raise SessionError(f"the recorder did not start: {recorder.output()[-500:]}")
    return recorder


def _print_summary(results: list, trips: list, resets: list, plots: Path) -> bool:
    """The test set's figures; True if every run met the requirement."""
    print("\nmain job: test set, true position minus reference, 50 bar load")
    for r in results:
        verdict = "ok" if r.max_error < REQUIREMENT and r.max_u <= VALVE_VOLTAGE_MAX_V else "FAILS 0.1 mm"
        print(f"  {r.line()}  {verdict}")
    print(f"  plots: {plots}/")
    if trips:
        print(f"  runs repeated (timing all-stop or controller faults): {len(trips)}")
        for name, what in trips:
            print(f"    {name}: {what}")
    print(f"  all-stops reset by the job: {len(resets)}"
          + "".join(f"\n    [{code.value}] {cause}" for code, cause in resets))
    return all(r.max_error < REQUIREMENT for r in results)


def main(argv: Optional[Sequence[str]] = None) -> int:
    opts = _options(argv)
    retries = opts.retries
    signal.signal(signal.SIGTERM, _interrupt)

    trajectories = load_trajectory_file(config_path("trajectories.yaml"))
    names = opts.trajectories or load_yaml(config_path("trajectories.yaml"))["test_set"]
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    plots = Path(opts.plots)
    plots.mkdir(parents=True, exist_ok=True)
    print(_banner(opts, env), flush=True)
    results = []
    trips: list[tuple[str, str]] = []
    code = 0
    default_discovery_to_localhost()  # this process joins the graph too
    rclpy.init()
    session = None
    try:
        with ProcessGroup(env=env, echo=None if opts.quiet else sys.stdout) as group:
            recorder = _start_recorder(group, opts.bags) if opts.bags else None
            start_graph(group, opts.lockstep, opts.composed, opts.virtual_rig, paced=opts.paced,
                        side=opts.side)
            session = RigSession("main_job")
            session.wait_for_graph()
            if recorder is not None:
                session.wait_for_recorder([contract.SAMPLE_BATCH.name,
                                           contract.PUMP_VOLTAGE_BATCH.name])
            session.prepare_rig(LOAD_PRESSURE)
            for name in names:
                traj = trajectories[name]
                print(f"main job: {name}: {traj.duration:g} s from {traj.start * 1e3:.1f} mm", flush=True)
                r = _run_with_retries(session, traj, retries, trips)
                results.append(r)
                plot_result(r, plots / f"{name}.png")
                print(f"main job: {r.line()}", flush=True)
                for node in group.nodes:
                    if not node.running():
                        raise SessionError(f"{node.name} exited with code {node.returncode}")
            session.idle()   # the rig left in mode 2 at 0 V: stopping the graph trips nothing
            if recorder is not None:
                recorder.stop()   # SIGINT: the bag is closed and its metadata written
                bag = next((line.split("in ", 1)[1] for line in recorder.output().splitlines()
                            if "bag closed:" in line), "")
                print(f"main job: recorded: {bag}  (analyse: ros2 run hyd_msgs_util hyd_bag "
                      f"tracking <bag>)", flush=True)
    except (LaunchError, SessionError) as exc:
        print(f"main job: {exc}", file=sys.stderr, flush=True)
        code = 2
    except KeyboardInterrupt:
        print("main job: interrupted; all nodes stopped", flush=True)
        code = 130
    finally:
        if session is not None:
            session.close()
        rclpy.try_shutdown()
    if results:
        resets = session.resets if session is not None else []
        if not _print_summary(results, trips, resets, plots):
            code = code or 1
    print("main job: done" if code == 0 else f"main job: FAILED ({code})", flush=True)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
