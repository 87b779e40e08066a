"""Soak: the whole graph in real time at 1 kHz for N minutes (default 10), recorded; figures for
drops, memory growth and latency. Not part of the default test run:

    test/bench/run.sh soak.py [--minutes 10] [--out log/soak] [--composed] [--short]

Runs recorder, simulator, selector, reference and backstepping controller (one process each, or
`--composed`), and the controller's test set over and over under the 50 bar load. Every 5 s the
resident memory (VmRSS) of each node process is sampled. Afterwards the bag is read back:
- drops: sample stamps in the bag (from the sample batches, as the graph records them) against
  one per period over the recorded span, and the recorder's own count of samples missing upstream;
- latency: sample stamp -> the pump command's receipt at the recorder (a real subscriber in
  another process: the soak records the 1 kHz actuator topic itself for this, one delivery per
  period more than the graph's own budget), p50 / p99 / max per minute;
- memory: RSS growth of each node between the end of minute 1 (imports, DDS discovery and
  buffers settled) and the end; growth beyond --rss-bound-mb fails the soak.
Prints a table, writes soak.json and soak.png (RSS and latency over time) to --out, exits 1 if
a bound is broken. Timing all-stops (a watchdog, the sample timeout: a stall of the machine)
are counted by cause code and reset, as an operator would; they are a figure, not a failure.
Any other all-stop ends the soak (the session does not reset what it did not expect). `--short`: 3 s (the default test run checks that the script works; the RSS
growth needs minute 1 and is not judged then).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import rclpy

from hyd_backstepping.experiments.session import RigSession
from hyd_backstepping.experiments.errors import SessionError, UnexpectedAllStop
from hyd_backstepping.graph.spec import graph_nodes, with_params
from hyd_backstepping.experiments.acceptance import LOAD_PRESSURE
from hyd_backstepping.graph.start import start_node
from hyd_backstepping.reference.generator import DONE
from hyd_backstepping.reference.trajectories import load_trajectory_file
from hyd_msgs_util import contract
from hyd_msgs_util.config_files import config_path, load_yaml
from hyd_msgs_util.launcher import ProcessGroup
from hyd_msgs_util.stop_causes import StopCause

TIMING_CAUSES = tuple(c for c in StopCause if c.timing)

PERIOD_NS = 1_000_000
TOPICS = (contract.SAMPLE_BATCH, contract.PUMP_VOLTAGE, contract.SAFETY_STATE, contract.DIAGNOSTICS)


def rss_mb(pid: int) -> float:
    """Resident set size of process `pid` [MiB] (Linux /proc)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def drive(session: RigSession, group: ProcessGroup, minutes: float, rss: dict, log) -> dict:
    """Run the test set round and round for `minutes`; sample RSS every 5 s."""
    traj = load_trajectory_file(config_path("trajectories.yaml"))
    names = load_yaml(config_path("trajectories.yaml"))["test_set"]
    t0 = time.monotonic()
    end = t0 + minutes * 60.0
    next_rss = t0
    counts = {"runs": 0, "all_stops": 0, "causes": {}}
    k = 0
    while time.monotonic() < end:
        name = names[k % len(names)]
        k += 1
        try:
            # a timing trip (the machine stalled past a watchdog) is counted below and reset
            # here, logged by the session; any other cause ends the soak (UnexpectedAllStop)
            start_ns = session.start_trajectory(traj[name], reset=TIMING_CAUSES)
        except UnexpectedAllStop:
            raise
        except SessionError as exc:
            log(f"could not start {name}: {exc}")
            session._pause(1.0)
            continue
        session.rec.recording = False   # no ground truth here (the simulator sends none)
        while time.monotonic() < end:
            now = time.monotonic()
            if now >= next_rss:
                for node in group.nodes:
                    rss.setdefault(node.name, []).append((now - t0, rss_mb(node.proc.pid)))
                next_rss += 5.0
                if int(now - t0) % 30 < 5:
                    log(f"{(now - t0) / 60:5.1f} min: {counts['runs']} runs, "
                        f"{counts['all_stops']} all-stops; RSS " + ", ".join(
                            f"{n} {v[-1][1]:.0f}" for n, v in rss.items()) + " MiB")
            if session.safety.get("stopped") == "True":
                cause = session.stop_code.value   # grouped by kind
                counts["all_stops"] += 1
                counts["causes"][cause] = counts["causes"].get(cause, 0) + 1
                session._pause(0.2)
                break
            st = session.rec.status
            if st is not None and st.start_ns == start_ns and st.state == DONE:
                counts["runs"] += 1
                break
            session._pause(0.05)
        for node in group.nodes:
            if not node.running():
                raise SessionError(f"{node.name} ended with code {node.returncode}")
    return counts


def analyse(bag: Path, log) -> dict:
    from hyd_msgs_util.bag_reader import read, segments_of_stamps
    from hyd_msgs_util.messages import ns_from_time
    log(f"reading {bag} ...")
    data = read(bag, [contract.SAMPLE.name] + [t.name for t in TOPICS],
                progress=lambda done, total: log(f"  {done}/{total} messages") if done % 400_000 == 0 else None)
    stamps = np.array([ns_from_time(m.header.stamp) for _, m in data.messages[contract.SAMPLE.name]],
                      dtype=np.int64)
    # every period one sample, in each stamp segment (a reset restarts the clock off the grid)
    unique = np.unique(stamps)
    expected = sum(int((unique[b - 1] - unique[a]) // PERIOD_NS) + 1
                   for a, b in segments_of_stamps(list(unique), PERIOD_NS))
    pump = data.messages[contract.PUMP_VOLTAGE.name]
    t_recv = np.array([t for t, _ in pump], dtype=np.int64)
    lat = (t_recv - np.array([ns_from_time(m.header.stamp) for _, m in pump], dtype=np.int64)) * 1e-6
    minute = (t_recv - t_recv[0]) // 60_000_000_000
    per_minute = []
    for mi in range(int(minute.max()) + 1):
        sel = lat[minute == mi]
        if len(sel):
            per_minute.append({"minute": mi + 1, "n": int(len(sel)),
                               "p50_ms": float(np.percentile(sel, 50)),
                               "p99_ms": float(np.percentile(sel, 99)), "max_ms": float(sel.max())})
    rec_diag = [dict((kv.key, kv.value) for kv in st.values)
                for _, m in data.messages.get(contract.DIAGNOSTICS.name, [])
                for st in m.status if st.name.startswith("recorder:")]
    last = rec_diag[-1] if rec_diag else {}
    return {"bag": str(bag), "lost_parts": data.lost, "samples_in_bag": int(len(unique)),
            "samples_expected": expected, "samples_dropped": expected - int(len(unique)),
            "recorder_samples_missing": int(last.get("samples_missing", "-1")),
            "recorder_unwritten": sum(int(last.get(f"{t.name} received", 0)) -
                                      int(last.get(f"{t.name} written", 0)) for t in TOPICS),
            "latency_per_minute": per_minute}


def plot(rss: dict, lat: list, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a, b) = plt.subplots(2, 1, figsize=(9, 7))
    for name, pts in rss.items():
        t, v = zip(*pts)
        a.plot(np.array(t) / 60, v, label=name)
    a.set_xlabel("time [min]"); a.set_ylabel("RSS [MiB]"); a.legend(fontsize=8); a.grid(True)
    m = [x["minute"] for x in lat]
    b.plot(m, [x["p50_ms"] for x in lat], "o-", label="p50")
    b.plot(m, [x["p99_ms"] for x in lat], "s-", label="p99")
    b.set_xlabel("minute"); b.set_ylabel("sample stamp -> pump command at the recorder [ms]")
    b.legend(); b.grid(True)
    fig.tight_layout(); fig.savefig(path, dpi=100); plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--out", default="log/soak")
    ap.add_argument("--composed", action="store_true")
    ap.add_argument("--short", action="store_true", help="3 s: does it work")
    ap.add_argument("--rss-bound-mb", type=float, default=20.0,
                    help="largest accepted RSS growth of a node from minute 1 to the end [MiB]")
    opts = ap.parse_args(argv)
    if opts.short:
        opts.minutes = 3.0 / 60.0
    out = Path(opts.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.monotonic()

    def log(text):
        print(f"[soak {time.monotonic() - t_start:6.0f} s] {text}", flush=True)
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    recorder = {"output_dir": str(out / "bags"), "prefix": "soak",
                "topics": ",".join(t.name for t in TOPICS), "split.max_duration_s": 60.0}
    # the simulator publishes no ground truth: nobody here needs it (the soak measures the graph,
    # not an evaluator)
    specs = with_params(graph_nodes(lockstep=False, composed=opts.composed, recorder_params=recorder),
                        ("simulator", "composed"), publish_ground_truth=False)
    log(f"{opts.minutes:g} min, real time, {', '.join(s.executable for s in specs)}; "
        f"ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0')}")
    rss: dict = {}
    rclpy.init()
    session = None
    with open(out / "nodes.log", "w") as node_log:
        group = ProcessGroup(env=env, echo=node_log)
        try:
            for spec in specs:
                start_node(group, spec)
            session = RigSession("soak_session")
            if opts.composed:
                session.wait_for_nodes(["plant_sim", "reference", "backstepping_controller"])
            else:
                session.wait_for_graph()
            session.wait_for_recorder([contract.SAMPLE_BATCH.name, contract.PUMP_VOLTAGE.name])
            session.prepare_rig(LOAD_PRESSURE)
            counts = drive(session, group, opts.minutes, rss, log)
            rec = next(n for n in group.nodes if n.name == "recorder")
            code = rec.stop(30.0)
            bag = next((line.split("in ", 1)[1].split(",")[0] for line in rec.output().splitlines()
                        if "bag closed:" in line), "")
            log(f"recorder stopped ({code}): {bag}")
        finally:
            if session is not None:
                session.close()
            group.stop_all()
            rclpy.try_shutdown()
    res = analyse(Path(bag), log)
    growth = {}
    for name, pts in rss.items():
        after_1 = [v for t, v in pts if t >= 60.0]
        if after_1:
            growth[name] = {"rss_min1_mb": after_1[0], "rss_end_mb": pts[-1][1],
                            "growth_mb": pts[-1][1] - after_1[0]}
    res.update({"minutes": opts.minutes, "composed": opts.composed, "drive": counts, "rss": growth})
    (out / "soak.json").write_text(json.dumps(res, indent=2))
    plot(rss, res["latency_per_minute"], out / "soak.png")
    print(f"\nsoak: {opts.minutes:g} min real time, {counts['runs']} trajectory runs, "
          f"{counts['all_stops']} all-stops {counts['causes']}")
    print(f"  bag: {res['samples_in_bag']} samples of {res['samples_expected']} expected "
          f"({res['samples_dropped']} dropped); recorder: {res['recorder_samples_missing']} missing "
          f"upstream, {res['recorder_unwritten']} received but not written; lost parts: "
          f"{res['lost_parts'] or 'none'}")
    print("  latency, sample stamp -> pump command at the recorder, per minute [ms]:")
    for x in res["latency_per_minute"]:
        print(f"    min {x['minute']:3d}: p50 {x['p50_ms']:6.2f}  p99 {x['p99_ms']:7.2f}  "
              f"max {x['max_ms']:8.1f}  ({x['n']} commands)")
    print("  RSS [MiB] after minute 1 -> end (growth):")
    for name, g in growth.items():
        print(f"    {name:<12} {g['rss_min1_mb']:7.1f} -> {g['rss_end_mb']:7.1f}  ({g['growth_mb']:+.1f})")
    print(f"  written: {out / 'soak.json'}, {out / 'soak.png'}")
    bad = [n for n, g in growth.items() if g["growth_mb"] > opts.rss_bound_mb]
    if bad or res["lost_parts"] or res["recorder_unwritten"]:
        print(f"soak: FAILED (RSS growth above {opts.rss_bound_mb:g} MiB: {bad or 'none'}; "
              f"lost parts / unwritten messages above)")
        return 1
    print("soak: ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
