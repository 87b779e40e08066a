"""Recovering what reached the disk of an mcap bag file that was never finished (its recorder was
killed, or the disk ran full): the messages of its complete records (bag_reader). No rclpy
import; times in integer ns."""
from __future__ import annotations

import struct
from pathlib import Path
from typing import Iterator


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
