"""Rows of a bag's JointState-like topics, decoded from the recorded CDR bytes straight into
numpy (bag_reader.read, one pass). No rclpy import; times in integer ns.

A row is (receive time, stamp, values): a JointState message is one row (its positions); a batch
-- a JointTrajectory of one clock's rows (contract, messages.series_bytes) -- is one row per point
(header.stamp + time_from_start, the point's positions), each with the receive time of its batch;
a JointTrajectory reference one row per point with (positions[0], velocities[0],
accelerations[0]), points lacking one of them skipped.

The messages of a JointState topic are decoded one by one (cdr.decode_joint_state); those of a
JointTrajectory topic are held as bytes and decoded some thousand at a time (bag_batches: the
batches of a topic are alike, read through numpy views).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from . import cdr
from .bag_batches import decode_trajectories
from .contract import REFERENCE_CHANNELS
from .units import NS_PER_S

JOINT_STATE, TRAJECTORY, REFERENCE_POINTS = "joint_state", "trajectory", "reference"
"""Row kinds: a JointState per row; a batch's points; a reference chunk's points."""


@dataclass(frozen=True)
class _Stamp:
    sec: int
    nanosec: int


@dataclass(frozen=True)
class _Header:
    stamp: _Stamp


@dataclass(frozen=True)
class BatchRow:
    """One row shaped as the JointState it stands for (header.stamp, name, position): what
    BagData.messages gives for a row topic (for callers of the per-message API)."""

    header: _Header
    name: tuple
    position: tuple


@dataclass
class Rows:
    """The rows of one topic in receive order (a stable sort: the rows of a batch stay in order)."""

    recv: np.ndarray          # int64 [n]: receive time [ns] (of the batch the row came in)
    stamp: np.ndarray         # int64 [n]: the row's stamp [ns]
    values: np.ndarray        # float64 [n, w]: the row's values, NaN past its width
    width: np.ndarray         # int64 [n]: number of values of the row
    names: np.ndarray         # int64 [n]: index of the row's channel names in channel_sets
    channel_sets: list        # tuple[str, ...] per index

    def __len__(self) -> int:
        return len(self.recv)

    def first_value(self) -> np.ndarray:
        """values[:, 0] (NaN for a row without values): a one-channel topic's value."""
        if self.values.shape[1] == 0:
            return np.full(len(self), np.nan)
        return self.values[:, 0]

    def groups(self):
        """(channel names, width, row indices) of each kind of row there is."""
        key = self.names * (self.values.shape[1] + 1) + self.width
        for k in np.unique(key):
            idx = np.flatnonzero(key == k)
            yield self.channel_sets[int(self.names[idx[0]])], int(self.width[idx[0]]), idx

    def as_messages(self) -> list:
        """(receive time, BatchRow) per row: the per-message view (slow; for old callers)."""
        vals = self.values.tolist()
        return [(t, BatchRow(_Header(_Stamp(*divmod(st, NS_PER_S))), self.channel_sets[k],
                             tuple(v[:w])))
                for t, st, v, w, k in zip(self.recv.tolist(), self.stamp.tolist(), vals,
                                          self.width.tolist(), self.names.tolist())]


class RowsBuilder:
    """Collects the rows of one topic from its messages' CDR bytes (`add`) into blocks of numpy
    arrays -- a JointTrajectory topic's DECODE_EVERY messages at a time (bag_batches: alike
    messages at once) --; `finish` gives them as Rows. CdrError for bytes that do not parse."""

    DECODE_EVERY = 4096
    """JointTrajectory messages held as bytes until they are decoded together (~10 MB)."""

    def __init__(self, kind: str):
        self.kind = kind
        self.messages = 0
        self._sets: dict[tuple, int] = {}
        self._blocks: list[tuple] = []      # (recv, stamps, values [n, w], widths, names) [n]
        self._times: list[int] = []         # receive times [ns] of the messages pending
        self._pending: list = []            # JointState (stamp, values) / JointTrajectory bytes
        self._pending_key: Optional[tuple] = None

    def _set(self, names: tuple) -> int:
        return self._sets.setdefault(tuple(names), len(self._sets))

    def add(self, t: int, data: bytes) -> None:
        self.messages += 1
        if self.kind == JOINT_STATE:
            stamp, names, values = cdr.decode_joint_state(data)
            key = (self._set(names), len(values))
            if key != self._pending_key:
                self._flush()
                self._pending_key = key
            self._pending.append((stamp, values))
            self._times.append(t)
        else:
            self._pending.append(data)
            self._times.append(t)
            if len(self._pending) >= self.DECODE_EVERY:
                self._flush()

    def _flush(self) -> None:
        if not self._pending:
            return
        t = np.array(self._times, dtype=np.int64)
        if self.kind == JOINT_STATE:
            k, w = self._pending_key
            st = np.array([r[0] for r in self._pending], dtype=np.int64)
            v = np.array([r[1] for r in self._pending], dtype=float).reshape(len(st), w)
            self._blocks.append((t, st, v, np.full(len(st), w), np.full(len(st), k)))
        else:
            counts, st, v, widths, names, sets = decode_trajectories(
                self._pending, self.kind == REFERENCE_POINTS)
            if self.kind == REFERENCE_POINTS:
                sets = [REFERENCE_CHANNELS[:3]] * len(sets)
            ids = np.array([self._set(s) for s in sets], dtype=np.int64)
            self._blocks.append((np.repeat(t, counts), st, v, widths,
                                 ids[names] if len(ids) else names))
        self._pending, self._times = [], []

    def finish(self) -> Rows:
        self._flush()
        blocks = self._blocks
        if not blocks:
            return Rows(*(np.zeros(0, np.int64),) * 2, np.zeros((0, 0)),
                        *(np.zeros(0, np.int64),) * 2, [])
        recv, stamp, widths, names = (np.concatenate([b[i] for b in blocks]) for i in (0, 1, 3, 4))
        w = max(b[2].shape[1] for b in blocks)
        if all(b[2].shape[1] == w for b in blocks):
            values = np.concatenate([b[2] for b in blocks])
        else:   # rows of several widths: NaN past a row's own
            values = np.full((len(stamp), w), np.nan)
            pos = 0
            for b in blocks:
                values[pos:pos + len(b[1]), :b[2].shape[1]] = b[2]
                pos += len(b[1])
        sets = [s for s, _ in sorted(self._sets.items(), key=lambda kv: kv[1])]
        if len(recv) > 1 and np.any(np.diff(recv) < 0):   # recovered parts: merge by receive time
            order = np.argsort(recv, kind="stable")
            return Rows(recv[order], stamp[order], values[order], widths[order], names[order], sets)
        return Rows(recv, stamp, values, widths, names, sets)
