"""Writing rosbag2 bags with rosbags: what the recorder node needs, without rclpy.

`SplitBagWriter` writes serialized (CDR) messages as they arrive to a rosbag2 bag -- mcap storage
by default, as Jazzy's `ros2 bag record`, or sqlite3 -- with the Jazzy message definitions from
rosbags' typestore. rosbags writes one storage file per bag, so a split (by size or duration)
closes the bag and opens the next, `<name>_1`, `<name>_2`, … in the same directory; each part is a
complete bag. rosbags holds a part's messages in memory and writes them, with metadata.yaml, when
it is closed: after a SIGKILL the open part is lost, the closed parts are intact, and the
`<part>.recording` marker tells the analysis which part was lost and from when (bag_reader.py).
Splitting by duration (config/recorder.yaml: 30 s) bounds what a SIGKILL can take.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from .units import NS_PER_S

STORAGES = ("mcap", "sqlite3")
OPEN_MARKER = ".recording"
"""`<part>.recording` next to a part being written; left behind by a recorder that was killed."""


class BagWriteError(RuntimeError):
    """The bag cannot be created or written (the text says where and why)."""


def typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def bag_name(prefix: str, now: Optional[float] = None) -> str:
    """`<prefix>_YYYYmmdd-HHMMSS` (local time), as rosbag2 names bags."""
    return f"{prefix}_{time.strftime('%Y%m%d-%H%M%S', time.localtime(now))}"


@dataclass
class TopicCount:
    received: int = 0
    written: int = 0
    bytes: int = 0


@dataclass
class SplitBagWriter:
    """A bag in `directory`/`name` (then `name_1`, …), split when a part exceeds `max_bytes` or
    `max_duration_s` (0: never). `topics` maps topic name -> message type name."""

    directory: Path
    name: str
    topics: dict
    storage: str = "mcap"
    max_bytes: int = 0
    max_duration_s: float = 0.0
    counts: dict = field(default_factory=dict)
    parts: list = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.storage not in STORAGES:
            raise BagWriteError(f"storage must be one of {', '.join(STORAGES)}, got {self.storage!r}")
        self.directory = Path(self.directory)
        self._ts = typestore()
        for topic, msgtype in self.topics.items():
            if msgtype not in self._ts.types:
                raise BagWriteError(f"{topic}: type {msgtype} is not in the Jazzy typestore")
            self.counts[topic] = TopicCount()
        self._writer = None
        self._conns: dict = {}
        self._part_bytes = 0
        self._part_start_ns: Optional[int] = None
        self._open()

    @property
    def path(self) -> Path:
        """The part being written."""
        return self.parts[-1]

    def _open(self) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer
        n = len(self.parts)
        path = self.directory / (self.name if n == 0 else f"{self.name}_{n}")
        if path.exists():
            raise BagWriteError(f"{path} exists: a bag is never overwritten")
        self.directory.mkdir(parents=True, exist_ok=True)
        plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
        try:
            writer = Writer(path, version=9, storage_plugin=plugin)
            writer.open()
            conns = {t: writer.add_connection(t, m, typestore=self._ts) for t, m in self.topics.items()}
        except Exception as exc:  # noqa: BLE001 -- rosbags raises its own and OS errors
            raise BagWriteError(f"cannot open {path}: {exc}") from exc
        self._writer, self._conns = writer, conns
        self.parts.append(path)
        # rosbags writes a part's messages and metadata only when it is closed: this marker says,
        # after a SIGKILL, which part was lost and from when (removed at close)
        (self.directory / f"{path.name}{OPEN_MARKER}").write_text(
            f"opened_ns: {time.time_ns()}\n")
        self._part_bytes = 0
        self._part_start_ns = None

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """One serialized message, stamped with its receive time [ns]."""
        c = self.counts[topic]
        c.received += 1
        if self._part_start_ns is None:
            self._part_start_ns = timestamp_ns
        elif self._due(timestamp_ns):
            self._close_part()
            self._open()
            self._part_start_ns = timestamp_ns
        self._writer.write(self._conns[topic], timestamp_ns, data)
        c.written += 1
        c.bytes += len(data)
        self._part_bytes += len(data)

    def _due(self, timestamp_ns: int) -> bool:
        if self.max_bytes and self._part_bytes >= self.max_bytes:
            return True
        return bool(self.max_duration_s and
                    timestamp_ns - self._part_start_ns >= self.max_duration_s * NS_PER_S)

    def _close_part(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
            (self.directory / f"{self.path.name}{OPEN_MARKER}").unlink(missing_ok=True)

    def close(self) -> None:
        """Close the open part (writes its metadata.yaml). Idempotent."""
        self._close_part()
