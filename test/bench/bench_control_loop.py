#!/usr/bin/env python3
"""Benchmark of the closed loop (issue 3). Prints figures; asserts nothing.

    test/bench/run.sh bench_control_loop.py [--seconds 10] [--skip-tracking]

1. Tracking of the test set: lockstep with separate processes, real time with separate processes
   at 1 kHz, and real time composed (one process) -- max / RMS error, max |u|, faults, wall time;
   the lockstep real-time factor (rig seconds per wall second).
2. Loop latency in real time at 1 kHz, from a sample's stamp to the receipt (in another process)
   of the command that answers it: median, p99, and missed periods (no answer within one period,
   or none at all) -- against a bare rclpy ping-pong of the same message types between two
   processes in the same run (one publishes an 8-channel JointState at 1 kHz, the other answers
   each with a 1-channel JointState of the same stamp), as a ratio. For both executors.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np

SAMPLE_NAMES = ["x_c", "p_A", "p_B", "p_L", "alpha", "end_left", "end_right", "x_raw"]


# ----------------------------------------------------------------------------- ping-pong baseline
def ping() -> int:
    """1 kHz timer: publish an 8-channel JointState stamped now (the 'sample')."""
    import rclpy
    from sensor_msgs.msg import JointState

    from hyd_msgs_util import contract
    from hyd_msgs_util.node_main import init_with_signal_stop, make_executor, spin_until_shutdown
    init_with_signal_stop()
    node = rclpy.create_node("bench_ping")
    pub = node.create_publisher(JointState, "/bench/sample", contract.SAMPLE.qos)

    def tick():
        m = JointState()
        m.header.stamp = node.get_clock().now().to_msg()
        m.name = SAMPLE_NAMES
        m.position = [0.25, 52e5, 2e5, 50e5, 0.001, 0.0, 0.0, 0.37]
        pub.publish(m)
    node.create_timer(0.001, tick)
    ex = make_executor()
    ex.add_node(node)
    spin_until_shutdown(ex)
    rclpy.try_shutdown()
    return 0


def pong() -> int:
    """Answer each 'sample' at once with a 1-channel JointState of the same stamp."""
    import rclpy
    from sensor_msgs.msg import JointState

    from hyd_msgs_util import contract
    from hyd_msgs_util.node_main import init_with_signal_stop, make_executor, spin_until_shutdown
    init_with_signal_stop()
    node = rclpy.create_node("bench_pong")
    pub = node.create_publisher(JointState, "/bench/command", contract.PUMP_VOLTAGE.qos)

    def on_sample(m):
        r = JointState()
        r.header.stamp = m.header.stamp
        r.name = ["u_pump"]
        r.position = [1.0]
        pub.publish(r)
    node.create_subscription(JointState, "/bench/sample", on_sample, contract.SAMPLE.qos)
    ex = make_executor()
    ex.add_node(node)
    spin_until_shutdown(ex)
    rclpy.try_shutdown()
    return 0


def collect(sample_topic: str, command_topic: str, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """(stamps of samples seen, receipt time - stamp of each command) [ns], after a 2 s warm-up."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from hyd_msgs_util import messages
    from hyd_msgs_util.node_main import make_executor
    rclpy.init()
    node = rclpy.create_node("bench_probe")
    clock = node.get_clock()
    samples: list[int] = []
    latency: dict[int, int] = {}
    on = [False]

    def on_sample(m):
        if on[0]:
            samples.append(messages.ns_from_time(m.header.stamp))

    def on_cmd(m):
        if on[0]:
            s = messages.ns_from_time(m.header.stamp)
            latency.setdefault(s, clock.now().nanoseconds - s)
    deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
    node.create_subscription(JointState, sample_topic, on_sample, deep)
    node.create_subscription(JointState, command_topic, on_cmd,
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    ex = make_executor()
    ex.add_node(node)
    end = time.monotonic() + 2.0
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    on[0] = True
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    on[0] = False
    node.destroy_node()
    rclpy.try_shutdown()
    stamps = np.array(sorted(samples), dtype=np.int64)
    lat = np.array([latency.get(s, -1) for s in stamps], dtype=np.int64)
    return stamps, lat


def latency_figures(lat: np.ndarray) -> tuple[float, float, int, int]:
    """(median ms, p99 ms, answered late (> 1 period), never answered)."""
    answered = lat[lat >= 0] / 1e6
    return (float(np.median(answered)), float(np.percentile(answered, 99)),
            int(np.sum(answered > 1.0)), int(np.sum(lat < 0)))


def run_latency(seconds: float) -> None:
    from hyd_msgs_util import contract
    from hyd_msgs_util.launcher import ProcessGroup, param_args
    base_env = dict(os.environ)
    for executor in ("events", "single"):
        env = dict(base_env, HYD_RIG_EXECUTOR=executor)
        procs = [subprocess.Popen([sys.executable, __file__, mode], env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                 for mode in ("--ping", "--pong")]
        time.sleep(1.0)
        os.environ["HYD_RIG_EXECUTOR"] = executor
        _, lat_b = collect("/bench/sample", "/bench/command", seconds)
        for p in procs:
            p.send_signal(2)
            p.wait(10)
        loops = {}
        for composed in (False, True):
            with ProcessGroup(env=env, echo=None) as g:
                if composed:
                    g.start("hyd_backstepping", "composed")
                else:
                    g.start("hyd_plant_sim", "simulator", param_args({"publish_ground_truth": False}))
                    g.start("hyd_backstepping", "reference")
                    g.start("hyd_backstepping", "controller", [
                        "-r", f"{contract.CONTROL_COMMAND.name}:={contract.PUMP_VOLTAGE.name}"])
                time.sleep(2.0)
                loops[composed] = collect(contract.SAMPLE.name, contract.PUMP_VOLTAGE.name, seconds)[1]
        b = latency_figures(lat_b)
        print(f"  executor {executor:<6} bare ping-pong       : median {b[0]:.3f} ms, p99 {b[1]:.3f} ms, "
              f"late {b[2]}, unanswered {b[3]} of {len(lat_b)}")
        for composed, lat_g in loops.items():
            gr = latency_figures(lat_g)
            label = "control loop, composed" if composed else "control loop, 3 procs "
            print(f"  executor {executor:<6} {label}: median {gr[0]:.3f} ms, p99 {gr[1]:.3f} ms, "
                  f"late {gr[2]}, unanswered {gr[3]} of {len(lat_g)}   "
                  f"=> p99 ratio {gr[1] / b[1]:.2f} (goal <= 1.2)")


def run_tracking() -> None:
    import rclpy

    from hyd_backstepping.experiment import RigSession
    from hyd_backstepping.main_job import LOAD_PRESSURE, start_graph
    from hyd_backstepping.trajectories import load_trajectory_file
    from hyd_msgs_util.config_files import config_path, load_yaml
    from hyd_msgs_util.launcher import ProcessGroup
        trajectories = load_trajectory_file(config_path("trajectories.yaml"))
    names = load_yaml(config_path("trajectories.yaml"))["test_set"]
    for label, lockstep, composed in (("lockstep, separate processes", True, False),
                                      ("real time 1 kHz, separate processes", False, False),
                                      ("real time 1 kHz, composed (one process)", False, True)):
        print(f"  {label}:")
        rclpy.init()
        with ProcessGroup(env=dict(os.environ), echo=None) as g:
            start_graph(g, lockstep, composed)
            s = RigSession("bench_session")
            s.wait_for_graph()
            s.prepare_rig(LOAD_PRESSURE)
            rig = wall = 0.0
            for n in names:
                r = s.run_trajectory(trajectories[n])
                rig += r.t[-1]
                wall += r.wall_s
                print(f"    {r.line()}")
            s.close()
        rclpy.try_shutdown()
        print(f"    rig time / wall time (incl. resets and starts): {rig / wall:.2f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--skip-tracking", action="store_true")
    ap.add_argument("--skip-latency", action="store_true")
    ap.add_argument("--ping", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--pong", action="store_true", help=argparse.SUPPRESS)
    opts = ap.parse_args()
    if opts.ping:
        return ping()
    if opts.pong:
        return pong()
    print(f"hyd-rig control loop benchmark ({time.strftime('%Y-%m-%d %H:%M')}, {os.cpu_count()} cores)")
    if not opts.skip_tracking:
        print("1. tracking of the test set (true position - reference), 50 bar load:")
        run_tracking()
    if not opts.skip_latency:
        print(f"2. loop latency, real time 1 kHz, {opts.seconds:g} s each, sample stamp -> command receipt:")
        run_latency(opts.seconds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
