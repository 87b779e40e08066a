"""The loop's messages as CDR bytes, without rclpy's Python message objects. No rclpy import.

On the loop's core rclpy's message conversion is a good part of what a message costs: building a
JointState, converting it to C and serializing it takes ~20 us, deserializing and converting back
~35 us, a 20-point JointTrajectory ~250 us each way (measured here) -- against a few us for
packing the same bytes with `struct`. The loop's processes therefore publish their messages
pre-serialized (`Publisher.publish(bytes)`) and take them raw (`create_subscription(...,
raw=True)`): the 1 kHz JointStates (sample, pump commands) and the 50 Hz JointTrajectories they
send or read (batches, reference chunks). The bytes are the standard types', as rclpy serializes
them (tested against rclpy.serialization both ways): any ROS 2 tool or node reads them as usual.

Plain CDR (XCDR1), little-endian when encoding; alignment is counted from the end of the 4-byte
encapsulation header, 8-byte values aligned to 8, an empty sequence has no element to align.
- sensor_msgs/JointState: header (stamp: int32 sec, uint32 nanosec; frame_id string), name
  (sequence<string>), position, velocity, effort (sequence<double>).
- trajectory_msgs/JointTrajectory: header, joint_names (sequence<string>), points
  (sequence<JointTrajectoryPoint: positions, velocities, accelerations, effort
  (sequence<double>), time_from_start (int32 sec, uint32 nanosec)>).
Decoding takes either byte order and raises CdrError for bytes that do not parse.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from functools import lru_cache
from typing import Sequence

from .units import NS_PER_S

CDR_BE, CDR_LE = b"\x00\x00", b"\x00\x01"
_U32 = struct.Struct("<I")


class CdrError(ValueError):
    """Bytes that are not the serialized message expected (the text says where it went wrong)."""


def _align(offset: int, n: int) -> int:
    """`offset` (counted from the start of the CDR stream) rounded up to a multiple of n."""
    return (offset + n - 1) // n * n


# ----------------------------------------------------------------------------- writing
class _Writer:
    """Little-endian CDR stream (after the encapsulation header)."""

    def __init__(self) -> None:
        self.buf = bytearray()

    def pad(self, n: int) -> None:
        self.buf += b"\x00" * (_align(len(self.buf), n) - len(self.buf))

    def u32(self, v: int) -> None:
        self.pad(4)
        self.buf += _U32.pack(v)

    def stamp(self, t_ns: int) -> None:
        self.pad(4)
        self.buf += struct.pack("<iI", *divmod(int(t_ns), NS_PER_S))

    def string(self, text: str) -> None:
        data = text.encode() + b"\x00"
        self.u32(len(data))
        self.buf += data

    def strings(self, texts: Sequence[str]) -> None:
        self.u32(len(texts))
        for t in texts:
            self.string(t)

    def doubles(self, values: Sequence[float]) -> None:
        self.u32(len(values))
        if values:
            self.pad(8)
            self.buf += struct.pack(f"<{len(values)}d", *values)

    def payload(self) -> bytes:
        return CDR_LE + b"\x00\x00" + bytes(self.buf)


@lru_cache(maxsize=64)
def _joint_state_template(frame_id: str, names: tuple[str, ...]) -> tuple[bytes, int]:
    """What follows the stamp of a JointState with these names -- frame_id and names -- and the
    padding between the positions' count and their doubles."""
    w = _Writer()
    w.stamp(0)
    w.string(frame_id)
    w.strings(names)
    w.u32(0)
    pad = _align(len(w.buf), 8) - len(w.buf)
    return bytes(w.buf[8:-4]), pad


def encode_joint_state(stamp_ns: int, names: Sequence[str], values: Sequence[float],
                       frame_id: str = "") -> bytes:
    """A JointState (header.stamp = stamp_ns, name = names, position = values; velocity and
    effort empty), serialized. The 1 kHz path: the fixed part is made once per set of names."""
    if len(names) != len(values):
        raise CdrError(f"{len(names)} names but {len(values)} values")
    fixed, pad = _joint_state_template(frame_id, tuple(names))
    sec, nsec = divmod(int(stamp_ns), NS_PER_S)
    n = len(values)
    if n == 0:
        pad = 0
    # after the doubles the stream is 8-aligned: velocity's and effort's counts need no padding
    return b"".join((CDR_LE, b"\x00\x00", struct.pack("<iI", sec, nsec), fixed,
                     _U32.pack(n), b"\x00" * pad, struct.pack(f"<{n}dII", *values, 0, 0)))


@dataclass(frozen=True)
class TrajectoryPoint:
    """One JointTrajectoryPoint: per-joint values and its time from the header's stamp [ns]."""

    time_from_start_ns: int
    positions: tuple[float, ...] = ()
    velocities: tuple[float, ...] = ()
    accelerations: tuple[float, ...] = ()
    effort: tuple[float, ...] = ()


def encode_joint_trajectory(stamp_ns: int, joint_names: Sequence[str],
                            points: Sequence[TrajectoryPoint], frame_id: str = "") -> bytes:
    """A JointTrajectory, serialized."""
    w = _Writer()
    w.stamp(stamp_ns)
    w.string(frame_id)
    w.strings(joint_names)
    w.u32(len(points))
    buf = w.buf
    pack_into_u32 = _U32.pack
    for p in points:  # inlined _Writer calls: this runs for every row of every batch
        for seq in (p.positions, p.velocities, p.accelerations, p.effort):
            n = len(seq)
            buf += pack_into_u32(n)               # the stream is 4-aligned here
            if n:
                if len(buf) % 8:
                    buf += b"\x00\x00\x00\x00"
                buf += struct.pack(f"<{n}d", *seq)
        if p.time_from_start_ns < 0:
            raise CdrError("time_from_start must not be negative")
        buf += struct.pack("<iI", *divmod(p.time_from_start_ns, NS_PER_S))
    return w.payload()


# ----------------------------------------------------------------------------- reading
class _Reader:
    def __init__(self, data: bytes):
        data = bytes(data)
        if len(data) < 12 or data[:2] not in (CDR_LE, CDR_BE):
            raise CdrError("not a plain CDR payload")
        self.e = "<" if data[:2] == CDR_LE else ">"
        self.body = memoryview(data)[4:]
        self.pos = 0

    def u32(self) -> int:
        self.pos = _align(self.pos, 4)
        (v,) = struct.unpack_from(self.e + "I", self.body, self.pos)
        self.pos += 4
        return v

    def stamp(self) -> int:
        self.pos = _align(self.pos, 4)
        sec, nsec = struct.unpack_from(self.e + "iI", self.body, self.pos)
        self.pos += 8
        return sec * NS_PER_S + nsec

    def string(self) -> str:
        n = self.u32()
        if n < 1 or self.pos + n > len(self.body) or self.body[self.pos + n - 1] != 0:
            raise CdrError("a string is not terminated")
        text = bytes(self.body[self.pos:self.pos + n - 1]).decode()
        self.pos += n
        return text

    def strings(self) -> tuple[str, ...]:
        """A sequence of strings; matched against those seen before (a topic sends the same
        names each time), parsed only if new."""
        start = _align(self.pos, 4)
        for little, blob, known in _KNOWN:
            if little == (self.e == "<") and self.body[start:start + len(blob)] == blob:
                self.pos = start + len(blob)
                return known
        names = tuple(self.string() for _ in range(self.u32()))
        if len(_KNOWN) < _KNOWN_MAX:
            _KNOWN.append((self.e == "<", bytes(self.body[start:self.pos]), names))
        return names

    def doubles(self) -> tuple[float, ...]:
        n = self.u32()
        if not n:
            return ()
        self.pos = _align(self.pos, 8)
        values = struct.unpack_from(f"{self.e}{n}d", self.body, self.pos)
        self.pos += 8 * n
        return values


_KNOWN: list[tuple[bool, bytes, tuple[str, ...]]] = []
"""Name sequences seen (little-endian?, their bytes, the names)."""
_KNOWN_MAX = 16


def decode_joint_state(data: bytes) -> tuple[int, tuple[str, ...], tuple[float, ...]]:
    """(header.stamp [ns], name, position) of a serialized JointState. Velocity and effort are
    checked for a well-formed length and otherwise not read (the loop's messages carry none)."""
    try:
        r = _Reader(data)
        stamp = r.stamp()
        r.string()
        names = r.strings()
        values = r.doubles()
        r.doubles()
        r.doubles()
    except (struct.error, UnicodeDecodeError) as exc:
        raise CdrError(f"not a serialized JointState ({exc})") from None
    return stamp, names, values


def decode_joint_trajectory(data: bytes) -> tuple[int, tuple[str, ...], list[TrajectoryPoint]]:
    """(header.stamp [ns], joint_names, points) of a serialized JointTrajectory."""
    try:
        r = _Reader(data)
        stamp = r.stamp()
        r.string()
        names = r.strings()
        points = []
        body, e = r.body, r.e
        u32, dur = struct.Struct(e + "I"), struct.Struct(e + "iI")
        pos = _align(r.pos, 4)
        (count,) = u32.unpack_from(body, pos)
        pos += 4
        for _ in range(count):  # inlined _Reader calls: this runs for every row of every batch
            seqs = []
            for _ in range(4):
                (n,) = u32.unpack_from(body, pos)  # 4-aligned here
                pos += 4
                if n:
                    pos += pos % 8
                    seqs.append(struct.unpack_from(f"{e}{n}d", body, pos))
                    pos += 8 * n
                else:
                    seqs.append(())
            sec, nsec = dur.unpack_from(body, pos)
            pos += 8
            if sec < 0:
                raise CdrError(f"a point's time_from_start is negative ({sec} s)")
            points.append(TrajectoryPoint(sec * NS_PER_S + nsec, *seqs))
    except (struct.error, UnicodeDecodeError) as exc:
        raise CdrError(f"not a serialized JointTrajectory ({exc})") from None
    return stamp, names, points
