"""`hyd_bag`: offline analysis of recorded bags (the recorder's or `ros2 bag record`'s).

    ros2 run hyd_msgs_util hyd_bag summary  BAG
    ros2 run hyd_msgs_util hyd_bag tracking BAG [--plots DIR]
    ros2 run hyd_msgs_util hyd_bag friction BAG [--plot FILE]
    ros2 run hyd_msgs_util hyd_bag relay    BAG
    ros2 run hyd_msgs_util hyd_bag export   BAG --topic /hyd/sample [--channels x_c,p_A] --out FILE.csv
(a loop topic is read from its recorded batches: one row per sample, as before the batches)

Exit codes: 0 done, 2 the bag is missing, truncated or lacks a needed topic (the message says
which), 1 anything else. SI units throughout; a bag's lost parts are printed first.
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path
from typing import Optional, Sequence

from . import contract
from .bag_analysis import friction_fit, relay_offline, summary, tracking_segments
from .bag_reader import BagError, read


def _progress(done: int, total: int) -> None:
    print(f"  … {done}/{total} messages ({100.0 * done / max(total, 1):.0f} %)", file=sys.stderr,
          flush=True)


def _read(path: str, topics):
    data = read(Path(path), topics, progress=_progress)
    for line in data.lost:
        print(f"LOST: {line}")
    return data


def cmd_summary(opts) -> None:
    data = _read(opts.bag, None)
    for row in summary(data):
        print(row)


def cmd_tracking(opts) -> None:
    data = _read(opts.bag, [contract.SAMPLE.name, contract.REFERENCE.name, contract.GROUND_TRUTH.name,
                            contract.PUMP_VOLTAGE.name, contract.REFERENCE_STATUS.name])
    segs = tracking_segments(data)
    if not segs:
        raise BagError("no trajectory run in the bag (no 'running' status on "
                       f"{contract.REFERENCE_STATUS.name} with samples after it)")
    plots = Path(opts.plots) if opts.plots else None
    for seg in segs:
        print(seg.line())
        if plots is not None:
            plots.mkdir(parents=True, exist_ok=True)
            seg.plot(plots / f"{seg.name}-{seg.start_ns}.png")
    if plots is not None:
        print(f"plots: {plots}/")


def cmd_friction(opts) -> None:
    data = _read(opts.bag, [contract.SAMPLE.name])
    fit = friction_fit(data, min_duration=opts.min_duration)
    print(fit.text())
    if opts.plot:
        fit.plot(Path(opts.plot))
        print(f"plot: {opts.plot}")


def cmd_relay(opts) -> None:
    data = _read(opts.bag, [contract.SAMPLE.name, contract.CONTROL_COMMAND.name,
                            contract.IDENTIFICATION_PROGRESS.name, contract.IDENTIFICATION_RESULT.name])
    for line in relay_offline(data):
        print(line)


def cmd_export(opts) -> None:
    data = _read(opts.bag, [opts.topic])
    data.need(opts.topic)
    msgs = data.messages[opts.topic]
    if not hasattr(msgs[0][1], "position"):  # JointState, or the rows of a batch (bag_reader)
        raise BagError(f"export takes JointState topics and batches; {opts.topic} is "
                       f"{data.types[opts.topic]}")
    names = list(msgs[0][1].name)
    cols = [c for c in opts.channels.split(",") if c] if opts.channels else names
    bad = [c for c in cols if c not in names]
    if bad:
        raise BagError(f"{opts.topic} has no channel {', '.join(bad)} (it has {', '.join(names)})")
    idx = [names.index(c) for c in cols]
    with open(opts.out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["receive_time_ns", "stamp_ns"] + [f"{c}" for c in cols])
        for t, m in msgs:
            stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            pos = m.position
            w.writerow([t, stamp] + [repr(float(pos[i])) if i < len(pos) else "" for i in idx])
    print(f"{len(msgs)} rows of {', '.join(cols)} (SI) -> {opts.out}")


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog="hyd_bag", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("summary", help="topics, types, counts, rates, sample gaps")
    p.add_argument("bag")
    p.set_defaults(fn=cmd_summary)
    p = sub.add_parser("tracking", help="per trajectory run: max/RMS error, max |u|, plot")
    p.add_argument("bag")
    p.add_argument("--plots", help="directory for the PNG plots")
    p.set_defaults(fn=cmd_tracking)
    p = sub.add_parser("friction", help="Dv and fc from constant-velocity segments (task 5)")
    p.add_argument("bag")
    p.add_argument("--plot", help="PNG of friction force vs velocity with the fit")
    p.add_argument("--min-duration", type=float, default=0.3,
                   help="s, shortest constant-velocity segment used")
    p.set_defaults(fn=cmd_friction)
    p = sub.add_parser("relay", help="the relay identification, offline, on recorded relay segments")
    p.add_argument("bag")
    p.set_defaults(fn=cmd_relay)
    p = sub.add_parser("export", help="CSV of chosen channels")
    p.add_argument("bag")
    p.add_argument("--topic", default=contract.SAMPLE.name)
    p.add_argument("--channels", default="", help="comma-separated channel names (default all)")
    p.add_argument("--out", required=True)
    p.set_defaults(fn=cmd_export)
    opts = ap.parse_args(argv)
    try:
        opts.fn(opts)
    except BagError as exc:
        print(f"hyd_bag: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
