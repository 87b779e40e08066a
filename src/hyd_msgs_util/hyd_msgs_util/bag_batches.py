"""The rows of many recorded JointTrajectory messages (batches, reference chunks, ground truth)
decoded at once into numpy (bag_rows.RowsBuilder). No rclpy import; times in integer ns.

A topic's batches are alike: the same joint names, the same number of points, each point the
same number of positions (the other sequences empty) -- so the same length in bytes, and every
field at the same offset. The messages of one length are joined into one byte array (a row per
message), checked to agree with the first one on every byte that is not a value or a time
(encapsulation, frame_id, names, point count, the sequences' lengths), and read through strided
numpy views: per message and point, the stamp (header.stamp + time_from_start) and the values.
A message that does not agree, or whose points are not laid out alike, is decoded point by point
(cdr.decode_joint_trajectory), to the same rows.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from functools import lru_cache
from typing import Optional, Sequence

import numpy as np

from . import cdr
from .units import NS_PER_S

SEC = NS_PER_S


@dataclass(frozen=True)
class _Template:
    """How the messages like this one are laid out (offsets count from the encapsulation)."""

    e: str                       # byte order: "<" or ">"
    names: tuple
    count: int                   # points per message
    counts: tuple                # the four sequences' lengths of every point
    segments: tuple              # (offset of the first point, points, point layout) ...
    fixed: np.ndarray            # byte offsets every message must share with this one


def decode_trajectories(datas: Sequence[bytes], reference: bool):
    """(points per message [m], row stamps [n], values [n, w], widths [n], name index [n], name
    sets) of serialized JointTrajectory messages, rows in message order: positions per point, or
    for a reference (x_d, v_d, a_d) of every point that has all three. CdrError for bytes that do
    not parse."""
    by_length: dict[int, list[int]] = {}
    for i, d in enumerate(datas):
        by_length.setdefault(len(d), []).append(i)
    pieces = []
    for length, idx in by_length.items():
        idx = np.array(idx)
        tpl = _template(datas[idx[0]], reference)
        single = idx
        if tpl is not None:
            joined = b"".join([datas[i] for i in idx])
            arr = np.frombuffer(joined, np.uint8).reshape(len(idx), length)
            same = np.all(arr[:, tpl.fixed] == arr[0, tpl.fixed], axis=1)
            if not same.all():
                arr, single = np.ascontiguousarray(arr[same]), idx[~same]
            else:
                single = idx[:0]
            pieces.append((idx[same],) + _decode_alike(arr, tpl, reference))
        for i in single:
            names, stamps, values, widths = single_trajectory_rows(datas[i], reference)
            pieces.append((np.array([i]), stamps[None], values[None],
                           None if widths is None else widths[None], names))
    return _assemble(len(datas), pieces)


def _assemble(m: int, pieces: list):
    """The pieces' rows in message order."""
    counts = np.zeros(m, np.int64)
    for idx, stamps, *_ in pieces:
        counts[idx] = stamps.shape[1]
    starts = np.concatenate([[0], np.cumsum(counts)])
    n = int(starts[-1])
    w = max((p[2].shape[2] for p in pieces), default=0)
    stamp = np.zeros(n, np.int64)
    ragged = any(p[2].shape[2] != w for p in pieces)
    values = np.full((n, w), np.nan) if ragged else np.empty((n, w))   # NaN past a row's width
    widths = np.zeros(n, np.int64)
    names = np.zeros(n, np.int64)
    sets: dict[tuple, int] = {}
    for idx, st, v, wd, nm in pieces:
        c = st.shape[1]
        rows = (starts[idx][:, None] + np.arange(c)).ravel()
        stamp[rows] = st.ravel()
        values[rows, :v.shape[2]] = v.reshape(len(rows), v.shape[2])
        widths[rows] = v.shape[2] if wd is None else wd.ravel()
        names[rows] = sets.setdefault(tuple(nm), len(sets))
    return counts, stamp, values, widths, names, list(sets)


def _decode_alike(arr: np.ndarray, tpl: _Template, reference: bool):
    """(stamps [m, points], values [m, points, w], None, names) of messages laid out as `tpl`,
    one per row of `arr`."""
    m, length = arr.shape
    e = tpl.e
    if tpl.count == 0 or reference and not all(tpl.counts[:3]):   # no rows (a point lacks a_d...)
        return np.zeros((m, 0), np.int64), np.zeros((m, 0, 3 if reference else 0)), None, tpl.names
    t0 = (np.ndarray((m,), e + "i4", arr, 4, (length,)).astype(np.int64) * SEC
          + np.ndarray((m,), e + "u4", arr, 8, (length,)))
    secs, nsecs, seqs = [], [], []
    for start, n, (_, seq_at, sec_at, size) in tpl.segments:
        secs.append(np.ndarray((m, n), e + "i4", arr, start + sec_at, (length, size)))
        nsecs.append(np.ndarray((m, n), e + "u4", arr, start + sec_at + 4, (length, size)))
        seqs.append([np.ndarray((m, n, k), e + "f8", arr, start + at, (length, size, 8))
                     for at, k in seq_at])
    sec, nsec = np.concatenate(secs, axis=1), np.concatenate(nsecs, axis=1)
    stamps = t0[:, None] + sec.astype(np.int64) * SEC + nsec
    if reference:
        cols = [np.concatenate([s[i][:, :, 0] for s in seqs], axis=1) for i in range(3)]
        return stamps, np.stack(cols, axis=2).astype(float), None, tpl.names
    if tpl.counts[0]:
        return stamps, np.concatenate([s[0] for s in seqs], axis=1).astype(float), None, tpl.names
    return stamps, np.zeros((m, tpl.count, 0)), None, tpl.names


def _template(data: bytes, reference: bool) -> Optional[_Template]:
    """The layout of `data` if its points are laid out alike (None: decode it point by point);
    CdrError if it does not parse."""
    try:
        r = cdr._Reader(data)   # the package's CDR reader: header and names
        r.stamp()
        r.string()
        names = r.strings()
        pos = cdr._align(r.pos, 4)
        (count,) = struct.unpack_from(r.e + "I", r.body, pos)
        pos += 4
        if count == 0:
            return _Template(r.e, names, 0, (0, 0, 0, 0), (), np.r_[0:4, 12:4 + pos])
        counts, size0 = _walk_point(r.body, pos, r.e)
    except (struct.error, UnicodeDecodeError) as exc:
        raise cdr.CdrError(f"not a serialized JointTrajectory ({exc})") from None
    if (pos + size0) % 8 == pos % 8 or count == 1:
        segments = [(pos, count)]
    else:        # the first point's padding differs from the others'
        segments = [(pos, 1), (pos + size0, count - 1)]
    out, fixed = [], [np.r_[0:4, 12:4 + pos]]
    words = np.frombuffer(data, r.e + "u4", len(data) // 4)
    for start, n in segments:
        layout = _point_layout(start % 8, counts)
        size = layout[3]
        if n > 1 and size % 8 or start + n * size > len(r.body):
            return None   # the points' layout alternates, or the bytes end before them
        at = 4 + start + np.arange(n)[:, None] * size + 4 * layout[0][None, :]   # [n, 4]
        if np.any(words[at // 4] != counts):
            return None   # the points differ in shape
        fixed.append((at.ravel()[:, None] + np.arange(4)).ravel())
        out.append((4 + start, n, layout))
    return _Template(r.e, names, count, counts, tuple(out), np.concatenate(fixed))


def _walk_point(body, pos: int, e: str) -> tuple[tuple[int, ...], int]:
    """The four sequence lengths of the point at `pos` (4-aligned) and its size in bytes."""
    p = pos
    counts = []
    for _ in range(4):
        (n,) = struct.unpack_from(e + "I", body, p)
        p += 4
        if n:
            p += p % 8 + 8 * n
        counts.append(n)
    struct.unpack_from(e + "iI", body, p)   # the time_from_start is there
    return tuple(counts), p + 8 - pos


@lru_cache(maxsize=64)
def _point_layout(misalign: int, counts: tuple[int, ...]):
    """Where the fields of a JointTrajectoryPoint with these sequence lengths lie, from its start
    `misalign` (0 or 4) bytes past an 8-byte boundary: the lengths' word indices, (offset,
    length) of each non-empty sequence's doubles, the time_from_start's offset, the size."""
    count_at, seq_at = [], []
    p = misalign
    for n in counts:
        count_at.append((p - misalign) // 4)
        p += 4
        if n:
            p += p % 8
            seq_at.append((p - misalign, n))
            p += 8 * n
    return np.array(count_at), tuple(seq_at), p - misalign, p + 8 - misalign


def single_trajectory_rows(data: bytes, reference: bool):
    """(joint names, row stamps [n], values [n, w], None or the rows' widths if they differ) of
    one serialized JointTrajectory, point by point (cdr.decode_joint_trajectory)."""
    t0, names, points = cdr.decode_joint_trajectory(data)
    widths = None
    if reference:
        points = [p for p in points if p.positions and p.velocities and p.accelerations]
        values = [(p.positions[0], p.velocities[0], p.accelerations[0]) for p in points]
        w = 3
    else:
        values = [p.positions for p in points]
        w = len(values[0]) if values else 0
        if any(len(v) != w for v in values):   # ragged: pad to the widest, NaN past a row's width
            widths = np.array([len(v) for v in values], dtype=np.int64)
            w = int(widths.max())
            values = [tuple(v) + (np.nan,) * (w - len(v)) for v in values]
    stamps = np.array([t0 + p.time_from_start_ns for p in points], dtype=np.int64)
    return names, stamps, np.array(values, dtype=float).reshape(len(points), w), widths
