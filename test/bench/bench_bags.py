"""Bag benchmarks (issue 6): the recorder's headroom, and the analysis against bare rosbags.

    test/bench/run.sh bench_bags.py [--minutes 10] [--seconds 10]

1. Headroom: a publisher process sends k JointState topics of the contract at 1 kHz (each with
   its contract QoS), the recorder records them for `--seconds`; published vs recorded per k = 1..6.
2. Analysis time: a synthetic `--minutes` bag at 1 kHz (sample + ground truth + pump voltage, as
   the graph records them) is written with rosbags; `hyd_bag summary`'s work (read + decode +
   summary) is timed against a bare rosbags AnyReader iteration that deserialises the same
   messages, in the same run (CPU time, best of 2).
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hyd_msgs_util import contract
from hyd_msgs_util.bag_writer import SplitBagWriter, typestore
from hyd_msgs_util.launcher import ProcessGroup, find_executable, param_args

TOPICS = [contract.SAMPLE, contract.GROUND_TRUTH, contract.PUMP_VOLTAGE, contract.CONTROL_COMMAND,
          contract.REFERENCE, contract.MANUAL_COMMAND]

PUBLISHER = r'''
import sys, time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
rclpy.init()
n = rclpy.create_node("bench_publisher")
topics = sys.argv[1].split(",")
seconds = float(sys.argv[2])
from hyd_msgs_util import contract
qos = {t.name: t.qos for t in contract.TOPICS}   # each topic with its contract QoS
pubs = [n.create_publisher(JointState, t, qos[t]) for t in topics]
time.sleep(2.0)   # discovery
msg = JointState(); msg.name = ["x_c", "p_A", "p_B", "p_L", "alpha", "end_left", "end_right", "x_raw"]
k = 0; t0 = time.monotonic()
while time.monotonic() - t0 < seconds:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1000000, 1000000000)
    msg.position = [0.25, 5e6, 2e5, 5e6, 0.0, 0.0, 0.0, 0.3734]
    for p in pubs:
        p.publish(msg)
    k += 1
    pause = t0 + k * 1e-3 - time.monotonic()
    if pause > 0:
        time.sleep(pause)
print(f"published {k} per topic in {time.monotonic() - t0:.2f} s", flush=True)
time.sleep(1.0)
'''


def headroom(seconds: float) -> None:
    print(f"1. recorder headroom: k JointState topics at 1 kHz for {seconds:g} s")
    from hyd_msgs_util.bag_reader import read
    for k in range(1, len(TOPICS) + 1):
        out = Path(tempfile.mkdtemp())
        names = ",".join(t.name for t in TOPICS[:k])
        with ProcessGroup(env=dict(os.environ), echo=None) as g:
            rec = g.start("hyd_msgs_util", "recorder",
                          param_args({"output_dir": str(out), "topics": names,
                                      "split.max_duration_s": 0.0}))
            rec.wait_for_output("recording", 20.0)
            pub = subprocess.run([sys.executable, "-c", PUBLISHER, names, str(seconds)],
                                 capture_output=True, text=True, timeout=seconds + 60)
            rec.stop()
        sent = int(pub.stdout.split()[1]) if pub.stdout.startswith("published") else -1
        bag = next(p for p in out.iterdir() if p.is_dir())
        data = read(bag)
        got = [len(data.messages.get(t.name, [])) for t in TOPICS[:k]]
        lost = sum(sent - x for x in got)
        print(f"  k = {k}: published {sent} per topic ({sent / seconds:.0f} Hz), recorded "
              f"{got}, lost {lost} ({100.0 * lost / max(sent * k, 1):.2f} %)", flush=True)
        shutil.rmtree(out, ignore_errors=True)


def analysis_ratio(minutes: float) -> None:
    print(f"2. analysis of a {minutes:g}-minute 1 kHz bag against a bare rosbags iteration")
    from rosbags.highlevel import AnyReader
    from hyd_msgs_util.bag_analysis import summary
    from hyd_msgs_util.bag_reader import read
    ts = typestore()
    js = ts.types["sensor_msgs/msg/JointState"]
    hdr = ts.types["std_msgs/msg/Header"]
    tm = ts.types["builtin_interfaces/msg/Time"]
    out = Path(tempfile.mkdtemp())
    topics = {t.name: t.type_name for t in TOPICS[:3]}
    w = SplitBagWriter(out, "bench", topics)
    n = int(minutes * 60 * 1000)
    t0 = time.process_time()
    names = {contract.SAMPLE.name: ["x_c", "p_A", "p_B", "p_L", "alpha", "end_left", "end_right", "x_raw"],
             contract.GROUND_TRUTH.name: ["x", "v", "p_A", "p_B", "p_L", "alpha", "alpha_dot"],
             contract.PUMP_VOLTAGE.name: ["u_pump"]}
    import numpy as np
    for k in range(n):
        sec, nsec = divmod(k * 1_000_000, 1_000_000_000)
        for topic, chans in names.items():
            m = js(header=hdr(stamp=tm(sec=sec, nanosec=nsec), frame_id=""), name=chans,
                   position=np.full(len(chans), 0.25), velocity=np.empty(0), effort=np.empty(0))
            w.write(topic, 1_000_000_000_000 + k * 1_000_000, ts.serialize_cdr(m, js.__msgtype__))
    w.close()
    print(f"  wrote {3 * n} messages in {time.process_time() - t0:.1f} s CPU "
          f"({sum(f.stat().st_size for f in (out / 'bench').iterdir()) / 1e6:.0f} MB)")
    bag = out / "bench"

    def bare() -> int:
        c = 0
        with AnyReader([bag], default_typestore=ts) as r:
            for conn, t, raw in r.messages():
                r.deserialize(raw, conn.msgtype)
                c += 1
        return c

    def ours() -> int:
        d = read(bag)
        summary(d)
        return sum(len(v) for v in d.messages.values())

    best = {}
    for name, fn in (("bare rosbags", bare), ("hyd_bag summary", ours)) * 2:
        t = time.process_time()
        count = fn()
        dt = time.process_time() - t
        best[name] = min(best.get(name, 1e9), dt)
        print(f"  {name}: {count} messages in {dt:.1f} s CPU", flush=True)
    print(f"  ratio hyd_bag summary / bare rosbags iteration: "
          f"{best['hyd_bag summary'] / best['bare rosbags']:.2f} (best of 2 each)")
    shutil.rmtree(out, ignore_errors=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--skip-headroom", action="store_true")
    ap.add_argument("--skip-analysis", action="store_true")
    opts = ap.parse_args()
    if not opts.skip_headroom:
        headroom(opts.seconds)
    if not opts.skip_analysis:
        analysis_ratio(opts.minutes)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
