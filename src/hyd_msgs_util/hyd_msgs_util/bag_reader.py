"""Reading rosbag2 bags for the analysis: the recorder's (with its split parts) and a native
`ros2 bag record`'s alike -- mcap or sqlite3, bag versions 8 and 9 -- through rosbags' AnyReader.
Topic names from the contract; no ROS node needed.

A bag path is a bag directory; the recorder's later parts `<name>_1`, `<name>_2`, … next to it
are read with it. A part that was never closed (its recorder was killed: `<part>.recording` is
still there, or metadata.yaml is missing) is reported in `BagData.lost` with what is lost; an
mcap part is recovered up to its last complete chunk (rosbags writes 1 MiB chunks as they fill),
so the analysis reads up to the kill but for the last ~second or so, and says from when.

Batches are read as the rows they carry (`BatchRow`, shaped as the JointState a row was): since
the per-period budget (contract), the loop topics are recorded from their `/batch` siblings and
the reference and ground truth travel as JointTrajectory. `read` gives the rows of
`/hyd/sample/batch` as `/hyd/sample`, of `/hyd/actuator/pump_voltage/batch` as
`/hyd/actuator/pump_voltage`, likewise the controller's commands; a JointTrajectory
`/hyd/reference` as one row per point (x_d, v_d, a_d), `/hyd/sim/ground_truth` as one row per
point -- each with the receive time of its batch. A bag recorded before (JointState on all of
these, one per sample) reads as it always did; where a bag has both a loop topic and its batches,
the batches' rows are taken (every row, reliable) and the loop topic's own messages are not.
"""
from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator, Optional, Sequence

from .bag_writer import OPEN_MARKER, typestore
from .contract import BATCH_OF, GROUND_TRUTH, REFERENCE, REFERENCE_CHANNELS

TRAJECTORY_TYPE = "trajectory_msgs/msg/JointTrajectory"


class BagError(ValueError):
    """A bag that is missing, truncated, or lacks what the analysis needs (the text says which)."""


@dataclass
class BagData:
    """Messages of the wanted topics: topic -> list of (receive time [ns], decoded message)."""

    messages: dict = field(default_factory=dict)
    types: dict = field(default_factory=dict)
    parts: list = field(default_factory=list)
    lost: list = field(default_factory=list)     # human-readable: what could not be read

    def need(self, *topics: str) -> None:
        missing = [t for t in topics if not self.messages.get(t)]
        if missing:
            raise BagError(f"the bag has no messages on {', '.join(missing)} "
                           f"(it has: {', '.join(sorted(t for t, m in self.messages.items() if m)) or 'none'})")


def bag_parts(path: Path) -> list[Path]:
    """The bag directory and the recorder's later parts of it, in order."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    if path.is_file():
        path = path.parent
    pattern = re.compile(re.escape(path.name) + r"_(\d+)$")
    later = sorted(((int(m.group(1)), p) for p in path.parent.iterdir()
                    if p.is_dir() and (m := pattern.match(p.name))), key=lambda x: x[0])
    return [path] + [p for _, p in later]


def _complete(part: Path) -> bool:
    return (part / "metadata.yaml").exists() and not (part.parent / f"{part.name}{OPEN_MARKER}").exists()


def _opened_ns(part: Path) -> Optional[int]:
    marker = part.parent / f"{part.name}{OPEN_MARKER}"
    try:
        return int(marker.read_text().split(":")[1])
    except (OSError, IndexError, ValueError):
        return None


def read(path: Path, topics: Optional[Iterable[str]] = None,
         progress: Optional[Callable[[int, int], None]] = None) -> BagData:
    """Decode the messages of `topics` (None: all) from the bag at `path` and its parts.
    `progress(done, total)` is called every 20000 messages."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import ReaderError

    wanted = None if topics is None else set(topics)
    if wanted is not None:  # a loop topic wanted: its batches carry it
        wanted |= {BATCH_OF[t].name for t in wanted if t in BATCH_OF}
    data = BagData()
    complete, broken = [], []
    for part in bag_parts(path):
        (complete if _complete(part) else broken).append(part)
    ts = typestore()
    if complete:
        try:
            with AnyReader(complete, default_typestore=ts) as reader:
                conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
                total = sum(c.msgcount for c in conns)
                for c in conns:
                    data.types[c.topic] = c.msgtype
                    data.messages.setdefault(c.topic, [])
                done = 0
                for conn, t, raw in reader.messages(connections=conns):
                    data.messages[conn.topic].append((t, reader.deserialize(raw, conn.msgtype)))
                    done += 1
                    if progress is not None and done % 20000 == 0:
                        progress(done, total)
        except (ReaderError, OSError, ValueError, KeyError) as exc:
            raise BagError(f"{path}: unreadable bag ({type(exc).__name__}: {exc})") from exc
        data.parts += complete
    for part in broken:
        opened = _opened_ns(part)
        since = f" (opened at {opened * 1e-9:.3f} s)" if opened else ""
        mcaps = sorted(part.glob("*.mcap"))
        if not mcaps:
            data.lost.append(f"{part.name}: never closed{since} and nothing recoverable "
                             f"(sqlite3 commits at close): everything recorded in it is lost")
            continue
        got = 0
        last = None
        for topic, msgtype, t, raw in recover_mcap(mcaps[0]):
            if wanted is not None and topic not in wanted:
                continue
            data.types[topic] = msgtype
            data.messages.setdefault(topic, []).append((t, ts.deserialize_cdr(raw, msgtype)))
            got += 1
            last = t if last is None or t > last else last
        if got:
            data.lost.append(f"{part.name}: never closed{since}; recovered {got} messages up to "
                             f"{last * 1e-9:.3f} s (receive time); what was recorded after that "
                             f"is lost")
        else:
            data.lost.append(f"{part.name}: never closed{since}; no complete chunk reached the "
                             f"disk: everything recorded in it is lost")
        data.parts.append(part)
    for msgs in data.messages.values():
        msgs.sort(key=lambda m: m[0])
    _rows_of_batches(data)
    return data


@dataclass(frozen=True)
class _Stamp:
    sec: int
    nanosec: int


@dataclass(frozen=True)
class _Header:
    stamp: _Stamp


@dataclass(frozen=True)
class BatchRow:
    """One row of a batch, shaped as the JointState it stands for (header.stamp, name, position)."""

    header: _Header
    name: tuple
    position: tuple


def _row(stamp_ns: int, names, values) -> BatchRow:
    return BatchRow(_Header(_Stamp(*divmod(int(stamp_ns), 1_000_000_000))), tuple(names),
                    tuple(float(v) for v in values))


def _points(msg):
    """(absolute stamp [ns], point) of a JointTrajectory as rosbags decodes it."""
    t0 = stamp_ns(msg)
    for p in msg.points:
        yield t0 + p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec, p


def _rows_of_batches(data: BagData) -> None:
    """Batches -> rows under the per-sample topic names (see module docstring)."""
    for loop_topic, batch in BATCH_OF.items():
        msgs = data.messages.get(batch.name)
        if not msgs:
            continue
        data.messages[loop_topic] = [(t, _row(st, m.joint_names, p.positions))
                                     for t, m in msgs for st, p in _points(m)]
        data.types[loop_topic] = f"sensor_msgs/msg/JointState (rows of {batch.name})"
    for topic in (GROUND_TRUTH.name, REFERENCE.name):
        if data.types.get(topic) != TRAJECTORY_TYPE:
            continue
        if topic == REFERENCE.name:
            rows = [(t, _row(st, REFERENCE_CHANNELS[:3], (p.positions[0], p.velocities[0],
                                                            p.accelerations[0])))
                    for t, m in data.messages[topic] for st, p in _points(m)
                    if len(p.positions) and len(p.velocities) and len(p.accelerations)]
        else:
            rows = [(t, _row(st, m.joint_names, p.positions))
                    for t, m in data.messages[topic] for st, p in _points(m)]
        data.messages[topic] = rows
        data.types[topic] = f"{TRAJECTORY_TYPE} (as rows)"


def recover_mcap(path: Path) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, type, log time [ns], CDR bytes) of every message in the complete chunks of an mcap
    file that was never finished (no summary, no footer). Stops at the first truncated record."""
    blob = Path(path).read_bytes()
    if not blob.startswith(b"\x89MCAP0\r\n"):
        return  # empty or cut inside the header: nothing reached the disk
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}

    def records(buf: bytes, pos: int, end: int):
        while pos + 9 <= end:
            op = buf[pos]
            (size,) = struct.unpack_from("<Q", buf, pos + 1)
            if pos + 9 + size > end:
                return  # truncated: the recorder died while writing this record
            yield op, buf[pos + 9:pos + 9 + size]
            pos += 9 + size

    def string(buf: bytes, pos: int) -> tuple[str, int]:
        (n,) = struct.unpack_from("<I", buf, pos)
        return buf[pos + 4:pos + 4 + n].decode(), pos + 4 + n

    def inner(op: int, rec: bytes):
        if op == 0x03:                     # schema: id, name, encoding, data
            (sid,) = struct.unpack_from("<H", rec, 0)
            schemas[sid], _ = string(rec, 2)
        elif op == 0x04:                   # channel: id, schema id, topic, encoding, metadata
            cid, sid = struct.unpack_from("<HH", rec, 0)
            topic, _ = string(rec, 4)
            channels[cid] = (topic, schemas.get(sid, ""))
        elif op == 0x05:                   # message: channel, sequence, log time, publish time
            cid, _, log_time, _ = struct.unpack_from("<HIQQ", rec, 0)
            if cid in channels:
                topic, msgtype = channels[cid]
                return topic, msgtype, log_time, bytes(rec[22:])
        return None

    for op, rec in records(blob, 8, len(blob)):
        if op == 0x06:                     # chunk: start, end, size, crc, compression, data
            pos = 28
            compression, pos = string(rec, pos)
            (clen,) = struct.unpack_from("<Q", rec, pos)
            body = rec[pos + 8:pos + 8 + clen]
            if compression:
                from rosbags.rosbag2.storage_mcap import decompress
                (usize,) = struct.unpack_from("<Q", rec, 16)
                body = decompress(body, compression, usize, 0)
            for iop, irec in records(body, 0, len(body)):
                got = inner(iop, irec)
                if got:
                    yield got
        else:
            got = inner(op, rec)
            if got:
                yield got


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def segments_of_stamps(stamps: Sequence[int], period_ns: Optional[int] = None
                       ) -> list[tuple[int, int]]:
    """Index ranges [a, b) of runs of one sample clock: a reset sends the stamps back (lockstep)
    or -- given the period -- restarts them off the period grid (real time)."""
    out, a = [], 0
    for i in range(1, len(stamps)):
        d = int(stamps[i]) - int(stamps[i - 1])
        if d < 0 or (period_ns and d % period_ns):
            out.append((a, i))
            a = i
    if stamps:
        out.append((a, len(stamps)))
    return out
