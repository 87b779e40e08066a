"""Reading rosbag2 bags for the analysis: the recorder's (with its split parts) and a native
`ros2 bag record`'s alike -- mcap or sqlite3, bag versions 8 and 9 -- through rosbags' AnyReader.
No rclpy import.

A bag path is a bag directory; the recorder's later parts `<name>_1`, `<name>_2`, … next to it
are read with it. A part that was never closed (its recorder was killed: `<part>.recording` is
still there, or metadata.yaml is missing) is reported in `BagData.lost` with what is lost; an
mcap part is recovered up to its last complete chunk (rosbags writes 1 MiB chunks as they fill),
so the analysis reads up to the kill but for the last ~second or so, and says from when.
"""
from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator, Optional, Sequence

from .bag_writer import OPEN_MARKER, typestore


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
    return data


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


def segments_of_stamps(stamps: Sequence[int]) -> list[tuple[int, int]]:
    """Index ranges [a, b) of runs of non-decreasing stamps (a reset sends the stamp back)."""
    out, a = [], 0
    for i in range(1, len(stamps)):
        if stamps[i] < stamps[i - 1]:
            out.append((a, i))
            a = i
    if stamps:
        out.append((a, len(stamps)))
    return out
