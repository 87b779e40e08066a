#!/usr/bin/env python3
"""Benchmark of the plant model and the simulator node (issue 2). Prints figures; asserts nothing.

    test/bench/run.sh bench_plant_sim.py [--node-seconds 10] [--short]

1. Model real-time factor on one core: simulated seconds per CPU second of RigSimulator.step
   (plant + sensors) and of PlantModel.step alone.
2. Speed against scipy solve_ivp (LSODA) at equal accuracy, same run: both against a Radau
   rtol 1e-9 reference on 2 s of a held sine input; LSODA's tolerance is loosened step by step
   and the loosest one that is at least as accurate as the fixed-step model is timed.
3. The simulator node at 1 kHz in real time, as a separate process: achieved mean rate and
   period jitter of the samples as a subscriber receives them, and the latency from the sample
   stamp to its receipt -- against two baselines measured in the same run: a bare Python loop
   sleeping to 1 ms deadlines (the machine's own scheduling noise) and a bare rclpy node
   publishing the same message type from a 1 kHz timer.
Targets (issue 2): real-time factor >= 20; >= 30x faster than LSODA; mean rate within 1 % of
1 kHz with p99 period jitter below 0.5 ms.
"""
from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time

import numpy as np

from hyd_msgs_util.valve_modes import LoadSide, Port, default_mode_table
from hyd_plant_sim.plant_model import IPA, IPB, IPL, IX, PlantModel, Ports, rest_state
from hyd_plant_sim.reference_solution import fixed_step_solution, solve_held_input
from hyd_plant_sim.rig_params import default_rig_params
from hyd_plant_sim.sensors import SensorConfig
from hyd_plant_sim.simulator import InitialConditions, RigSimulator

H = 1e-3
MODE1 = Ports(Port.PUMP, Port.TANK, LoadSide.A)


def sine(k: int) -> float:
    return 6.0 * math.sin(2 * math.pi * 2.0 * k * H)


def real_time_factor(seconds: float = 20.0) -> tuple[float, float]:
    prm = default_rig_params()
    n = int(seconds / H)
    init = InitialConditions(x=0.25, p_l=50e5, p_b=1.98e5, pattern=(1, 0, 0, 0, 0, 0, 1))
    sim = RigSimulator(prm, SensorConfig(), default_mode_table(), init, 1_000_000)
    t0 = time.process_time()
    for k in range(n):
        sim.command_pump(sine(k))
        sim.step()
    with_sensors = seconds / (time.process_time() - t0)
    plant = PlantModel(prm, rest_state(prm, 0.25, 50e5, MODE1), MODE1)
    t0 = time.process_time()
    for k in range(n):
        plant.step(sine(k), H)
    plant_only = seconds / (time.process_time() - t0)
    return with_sensors, plant_only


def best_of(n: int, fn):
    """(result, smallest CPU time of n runs): the usual way to time on a noisy machine."""
    best, out = math.inf, None
    for _ in range(n):
        t0 = time.process_time()
        out = fn()
        best = min(best, time.process_time() - t0)
    return out, best


def errors(sol: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    err = np.abs(sol - ref).max(axis=0)
    return err[IX], max(err[IPA], err[IPB], err[IPL])


def against_lsoda(n: int = 2000, repeats: int = 3) -> None:
    prm = default_rig_params()
    s0 = rest_state(prm, 0.25, 50e5, MODE1)
    ref = solve_held_input(prm, s0, MODE1, sine, H, n, method="Radau", rtol=1e-9)
    ours, t_ours = best_of(repeats, lambda: fixed_step_solution(prm, s0, MODE1, sine, H, n))
    ex, ep = errors(ours, ref)
    print(f"  fixed-step ROS2, h = 1 ms : {t_ours * 1e3:8.1f} ms CPU   "
          f"max error x {ex * 1e6:.3f} um, p {ep / 1e5:.4f} bar")
    chosen = None
    for rtol in (1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 1e-6, 1e-7):  # loosest first
        sol, t = best_of(repeats, lambda: solve_held_input(prm, s0, MODE1, sine, H, n,
                                                           method="LSODA", rtol=rtol))
        lx, lp = errors(sol, ref)
        ok = lx <= ex and lp <= ep
        print(f"  LSODA rtol {rtol:7.0e}         : {t * 1e3:8.1f} ms CPU   "
              f"max error x {lx * 1e6:.3f} um, p {lp / 1e5:.4f} bar  {'<- as accurate' if ok else ''}")
        if ok:
            chosen = t
            break
    if chosen is None:
        print("  LSODA did not reach the fixed-step accuracy in the sweep")
    else:
        print(f"  => fixed-step model is {chosen / t_ours:.0f}x faster than LSODA at equal accuracy "
              f"(target >= 30x)")


def baseline_publisher() -> int:
    """A bare rclpy node: a 1 kHz timer publishing a JointState of the sample's size, stamped now
    -- pre-serialized, on the events executor, raised to real time like the loop's nodes. The
    baseline for the simulator node: what rclpy and this machine give without the model."""
    import rclpy
    from sensor_msgs.msg import JointState

    from bench_rt import raise_like_the_loop
    from hyd_msgs_util import cdr, contract
    from hyd_msgs_util.node_main import init_with_signal_stop, make_executor, spin_until_shutdown
    from hyd_msgs_util.sample import SAMPLE_CHANNELS

    init_with_signal_stop()
    node = rclpy.create_node("bench_baseline")
    pub = node.create_publisher(JointState, contract.SAMPLE.name, contract.SAMPLE.qos)
    zeros = [0.0] * len(SAMPLE_CHANNELS)
    clock = node.get_clock()
    node.create_timer(0.001, lambda: pub.publish(
        cdr.encode_joint_state(clock.now().nanoseconds, SAMPLE_CHANNELS, zeros)))
    ex = make_executor()
    ex.add_node(node)
    print("baseline up", flush=True)
    spin_until_shutdown(ex, when_up=lambda: print(raise_like_the_loop("plant_sim"), flush=True))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def sleep_loop_jitter(seconds: float) -> np.ndarray:
    """|period - 1 ms| of a bare Python loop sleeping to 1 ms deadlines: the machine's own noise."""
    t, nxt = [], time.monotonic()
    end = nxt + seconds
    while nxt < end:
        nxt += 0.001
        d = nxt - time.monotonic()
        if d > 0:
            time.sleep(d)
        t.append(time.monotonic())
    return np.abs(np.diff(t) - 0.001) * 1e3


def receive(seconds: float, warm_up: float = 2.0) -> tuple[np.ndarray, float]:
    """(receipt time, stamp) [ns] of every sample on the sample topic for `seconds`, and the wall time."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from hyd_msgs_util import contract, messages

    rclpy.init()
    node = rclpy.create_node("bench_probe")
    recv: list[tuple[int, int]] = []
    clock = node.get_clock()

    def on_sample(msg):
        recv.append((clock.now().nanoseconds, messages.ns_from_time(msg.header.stamp)))
    # the contract's best-effort QoS, but a deep queue: after a stall of this machine the probe
    # must see every sample the publisher sent, or it would count its own queue's drops
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
    node.create_subscription(JointState, contract.SAMPLE.name, on_sample, qos)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    # discovery and the first samples: `warm_up` from the first one heard (a fixed wait from
    # here heard nothing once in a full run: the publisher's process was still starting)
    give_up, first = time.monotonic() + 20.0, None
    while first is None or time.monotonic() < first + warm_up:
        if first is None and recv:
            first = time.monotonic()
        if first is None and time.monotonic() > give_up:
            raise SystemExit(f"no sample on {contract.SAMPLE.name} within 20 s: the publisher did not come up")
        ex.spin_once(timeout_sec=0.01)
    recv.clear()
    t_start = time.monotonic()
    while time.monotonic() - t_start < seconds:
        ex.spin_once(timeout_sec=0.01)
    wall = time.monotonic() - t_start
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return np.array(recv, dtype=np.int64), wall


def report(label: str, arr: np.ndarray, wall: float) -> float:
    rx, stamps = arr[:, 0], arr[:, 1]
    rate = len(arr) / wall
    ds = np.diff(stamps)
    gaps = int(np.sum(ds > 1_500_000))
    jitter = np.abs(np.diff(rx) - 1_000_000) / 1e6
    lat = (rx - stamps) / 1e6
    p99 = float(np.percentile(jitter, 99))
    print(f"  {label:<10} rate {rate:7.1f} Hz ({(rate / 1000 - 1) * 100:+.2f} %), stamp gaps {gaps:3d}; "
          f"jitter p50 {np.percentile(jitter, 50):.3f} p99 {p99:.3f} max {jitter.max():7.3f} ms; "
          f"latency p50 {np.percentile(lat, 50):.3f} p99 {np.percentile(lat, 99):.3f} ms")
    return p99


def node_rate_and_jitter(seconds: float) -> None:
    from hyd_msgs_util.launcher import NodeProcess

    j = sleep_loop_jitter(seconds)
    print(f"  {'sleep loop':<10} (machine, no ROS) jitter p50 {np.percentile(j, 50):.3f} "
          f"p99 {np.percentile(j, 99):.3f} max {j.max():7.3f} ms")
    env = dict(os.environ)
    base = subprocess.Popen([sys.executable, __file__, "--baseline-publisher"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)
    arr, wall = receive(seconds, warm_up=min(2.0, seconds))
    base.send_signal(2)
    base.wait(10)
    p99_base = report("bare rclpy", arr, wall)

    sim = NodeProcess("hyd_plant_sim", "simulator", env=env, echo=None)
    if not sim.wait_for_output("simulated rig up", 20):
        print(sim.output())
        raise SystemExit("simulator did not start")
    arr, wall = receive(seconds, warm_up=min(2.0, seconds))
    sim.stop()
    p99_sim = report("simulator", arr, wall)
    print(f"  => simulator / bare rclpy p99 jitter: {p99_sim / p99_base:.2f} "
          f"(targets: rate within 1 %, p99 < 0.5 ms; both at the loop's real-time settings, "
          f"the probe at normal priority)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--node-seconds", type=float, default=10.0)
    ap.add_argument("--skip-node", action="store_true")
    ap.add_argument("--baseline-publisher", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--short", action="store_true",
                    help="1 s of model, 0.25 s against LSODA, 1 s of the node: does it work")
    opts = ap.parse_args()
    if opts.baseline_publisher:
        return baseline_publisher()
    rtf_s, lsoda_n, repeats = (1.0, 250, 1) if opts.short else (20.0, 2000, 3)
    if opts.short:
        opts.node_seconds = 1.0
    print(f"hyd-rig plant benchmark  ({time.strftime('%Y-%m-%d %H:%M')}, {os.cpu_count()} cores, "
          f"Python {sys.version.split()[0]})")
    print(f"1. model real-time factor on one core (CPU time, {rtf_s:g} s of a 6 V 2 Hz sine, 1 kHz):")
    ws, po = real_time_factor(rtf_s)
    print(f"  plant + sensors : {ws:6.1f} x real time  ({1e6 / ws / 1000:.1f} us per 1 ms step)")
    print(f"  plant alone     : {po:6.1f} x real time  ({1e6 / po / 1000:.1f} us per 1 ms step)"
          f"   (target >= 20)")
    print(f"2. against solve_ivp LSODA at equal accuracy ({lsoda_n * H:g} s, reference Radau rtol "
          f"1e-9; CPU time, best of {repeats}):")
    against_lsoda(lsoda_n, repeats)
    if not opts.skip_node:
        print(f"3. simulator node, real time at 1 kHz, separate process, {opts.node_seconds:g} s:")
        node_rate_and_jitter(opts.node_seconds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
