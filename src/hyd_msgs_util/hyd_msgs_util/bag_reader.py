"""Reading rosbag2 bags for the analysis: the recorder's (with its split parts) and a native
`ros2 bag record`'s alike -- mcap or sqlite3, bag versions 8 and 9 -- through rosbags' AnyReader.
Topic names from the contract; no ROS node needed.

A bag path is a bag directory; the recorder's later parts `<name>_1`, `<name>_2`, … next to it
are read with it. A part that was never closed (its recorder was killed: `<part>.recording` is
still there, or metadata.yaml is missing) is reported in `BagData.lost` with what is lost; an
mcap part is recovered up to its last complete chunk (rosbags writes 1 MiB chunks as they fill),
so the analysis reads up to the kill but for the last ~second or so, and says from when
(bag_recover.py).

One pass: `BagStream` gives every wanted message of all parts once, as CDR bytes, in receive-time
order; `read` hands each to its topic's consumer and keeps no list of messages of the 1 kHz
signals: a JointState topic, a batch and a JointTrajectory reference or ground truth are decoded
straight into numpy rows (bag_rows.py), any other topic (status, progress, results, diagnostics:
a few messages a second) is decoded and kept, or -- for `hyd_bag summary` -- only counted.

Batches are read as the rows they carry: since the per-period budget (contract), the loop topics
are recorded from their `/batch` siblings and the reference and ground truth travel as
JointTrajectory. `read` gives the rows of `/hyd/sample/batch` as `/hyd/sample`, of
`/hyd/actuator/pump_voltage/batch` as `/hyd/actuator/pump_voltage`, likewise the controller's
commands; a JointTrajectory `/hyd/reference` as one row per point (x_d, v_d, a_d),
`/hyd/sim/ground_truth` as one row per point -- each with the receive time of its batch. A bag
recorded before (JointState on all of these, one per sample) reads as it always did; where a bag
has both a loop topic and its batches, the batches' rows are taken (every row, reliable) and the
loop topic's own messages are not.
"""
from __future__ import annotations

import heapq
import re
import struct
from pathlib import Path
from typing import Callable, Iterable, Iterator, Optional, Sequence

import numpy as np

from .bag_data import BagData, BagError, TopicStats
from .bag_recover import recover_mcap
from .bag_rows import JOINT_STATE, REFERENCE_POINTS, TRAJECTORY, RowsBuilder
from .bag_writer import OPEN_MARKER, typestore
from .contract import BATCH_OF, GROUND_TRUTH, REFERENCE
from .units import NS_PER_S, S_PER_NS

__all__ = ["BagData", "BagError", "BagStream", "bag_parts", "read", "recover_mcap",
           "segments_of_stamps", "stamp_ns"]

TRAJECTORY_TYPE = "trajectory_msgs/msg/JointTrajectory"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
PROGRESS_EVERY = 20000
"""Messages between two progress calls."""
_BATCH_TOPICS = {b.name: loop for loop, b in BATCH_OF.items()}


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


class BagStream:
    """One pass over the wanted messages of a bag and its parts: iterating gives (topic, type,
    receive time [ns], CDR bytes) in receive-time order, the closed parts' through AnyReader and
    the never-closed parts' recovered, merged. `types` holds every wanted topic of the closed
    parts once iteration started (with or without messages); `parts` and `lost` are complete
    when it ended. `progress(done, total)` is called every PROGRESS_EVERY messages."""

    def __init__(self, path: Path, topics: Optional[Iterable[str]] = None,
                 progress: Optional[Callable[[int, int], None]] = None):
        self.path = Path(path)
        self.wanted = None if topics is None else set(topics)
        if self.wanted is not None:  # a loop topic wanted: its batches carry it
            self.wanted |= {BATCH_OF[t].name for t in self.wanted if t in BATCH_OF}
        self.progress = progress
        all_parts = bag_parts(self.path)
        self.complete = [p for p in all_parts if _complete(p)]
        self.broken = [p for p in all_parts if not _complete(p)]
        self.types: dict[str, str] = {}
        self.parts: list[Path] = []
        self.lost: list[str] = []
        self.typestore = typestore()

    def __iter__(self) -> Iterator[tuple[str, str, int, bytes]]:
        lost: dict[int, str] = {}
        sources = [self._closed()]
        sources += [self._recovered(p, i, lost) for i, p in enumerate(self.broken)]
        yield from (sources[0] if len(sources) == 1 else heapq.merge(*sources, key=lambda m: m[2]))
        self.parts = self.complete + [p for p in self.broken if sorted(p.glob("*.mcap"))]
        self.lost = [lost[i] for i in sorted(lost)]

    def _closed(self) -> Iterator[tuple[str, str, int, bytes]]:
        if not self.complete:
            return
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.rosbag2 import ReaderError
        try:
            with AnyReader(self.complete, default_typestore=self.typestore) as reader:
                self.typestore = reader.typestore   # with the bag's own definitions
                conns = [c for c in reader.connections
                         if self.wanted is None or c.topic in self.wanted]
                for c in conns:
                    self.types[c.topic] = c.msgtype
                if not conns:
                    return   # (an empty selection would mean all of them to AnyReader)
                total = sum(c.msgcount for c in conns)
                done = 0
                for conn, t, raw in reader.messages(connections=conns):
                    yield conn.topic, conn.msgtype, t, raw
                    done += 1
                    if self.progress is not None and done % PROGRESS_EVERY == 0:
                        self.progress(done, total)
        except (ReaderError, AnyReaderError, OSError, ValueError, KeyError) as exc:
            raise BagError(f"{self.path}: unreadable bag ({type(exc).__name__}: {exc})") from exc

    def _recovered(self, part: Path, i: int, lost: dict) -> Iterator[tuple[str, str, int, bytes]]:
        opened = _opened_ns(part)
        since = f" (opened at {opened * S_PER_NS:.3f} s)" if opened else ""
        mcaps = sorted(part.glob("*.mcap"))
        if not mcaps:
            lost[i] = (f"{part.name}: never closed{since} and nothing recoverable "
                       f"(sqlite3 commits at close): everything recorded in it is lost")
            return
        got, last = 0, None
        for topic, msgtype, t, raw in recover_mcap(mcaps[0]):
            if self.wanted is not None and topic not in self.wanted:
                continue
            self.types.setdefault(topic, msgtype)
            got += 1
            last = t if last is None or t > last else last
            yield topic, msgtype, t, raw
        if got:
            lost[i] = (f"{part.name}: never closed{since}; recovered {got} messages up to "
                       f"{last * S_PER_NS:.3f} s (receive time); what was recorded after that is lost")
        else:
            lost[i] = (f"{part.name}: never closed{since}; no complete chunk reached the disk: "
                       f"everything recorded in it is lost")


def _row_kind(topic: str, msgtype: str) -> Optional[str]:
    """How a topic's messages become rows (bag_rows), or None: kept as messages."""
    if msgtype == JOINT_STATE_TYPE:
        return JOINT_STATE
    if msgtype == TRAJECTORY_TYPE:
        if topic == REFERENCE.name:
            return REFERENCE_POINTS
        if topic == GROUND_TRUTH.name or topic in _BATCH_TOPICS:
            return TRAJECTORY
    return None


def read(path: Path, topics: Optional[Iterable[str]] = None,
         progress: Optional[Callable[[int, int], None]] = None, keep: bool = True) -> BagData:
    """The messages of `topics` (None: all) of the bag at `path` and its parts, in one pass (see
    the module docstring). `keep=False`: the topics that are not rows are only counted.
    `progress(done, total)` is called every PROGRESS_EVERY messages."""
    from rosbags.highlevel import AnyReaderError
    stream = BagStream(path, topics, progress)
    stats: dict[str, TopicStats] = {}
    sinks: dict[str, object] = {}
    try:
        for topic, msgtype, t, raw in stream:
            st = stats.get(topic)
            if st is None:
                st = stats[topic] = TopicStats()
                kind = _row_kind(topic, msgtype)
                sinks[topic] = (RowsBuilder(kind) if kind else [] if keep else None)
            st.add(t)
            sink = sinks[topic]
            if type(sink) is list:
                sink.append((t, stream.typestore.deserialize_cdr(raw, msgtype)))
            elif sink is not None:
                sink.add(t, raw)
        return _assemble(stream, stats, sinks)
    except (AnyReaderError, ValueError, KeyError, IndexError, struct.error) as exc:
        if isinstance(exc, BagError):
            raise
        raise BagError(f"{path}: unreadable bag ({type(exc).__name__}: {exc})") from exc


def _assemble(stream: BagStream, stats: dict, sinks: dict) -> BagData:
    """BagData of what the consumers collected; the batches' rows under the loop topics."""
    data = BagData(parts=stream.parts, lost=stream.lost, types=dict(stream.types))
    for topic in stream.types:
        data.stats[topic] = stats.get(topic, TopicStats())
    for topic, sink in sinks.items():
        if isinstance(sink, list):
            data.decoded[topic] = sorted(sink, key=lambda m: m[0]) if _unsorted(sink) else sink
        elif sink is not None:
            rows = sink.finish()
            if topic in _BATCH_TOPICS:
                loop = _BATCH_TOPICS[topic]
                data.rows[loop], data.stats[loop] = rows, TopicStats.of_rows(rows)
                data.types[loop] = f"{JOINT_STATE_TYPE} (rows of {topic})"
                continue
            if topic in data.rows:   # a loop topic whose batches were read: theirs are taken
                continue
            data.rows[topic], data.stats[topic] = rows, TopicStats.of_rows(rows)
    for topic in (GROUND_TRUTH.name, REFERENCE.name):
        if data.types.get(topic) == TRAJECTORY_TYPE:
            data.types[topic] = f"{TRAJECTORY_TYPE} (as rows)"
    return data


def _unsorted(msgs: list) -> bool:
    return any(msgs[i][0] < msgs[i - 1][0] for i in range(1, len(msgs)))


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec


def segments_of_stamps(stamps: Sequence[int], period_ns: Optional[int] = None
                       ) -> list[tuple[int, int]]:
    """Index ranges [a, b) of runs of one sample clock: a reset sends the stamps back (lockstep)
    or -- given the period -- restarts them off the period grid (real time)."""
    s = np.asarray(stamps, dtype=np.int64)
    if len(s) == 0:
        return []
    d = np.diff(s)
    cut = d < 0
    if period_ns:
        cut |= (d % period_ns) != 0
    bounds = [0] + (np.flatnonzero(cut) + 1).tolist() + [len(s)]
    return list(zip(bounds[:-1], bounds[1:]))
