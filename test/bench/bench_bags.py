"""Bag benchmarks (issue 6): the recorder's headroom, and the analysis against bare rosbags.

    test/bench/run.sh bench_bags.py [--minutes 10] [--seconds 10] [--short]

1. Headroom: a publisher process sends k of the contract's 1 kHz JointState topics (each with
   its contract QoS), the recorder records them -- named explicitly, as one may to look into the
   loop -- for `--seconds`; published vs recorded per k = 1..4.
2. Analysis time: a synthetic `--minutes` bag of 1 kHz signals as the graph records them -- the
   sample, ground truth and pump command batches, 20 rows per message at 50 Hz -- is written
   with rosbags; `hyd_bag summary`'s work (one pass: read, the batches' rows decoded into numpy,
   the summary) is timed against a bare rosbags AnyReader iteration that deserialises the same
   messages, in the same run (CPU time, best of 2).
`--short`: 1 s, k = 1 and a 6 s bag (the default test run checks that the script works).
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
from hyd_msgs_util.launcher import ProcessGroup, param_args

TOPICS = [t for t in contract.TOPICS if t.type_name == "sensor_msgs/msg/JointState"]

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


def headroom(seconds: float, k_max: int) -> None:
    print(f"1. recorder headroom: k JointState topics at 1 kHz for {seconds:g} s")
    from hyd_msgs_util.bag_reader import read
    for k in range(1, min(k_max, len(TOPICS)) + 1):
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
        got = [data.count(t.name) for t in TOPICS[:k]]
        lost = sum(sent - x for x in got)
        print(f"  k = {k}: published {sent} per topic ({sent / seconds:.0f} Hz), recorded "
              f"{got}, lost {lost} ({100.0 * lost / max(sent * k, 1):.2f} %)", flush=True)
        shutil.rmtree(out, ignore_errors=True)


def analysis_ratio(minutes: float) -> None:
    print(f"2. analysis of a {minutes:g}-minute 1 kHz bag against a bare rosbags iteration")
    from rosbags.highlevel import AnyReader
    from hyd_msgs_util.bag_summary import summary
    from hyd_msgs_util.bag_reader import read
    from hyd_msgs_util import messages
    from hyd_msgs_util.sample import GROUND_TRUTH_CHANNELS, SAMPLE_CHANNELS
    ts = typestore()
    out = Path(tempfile.mkdtemp())
    batches = {contract.SAMPLE_BATCH.name: SAMPLE_CHANNELS,
               contract.GROUND_TRUTH.name: GROUND_TRUTH_CHANNELS,
               contract.PUMP_VOLTAGE_BATCH.name: (contract.PUMP_CHANNEL,)}
    w = SplitBagWriter(out, "bench", {t: "trajectory_msgs/msg/JointTrajectory" for t in batches})
    n = int(minutes * 60 * 1000)
    rows = 20
    t0 = time.process_time()
    for k in range(0, n, rows):
        for topic, chans in batches.items():
            # the bytes the simulator and the selector send (messages.series_bytes)
            data = messages.series_bytes(chans, [((k + i) * 1_000_000, [0.25] * len(chans))
                                                 for i in range(rows)])
            w.write(topic, 1_000_000_000_000 + (k + rows) * 1_000_000, data)
    w.close()
    print(f"  wrote {3 * n // rows} batches of {rows} rows ({3 * n} rows) in "
          f"{time.process_time() - t0:.1f} s CPU "
          f"({sum(f.stat().st_size for f in (out / 'bench').iterdir()) / 1e6:.0f} MB)")
    bag = out / "bench"

    def bare() -> int:
        c = 0
        with AnyReader([bag], default_typestore=ts) as r:
            for conn, t, raw in r.messages():
                r.deserialize(raw, conn.msgtype)
                c += 1
        return c

    def ours() -> int:   # what `hyd_bag summary` does (bag_cli.cmd_summary)
        d = read(bag, keep=False)
        summary(d)
        return sum(d.count(t) for t in (contract.SAMPLE.name, contract.GROUND_TRUTH.name,
                                        contract.PUMP_VOLTAGE.name))   # rows

    best = {}
    for name, fn in (("bare rosbags", bare), ("hyd_bag summary", ours)) * 2:
        t = time.process_time()
        count = fn()
        dt = time.process_time() - t
        best[name] = min(best.get(name, 1e9), dt)
        what = "messages" if fn is bare else "rows"
        print(f"  {name}: {count} {what} in {dt:.1f} s CPU", flush=True)
    print(f"  ratio hyd_bag summary / bare rosbags iteration: "
          f"{best['hyd_bag summary'] / best['bare rosbags']:.2f} (best of 2 each)")
    shutil.rmtree(out, ignore_errors=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--skip-headroom", action="store_true")
    ap.add_argument("--skip-analysis", action="store_true")
    ap.add_argument("--short", action="store_true", help="seconds, not minutes: does it work")
    opts = ap.parse_args()
    if opts.short:
        opts.seconds, opts.minutes = 1.0, 0.1
    if not opts.skip_headroom:
        headroom(opts.seconds, 1 if opts.short else len(TOPICS))
    if not opts.skip_analysis:
        analysis_ratio(opts.minutes)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
