"""Tracking of each trajectory run, from a recorded bag (`hyd_bag tracking`), on the arrays of one
pass over it (bag_reader.read: rows, no per-message objects). No rclpy import; SI units; sample
stamps are the time axis."""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from hyd_msgs_util import contract
from hyd_msgs_util.bag_reader import BagData, segments_of_stamps
from hyd_msgs_util.bag_rows import Rows
from hyd_msgs_util.bag_summary import PERIOD_NS, sample_arrays
from hyd_msgs_util.text_topics import RUNNING, ReferenceStatus, TextTopicError
from hyd_msgs_util.units import NS_PER_S, S_PER_NS

from hyd_backstepping.experiments.tracking_run import TrackingRun

BATCH_GRACE_NS = 500_000_000
"""Rows of a batch may arrive after the next stamp segment's first sample (their batch is sent at
the restart, on another topic): so long after it they are still taken, for stamps of the
segment not taken yet."""


class _ByStamp:
    """stamp -> value of a one-channel row topic over a receive window (`Rows` arrays, no
    per-row objects): the rows received in [lo_recv, hi_recv] (a later one wins), and those
    received up to BATCH_GRACE_NS later whose stamp lies in `stamps` (first, last) and has no
    value yet (the first of them wins) -- the tail of the segment's batches, not the next
    segment's rows."""

    def __init__(self, rows: Optional[Rows], lo_recv: int, hi_recv: int, stamps: tuple[int, int]):
        if rows is None:
            self.keys, self.values = np.zeros(0, np.int64), np.zeros(0)
            return
        t, st, v = rows.recv, rows.stamp, rows.first_value()
        win = (t >= lo_recv) & (t <= hi_recv)
        # the last row of each stamp in the window: the first of the reversed
        keys, last = np.unique(st[win][::-1], return_index=True)
        vals = v[win][::-1][last]
        late = ((t > hi_recv) & (t <= hi_recv + BATCH_GRACE_NS)
                & (st >= stamps[0]) & (st <= stamps[1]))
        lkeys, first = np.unique(st[late], return_index=True)
        new = ~np.isin(lkeys, keys)
        keys = np.concatenate([keys, lkeys[new]])
        vals = np.concatenate([vals, v[late][first][new]])
        order = np.argsort(keys, kind="stable")
        self.keys, self.values = keys[order], vals[order]

    def __bool__(self) -> bool:
        return len(self.keys) > 0

    def has(self, stamps: np.ndarray) -> np.ndarray:
        i = np.minimum(np.searchsorted(self.keys, stamps), max(len(self.keys) - 1, 0))
        return (self.keys[i] == stamps) if len(self.keys) else np.zeros(len(stamps), bool)

    def at(self, stamps: np.ndarray) -> np.ndarray:
        """The value at each stamp, NaN where there is none."""
        out = np.full(len(stamps), math.nan)
        found = self.has(stamps)
        out[found] = self.values[np.searchsorted(self.keys, stamps[found])]
        return out


def _starts(data: BagData) -> list[tuple[str, int, int]]:
    """(trajectory, start stamp [ns], receive time [ns]) of each trajectory run started."""
    starts = []
    previous = None
    for t, m in data.decoded_of(contract.REFERENCE_STATUS.name):
        try:
            st = ReferenceStatus.parse(m.data)
        except TextTopicError:
            continue
        # the status is published on change: a repeat of the same text is the same run (a
        # latched copy); the same trajectory started again after a reset differs in between
        if st.state == RUNNING and m.data != previous:
            starts.append((st.trajectory, st.start_ns, t))
        previous = m.data
    return starts


def tracking_segments(data: BagData) -> list[TrackingRun]:
    """One segment per trajectory start ('<name>:running:<start>' on the status topic): the samples
    of its stamp segment from the start on, paired by stamp with the reference, true position and
    pump voltage received in the same stamp segment."""
    s = sample_arrays(data)
    data.need(contract.REFERENCE.name, contract.REFERENCE_STATUS.name)
    reference = data.rows_of(contract.REFERENCE.name)
    truth_rows = data.rows.get(contract.GROUND_TRUTH.name)
    pump = data.rows.get(contract.PUMP_VOLTAGE.name)
    out = []
    segs = segments_of_stamps(s.stamp, PERIOD_NS)
    for name, start, t_status in _starts(data):
        seg = next(((a, b) for a, b in segs if s.recv[a] <= t_status + NS_PER_S
                    and s.recv[b - 1] >= t_status and s.stamp[a] <= start <= s.stamp[b - 1]), None)
        if seg is None:
            continue
        a, b = seg
        # stamps repeat after a reset: take only what was received while this stamp segment ran
        # (references, answers and truth all follow the segment's first sample)
        nxt = int(s.recv[b]) if b < len(s.recv) else None   # the next stamp segment's start
        lo = int(s.recv[a]) - 50_000_000
        hi = nxt if nxt is not None else int(s.recv[b - 1]) + NS_PER_S
        idx = np.arange(a, b)[s.stamp[a:b] >= start]
        bounds = (int(s.stamp[a]), int(s.stamp[b - 1]))
        refs = _ByStamp(reference, lo, hi, bounds)
        keep = refs.has(s.stamp[idx])
        idx = idx[keep]
        stamps = s.stamp[idx]
        if len(idx) == 0:
            continue
        truth = None
        if truth_rows is not None and len(truth_rows):
            tr = _ByStamp(truth_rows, lo, hi, bounds)
            if tr:
                # a true sample the recorder did not get (best effort under load) stays NaN and
                # is counted -- never filled in
                truth = tr.at(stamps)
        us = _ByStamp(pump, lo, hi, bounds)
        x_true = truth if truth is not None else np.full(len(stamps), math.nan)
        out.append(TrackingRun(name, (stamps - start) * S_PER_NS, refs.at(stamps), x_true,
                               x_meas=s.x[idx], u=us.at(stamps),
                               missing=int(np.sum(np.isnan(x_true))), start_ns=start,
                               recv_window=(lo, hi)))
    return out
