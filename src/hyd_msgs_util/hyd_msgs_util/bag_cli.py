"""`hyd_bag`: offline analysis of recorded bags (the recorder's or `ros2 bag record`'s).

    ros2 run hyd_msgs_util hyd_bag summary  BAG
    ros2 run hyd_msgs_util hyd_bag tracking BAG [--plots DIR]
    ros2 run hyd_msgs_util hyd_bag friction BAG [--plot FILE]
    ros2 run hyd_msgs_util hyd_bag relay    BAG
    ros2 run hyd_msgs_util hyd_bag export   BAG --topic /hyd/sample [--channels x_c,p_A] --out FILE.csv
(a loop topic is read from its recorded batches: one row per sample, as before the batches)

`summary` and `export` are this package's (what a bag holds); the analyses of experiments --
`tracking`, `friction`, `relay` -- are hyd_backstepping's, found as plug-ins: every entry point of
the group `hyd_rig.bag_commands` (a function `add(subparsers, read)` that adds its sub-command).
hyd_msgs_util imports no other hyd-rig package.

Exit codes: 0 done, 2 the bag is missing, truncated or lacks a needed topic (the message says
which), 1 anything else. SI units throughout; a bag's lost parts are printed first.
"""
from __future__ import annotations

import argparse
import csv
import sys
from importlib.metadata import entry_points
from pathlib import Path
from typing import Optional, Sequence

from . import contract
from .bag_reader import BagError, read
from .bag_summary import summary

COMMAND_GROUP = "hyd_rig.bag_commands"


def _progress(done: int, total: int) -> None:
    print(f"  … {done}/{total} messages ({100.0 * done / max(total, 1):.0f} %)", file=sys.stderr,
          flush=True)


def read_bag(path: str, topics, keep: bool = True):
    """The bag at `path` (only `topics`, or all) in one pass, with progress on stderr and its lost
    parts printed; `keep=False`: topics that are not rows only counted (bag_reader.read)."""
    data = read(Path(path), topics, progress=_progress, keep=keep)
    for line in data.lost:
        print(f"LOST: {line}")
    return data


def cmd_summary(opts) -> None:
    data = read_bag(opts.bag, None, keep=False)
    for row in summary(data):
        print(row)


def cmd_export(opts) -> None:
    data = read_bag(opts.bag, [opts.topic])
    data.need(opts.topic)
    if opts.topic not in data.rows:  # JointState, or the rows of a batch (bag_reader)
        raise BagError(f"export takes JointState topics and batches; {opts.topic} is "
                       f"{data.types[opts.topic]}")
    rows = data.rows[opts.topic]
    names = list(rows.channel_sets[int(rows.names[0])])
    cols = [c for c in opts.channels.split(",") if c] if opts.channels else names
    bad = [c for c in cols if c not in names]
    if bad:
        raise BagError(f"{opts.topic} has no channel {', '.join(bad)} (it has {', '.join(names)})")
    idx = [names.index(c) for c in cols]
    with open(opts.out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["receive_time_ns", "stamp_ns"] + [f"{c}" for c in cols])
        # a row narrower than the first one's channels (another sender) leaves its cells empty
        for t, stamp, pos, n in zip(rows.recv.tolist(), rows.stamp.tolist(),
                                    rows.values.tolist(), rows.width.tolist()):
            w.writerow([t, stamp] + [repr(pos[i]) if i < n else "" for i in idx])
    print(f"{len(rows)} rows of {', '.join(cols)} (SI) -> {opts.out}")


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog="hyd_bag", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("summary", help="topics, types, counts, rates, sample gaps")
    p.add_argument("bag")
    p.set_defaults(fn=cmd_summary)
    p = sub.add_parser("export", help="CSV of chosen channels")
    p.add_argument("bag")
    p.add_argument("--topic", default=contract.SAMPLE.name)
    p.add_argument("--channels", default="", help="comma-separated channel names (default all)")
    p.add_argument("--out", required=True)
    p.set_defaults(fn=cmd_export)
    for ep in entry_points(group=COMMAND_GROUP):
        ep.load()(sub, read_bag)
    opts = ap.parse_args(argv)
    try:
        opts.fn(opts)
    except BagError as exc:
        print(f"hyd_bag: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
