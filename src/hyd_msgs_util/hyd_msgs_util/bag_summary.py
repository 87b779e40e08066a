"""What a bag holds, for `hyd_bag summary` (bag_cli.py): topics, counts, rates and the sample
stream's gaps, on BagData from bag_reader.py (one pass; the samples as numpy rows). The analyses
of experiments (tracking, friction, relay) live in hyd_backstepping and plug into `hyd_bag`. No
rclpy import; SI units. Sample stamps are the time axis (a simulator reset sends them back: each
run of non-decreasing stamps is one stamp segment).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import contract
from .bag_reader import BagData, segments_of_stamps
from .sample import (END_LEFT, END_RIGHT, OPTIONAL_CHANNELS, P_A, P_B, P_L, PLAUSIBLE,
                     SAMPLE_CHANNELS, SAMPLE_UNITS, X)

PERIOD_NS = 1_000_000


# ------------------------------------------------------------------ samples
@dataclass
class SampleArrays:
    recv: np.ndarray    # receive time [ns]
    stamp: np.ndarray   # sample stamp [ns]
    x: np.ndarray       # m
    p_a: np.ndarray     # Pa
    p_b: np.ndarray     # Pa (nan without the sensor)
    p_l: np.ndarray     # Pa
    bad: int            # malformed samples skipped


def _valid_channels(names: tuple, width: int) -> bool:
    """The channel set of a row is a sample's (sample.sample_from_channels: no length mismatch,
    no unknown or repeated channel, every required one)."""
    return (len(names) == width and all(n in SAMPLE_UNITS for n in names)
            and len(set(names)) == len(names)
            and all(c in names for c in SAMPLE_CHANNELS if c not in OPTIONAL_CHANNELS))


def _valid_values(names: tuple, values: np.ndarray) -> np.ndarray:
    """Per row: every value finite and plausible, the end switches 0 or 1 -- what
    sample.sample_from_channels refuses otherwise, for a whole array of rows at once."""
    ok = np.all(np.isfinite(values), axis=1)
    for i, name in enumerate(names):
        lo, hi = PLAUSIBLE.get(name, (-np.inf, np.inf))
        ok &= (values[:, i] >= lo) & (values[:, i] <= hi)
        if name in (END_LEFT, END_RIGHT):
            ok &= (values[:, i] == 0.0) | (values[:, i] == 1.0)
    return ok


def sample_arrays(data: BagData) -> SampleArrays:
    """The valid samples of the bag, in receive order, as arrays; the malformed ones counted
    (the same samples sample.sample_from_channels takes and refuses)."""
    rows = data.rows_of(contract.SAMPLE.name)
    keep = np.zeros(len(rows), bool)
    cols = np.full((len(rows), 4), np.nan)
    for names, width, idx in rows.groups():
        if not _valid_channels(names, width):
            continue
        v = rows.values[idx, :width]
        good = _valid_values(names, v)
        keep[idx[good]] = True
        for j, c in enumerate((X, P_A, P_B, P_L)):
            if c in names:
                cols[idx, j] = v[:, names.index(c)]
    # times as integers: ns since 1970 do not fit a float's 53 bits (a float keeps them to 256 ns)
    c = cols[keep]
    return SampleArrays(rows.recv[keep], rows.stamp[keep], c[:, 0], c[:, 1], c[:, 2], c[:, 3],
                        int(len(rows) - keep.sum()))


def stamp_gaps(stamp: np.ndarray, period_ns: int = PERIOD_NS) -> tuple[int, int, int, int]:
    """(stamp segments, gaps, samples the gaps leave out, re-sent samples) of a sample stream."""
    segs = segments_of_stamps(stamp, period_ns)
    d = np.diff(stamp)
    inside = np.ones(len(d), bool)
    inside[[a - 1 for a, _ in segs[1:]]] = False      # the steps from one segment to the next
    d = d[inside]
    gap = d > period_ns
    return len(segs), int(np.sum(gap)), int(np.sum(d[gap] // period_ns - 1)), int(np.sum(d == 0))


# ------------------------------------------------------------------ summary
def summary(data: BagData, period_ns: int = PERIOD_NS) -> list[str]:
    out = [f"bag: {', '.join(p.name for p in data.parts)}"]
    for topic in sorted(data.stats):
        st = data.stats[topic]
        span = st.span_s
        rate = f"{(st.count - 1) / span:9.1f} Hz" if span > 0 else "        - "
        out.append(f"  {topic:<34} {data.types.get(topic, '?'):<38} {st.count:>8} msgs {rate} "
                   f"over {span:8.2f} s")
    if data.count(contract.SAMPLE.name):
        s = sample_arrays(data)
        segs, gaps, missing, repeats = stamp_gaps(s.stamp, period_ns)
        out.append(f"  samples: {len(s.stamp)} in {segs} stamp segment(s) (a reset starts one); "
                   f"{gaps} gaps leaving out {missing} samples; {repeats} re-sent; "
                   f"{s.bad} malformed")
    return out
