#!/usr/bin/env python3
"""Benchmark of the closed loop. Prints figures; asserts nothing.

    test/bench/run.sh bench_control_loop.py [--seconds 10] [--short] [--skip-tracking] [--skip-latency]

1. Tracking of the test set (true position - reference, 50 bar load) in lockstep with separate
   processes, in real time at 1 kHz with separate processes and the recorder on (as the main
   job runs it), and in real time composed (one process) -- max / RMS error, max |u|, faults,
   wall time -- with the CPU share of every process of the graph while the test set runs.
2. Loop latency in real time at 1 kHz: a probe (at the loop's priority, on the CPU the loop
   leaves free) sees every sample and every command that answers one. From the sample's stamp
   and from the sample's arrival at the probe to the arrival of its answer: median, p99, and
   unanswered samples -- for the graph (simulator, selector, reference, controller in mode 1)
   against two bare rclpy set-ups of the same message types in the same run, scheduled as the
   loop (config/realtime.yaml): the 2-process ping-pong (ping publishes the 8-channel sample
   at 1 kHz, pong answers it) and the bare loop, the graph's message pattern without its work
   (a 'rig' publishes the sample to a 'controller' and a 'selector', the controller answers the
   selector, the selector the rig: 3 publishes and 4 deliveries per period). Both executors
   with the full run, the events executor (the default) with --short.
`--short` (the default test run): poly-10mm-2s in real time only, 1 s of latency against the bare
loop only, the graph's measured on the tracking run's (with the recorder): the script works.
"""
from __future__ import annotations

import argparse
import faulthandler
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from bench_rt import cpu_seconds, cpu_shares, raise_beside_the_loop, raise_like_the_loop, shares_line

SAMPLE_T, CONTROL_T, COMMAND_T = "/bench/sample", "/bench/control", "/bench/command"
LOOP_NODES = ("simulator", "selector", "controller", "composed")


# ----------------------------------------------------------------------------- bare processes
def bare(role: str) -> int:
    """One bare process, scheduled like the loop's nodes once up: `ping` (the rig: a 1 kHz timer
    publishing a sample-size JointState stamped now; in the bare loop it also takes the
    selector's command, as the simulator does), `pong` (answers each sample), `controller`
    (answers each sample on the control topic), `selector` (takes the sample and the control
    command, sends the command). Pre-serialized JointStates, as the loop sends them."""
    import rclpy
    from sensor_msgs.msg import JointState

    from hyd_msgs_util import cdr, contract
    from hyd_msgs_util.node_main import init_with_signal_stop, make_executor, spin_until_shutdown
    from hyd_msgs_util.sample import SAMPLE_CHANNELS

    init_with_signal_stop()
    node = rclpy.create_node(f"bench_{role}")
    values = [0.25, 52e5, 2e5, 50e5, 0.001, 0.0, 0.0, 0.37]
    pump = (contract.PUMP_CHANNEL,)

    def sub(topic, cb, qos):
        node.create_subscription(JointState, topic, cb, qos, raw=True)
    if role == "ping":
        pub = node.create_publisher(JointState, SAMPLE_T, contract.SAMPLE.qos)
        clock = node.get_clock()
        node.create_timer(0.001, lambda: pub.publish(
            cdr.encode_joint_state(clock.now().nanoseconds, SAMPLE_CHANNELS, values)))
        sub(COMMAND_T, lambda d: cdr.decode_joint_state(d), contract.PUMP_VOLTAGE.qos)
    elif role in ("pong", "controller"):
        pub = node.create_publisher(JointState, COMMAND_T if role == "pong" else CONTROL_T,
                                    contract.PUMP_VOLTAGE.qos)
        sub(SAMPLE_T, lambda d: pub.publish(cdr.encode_joint_state(
            cdr.decode_joint_state(d)[0], pump, (1.0,))), contract.NEWEST_SAMPLE_QOS)
    elif role == "selector":
        pub = node.create_publisher(JointState, COMMAND_T, contract.PUMP_VOLTAGE.qos)
        sub(SAMPLE_T, lambda d: cdr.decode_joint_state(d), contract.SAMPLE.qos)
        sub(CONTROL_T, lambda d: pub.publish(cdr.encode_joint_state(
            cdr.decode_joint_state(d)[0], pump, (1.0,))), contract.CONTROL_COMMAND.qos)
    ex = make_executor()
    ex.add_node(node)
    # each on its loop node's core: the rig's (ping) on its own, the chain's on the other
    as_node = {"ping": "plant_sim", "selector": "selector"}.get(role, "backstepping_controller")
    spin_until_shutdown(ex, when_up=lambda: raise_like_the_loop(as_node))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def probe(sample_topic: str, command_topic: str, seconds: float, warm_up: float) -> int:
    """Every sample's stamp and arrival, every command's stamp and arrival [ns, system clock],
    for `seconds` after `warm_up` seconds from the first sample and command heard; JSON on
    stdout."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from hyd_msgs_util import cdr
    from hyd_msgs_util.node_main import make_executor
    # A hang says where it is: every thread's stack on stderr and exit, before the parent's
    # timeout (seconds + 60: discovery <= 20 s, the runs, the teardown) loses the output -- once
    # this probe hung past it in CI, with nothing said.
    faulthandler.dump_traceback_later(20.0 + warm_up + seconds + 15.0, exit=True)
    print(raise_beside_the_loop(), file=sys.stderr, flush=True)
    rclpy.init()
    node = rclpy.create_node("bench_probe")
    samples: list[tuple[int, int]] = []
    commands: dict[int, int] = {}
    on = [False]

    def on_sample(d):
        if on[0]:
            samples.append((cdr.decode_joint_state(d)[0], time.time_ns()))

    def on_command(d):
        if on[0]:
            commands.setdefault(cdr.decode_joint_state(d)[0], time.time_ns())
    # deep queues: the probe must not count its own queue's drops as the loop's
    node.create_subscription(JointState, sample_topic, on_sample,
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT), raw=True)
    node.create_subscription(JointState, command_topic, on_command,   # the loop's commands: best effort
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT), raw=True)
    ex = make_executor()
    ex.add_node(node)
    heard = [0, 0]   # samples, commands before recording: discovery takes a second or two
    node.create_subscription(JointState, sample_topic, lambda d: heard.__setitem__(0, 1),
                             QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT), raw=True)
    node.create_subscription(JointState, command_topic, lambda d: heard.__setitem__(1, 1),
                             QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT), raw=True)
    give_up = time.monotonic() + 20.0
    while not all(heard) and time.monotonic() < give_up:
        ex.spin_once(timeout_sec=0.05)
    for duration, record in ((warm_up, False), (seconds, True)):
        on[0] = record
        end = time.monotonic() + duration
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
    on[0] = False
    node.destroy_node()
    rclpy.try_shutdown()
    print(json.dumps({"samples": samples, "commands": commands}))
    return 0


# ----------------------------------------------------------------------------- measuring
class NothingHeard(RuntimeError):
    """The probe heard no sample or no answer: the set-up did not run."""


def run_probe(sample_topic: str, command_topic: str, seconds: float, env) -> dict:
    warm_up = 2.0 if seconds >= 5.0 else 0.5   # a short run only checks that it works
    out = subprocess.run([sys.executable, __file__, "--probe", sample_topic, command_topic,
                          str(seconds), str(warm_up)], env=env, capture_output=True, text=True,
                         timeout=seconds + 60)
    if out.returncode != 0:
        raise SystemExit(f"probe failed (exit {out.returncode}): {out.stderr[-6000:]}")
    got = json.loads(out.stdout)
    if not got["samples"] or not got["commands"]:
        raise NothingHeard(f"the probe heard {len(got['samples'])} samples on {sample_topic} and "
                         f"{len(got['commands'])} commands on {command_topic}: nothing to measure")
    return got


def latency_figures(got: dict) -> dict:
    """From stamp and from the sample's arrival at the probe: median and p99 [ms]; unanswered."""
    samples = np.array(got["samples"], dtype=np.int64).reshape(-1, 2)
    answer = {int(k): v for k, v in got["commands"].items()}
    # the last 50 ms of samples may be answered after the probe stopped listening
    if len(samples):
        samples = samples[samples[:, 0] < samples[:, 0].max() - 50_000_000]
    t_ans = np.array([answer.get(int(s), -1) for s in samples[:, 0]], dtype=np.int64)
    ok = t_ans >= 0
    from_stamp = (t_ans[ok] - samples[ok, 0]) / 1e6
    from_arrival = (t_ans[ok] - samples[ok, 1]) / 1e6
    return {"n": int(len(samples)), "unanswered": int(np.sum(~ok)),
            "stamp_p50": float(np.median(from_stamp)) if ok.any() else float("nan"),
            "stamp_p99": float(np.percentile(from_stamp, 99)) if ok.any() else float("nan"),
            "arrival_p50": float(np.median(from_arrival)) if ok.any() else float("nan"),
            "arrival_p99": float(np.percentile(from_arrival, 99)) if ok.any() else float("nan")}


def bare_setup(roles, seconds: float, env) -> tuple[dict, dict]:
    procs = {r: subprocess.Popen([sys.executable, __file__, "--bare", r], env=env,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for r in roles}
    try:
        time.sleep(1.5)
        c0 = {r: cpu_seconds(p.pid) for r, p in procs.items()}
        t0 = time.monotonic()
        got = run_probe(SAMPLE_T, COMMAND_T, seconds, env)
        shares = cpu_shares(c0, {r: cpu_seconds(p.pid) for r, p in procs.items()},
                            time.monotonic() - t0)
    finally:
        for p in procs.values():
            p.send_signal(2)
            p.wait(10)
    return latency_figures(got), shares


def graph_setup(seconds: float, env) -> tuple[dict, dict]:
    import rclpy

    from hyd_backstepping.experiments.session import RigSession
    from hyd_backstepping.graph.spec import graph_nodes
    from hyd_backstepping.experiments.acceptance import LOAD_PRESSURE
    from hyd_backstepping.graph.start import start_node
    from hyd_msgs_util.launcher import ProcessGroup
    rclpy.init()
    try:
        with ProcessGroup(env=env, echo=None) as g:
            for spec in graph_nodes(lockstep=False):
                start_node(g, spec)
            s = RigSession("bench_latency")
            s.wait_for_graph()
            s.prepare_rig(LOAD_PRESSURE)   # mode 1: the controller's commands go through
            s._pause(1.0)
            fig, shares = graph_latency(g, s, seconds, env)
            s.close()
    finally:
        rclpy.try_shutdown()
    return fig, shares


def graph_latency(g, s, seconds: float, env) -> tuple[dict, dict]:
    """Latency figures and CPU shares of the graph in ProcessGroup `g`, up and in mode 1 (its
    session `s`), measured by the probe for `seconds`."""
    from hyd_msgs_util import contract
    c0 = {n.name: cpu_seconds(n.proc.pid) for n in g.nodes}
    t0 = time.monotonic()
    got = run_probe(contract.SAMPLE.name, contract.PUMP_VOLTAGE.name, seconds, env)
    shares = cpu_shares(c0, {n.name: cpu_seconds(n.proc.pid) for n in g.nodes},
                        time.monotonic() - t0)
    fig = latency_figures(got)
    fig["all_stop"] = s.safety.get("stopped") == "True"
    return fig, shares


def run_latency(seconds: float, executors, full: bool, graph=None) -> None:
    """`graph`: (figures, shares) already measured on the tracking run's graph (--short: one
    graph start less), else the graph is started for it."""
    for executor in executors:
        env = dict(os.environ, HYD_RIG_EXECUTOR=executor)
        try:
            rows = [("bare ping-pong (2 procs)", *bare_setup(("ping", "pong"), seconds, env))] if full else []
            rows += [("bare loop (3 procs)", *bare_setup(("ping", "controller", "selector"), seconds, env)),
                     ("the graph (4 procs)", *graph_setup(seconds, env)) if graph is None else
                     ("the graph (+ recorder)", *graph)]
        except NothingHeard as exc:
            if executor == executors[0]:
                raise   # the default executor must measure
            print(f"  executor {executor}: nothing measured -- {exc}")
            continue
        print(f"  executor {executor}:")
        for label, f, shares in rows:
            print(f"    {label:<25} from stamp p50 {f['stamp_p50']:.3f} p99 {f['stamp_p99']:.3f} ms; "
                  f"from arrival p50 {f['arrival_p50']:.3f} p99 {f['arrival_p99']:.3f} ms; "
                  f"unanswered {f['unanswered']} of {f['n']} ({100.0 * f['unanswered'] / max(f['n'], 1):.2f} %)"
                  + ("  ALL-STOP during the run" if f.get("all_stop") else ""))
            print(f"      CPU: {shares_line(shares)}")
        g = rows[-1][1]
        for label, f, _ in rows[:-1]:
            print(f"    => graph / {label}: p99 ratio from stamp {g['stamp_p99'] / f['stamp_p99']:.2f}, "
                  f"from arrival {g['arrival_p99'] / f['arrival_p99']:.2f} (goal <= 1.2)")


def run_tracking(names, full: bool, latency_s: float = 0.0):
    """The tracking runs; with `latency_s`, the loop latency measured on the real-time graph
    after them -- (figures, shares) -- else None."""
    import rclpy

    from hyd_backstepping.experiments.session import RigSession
    from hyd_backstepping.experiments.acceptance import LOAD_PRESSURE
    from hyd_backstepping.graph.start import start_graph
    from hyd_backstepping.reference.trajectories import load_trajectory_file
    from hyd_msgs_util import contract
    from hyd_msgs_util.config_files import config_path
    from hyd_msgs_util.launcher import ProcessGroup, param_args
    trajectories = load_trajectory_file(config_path("trajectories.yaml"))
    variants = [("real time 1 kHz, separate processes, recorder on", False, False, True)]
    if full:   # (lockstep runs the same code with one flag: the test suite has it, test_control_dds)
        variants = [("lockstep, separate processes", True, False, False), *variants,
                    ("real time 1 kHz, composed (one process)", False, True, False)]
    latency = None
    for label, lockstep, composed, record in variants:
        print(f"  {label}:")
        rclpy.init()
        with ProcessGroup(env=dict(os.environ), echo=None) as g, \
                tempfile.TemporaryDirectory() as bags:
            if record:
                rec = g.start("hyd_msgs_util", "recorder",
                              param_args({"output_dir": bags, "prefix": "bench"}))
                rec.wait_for_output("recording", 30.0)
            start_graph(g, lockstep, composed)
            s = RigSession("bench_session")
            s.wait_for_graph()
            if record:
                s.wait_for_recorder([contract.SAMPLE_BATCH.name])
            s.prepare_rig(LOAD_PRESSURE)
            rig = wall = 0.0
            c0, t0 = {n.name: cpu_seconds(n.proc.pid) for n in g.nodes}, time.monotonic()
            for n in names:
                r = s.run_trajectory(trajectories[n])
                rig += r.t[-1]
                wall += r.wall_s
                print(f"    {r.line()}", flush=True)
            shares = cpu_shares(c0, {n.name: cpu_seconds(n.proc.pid) for n in g.nodes},
                                time.monotonic() - t0)
            if latency_s and not lockstep and not composed:
                latency = graph_latency(g, s, latency_s, dict(os.environ))
            s.close()
        rclpy.try_shutdown()
        print(f"    rig time / wall time (incl. resets and starts): {rig / wall:.2f}")
        print(f"    CPU while the runs ran: {shares_line(shares, LOOP_NODES)}")
    return latency


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="latency: seconds per set-up")
    ap.add_argument("--short", action="store_true", help="poly-10mm-2s, 1 s latency: does it work")
    ap.add_argument("--skip-tracking", action="store_true")
    ap.add_argument("--skip-latency", action="store_true")
    ap.add_argument("--bare", help=argparse.SUPPRESS)
    ap.add_argument("--probe", nargs=4, help=argparse.SUPPRESS)
    opts = ap.parse_args()
    if opts.bare:
        return bare(opts.bare)
    if opts.probe:
        return probe(opts.probe[0], opts.probe[1], float(opts.probe[2]), float(opts.probe[3]))
    from hyd_msgs_util.config_files import config_path, load_yaml
    names = (["poly-10mm-2s"] if opts.short
             else load_yaml(config_path("trajectories.yaml"))["test_set"])
    print(f"hyd-rig control loop benchmark ({time.strftime('%Y-%m-%d %H:%M')}, {os.cpu_count()} cores)")
    seconds = 1.0 if opts.short else opts.seconds
    graph = None
    if not opts.skip_tracking:
        print("1. tracking (true position - reference), 50 bar load:")
        # --short: the latency of the tracking run's graph, not of one started for it
        graph = run_tracking(names, full=not opts.short,
                             latency_s=seconds if opts.short and not opts.skip_latency else 0.0)
    if not opts.skip_latency:
        print(f"2. loop latency, real time 1 kHz, {seconds:g} s each, sample -> answer at the probe:")
        run_latency(seconds, ("events",) if opts.short else ("events", "single"), not opts.short,
                    graph)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
