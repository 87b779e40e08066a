"""What one pass over a bag leaves for the analysis (bag_reader.read): per topic its message count
and receive-time span, the rows of its JointState-like topics as numpy arrays (bag_rows.Rows),
and the decoded messages of the few event topics kept (status, progress, results, diagnostics).
No rclpy import; times in integer ns."""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Optional

from .bag_rows import Rows
from .units import S_PER_NS


class BagError(ValueError):
    """A bag that is missing, truncated, or lacks what the analysis needs (the text says which)."""


@dataclass
class TopicStats:
    """Messages of a topic (rows, for a row topic) and their first and last receive time [ns]."""

    count: int = 0
    first: Optional[int] = None
    last: Optional[int] = None

    def add(self, t: int) -> None:
        self.count += 1
        if self.first is None or t < self.first:
            self.first = t
        if self.last is None or t > self.last:
            self.last = t

    @classmethod
    def of_rows(cls, rows: Rows) -> "TopicStats":
        n = len(rows)
        return cls(n, int(rows.recv[0]) if n else None, int(rows.recv[-1]) if n else None)

    @property
    def span_s(self) -> float:
        """s from the first to the last (0 for fewer than two)."""
        return (self.last - self.first) * S_PER_NS if self.count > 1 else 0.0


@dataclass
class BagData:
    """The wanted topics of a bag, read in one pass (see the module docstring)."""

    stats: dict = field(default_factory=dict)      # topic -> TopicStats (every topic read)
    rows: dict = field(default_factory=dict)       # topic -> Rows (JointState-like topics)
    decoded: dict = field(default_factory=dict)    # topic -> [(receive time [ns], message)]
    types: dict = field(default_factory=dict)
    parts: list = field(default_factory=list)
    lost: list = field(default_factory=list)       # human-readable: what could not be read

    def count(self, topic: str) -> int:
        st = self.stats.get(topic)
        return st.count if st is not None else 0

    def need(self, *topics: str) -> None:
        missing = [t for t in topics if not self.count(t)]
        if missing:
            have = sorted(t for t in self.stats if self.count(t))
            raise BagError(f"the bag has no messages on {', '.join(missing)} "
                           f"(it has: {', '.join(have) or 'none'})")

    def rows_of(self, topic: str) -> Rows:
        """The rows of `topic` (BagError if it has none, or is not a row topic)."""
        self.need(topic)
        if topic not in self.rows:
            raise BagError(f"{topic} is {self.types.get(topic, '?')}, not JointState rows")
        return self.rows[topic]

    def decoded_of(self, topic: str) -> list:
        """The decoded messages of a topic kept as messages (BagError if it has none, or was
        only counted: read with keep=False)."""
        self.need(topic)
        if topic not in self.decoded:
            raise BagError(f"{topic} was not kept as messages ({self.types.get(topic, '?')})")
        return self.decoded[topic]

    @property
    def messages(self) -> Mapping:
        """topic -> [(receive time [ns], message)] as before the rows: a row topic's rows as
        BatchRow (header.stamp, name, position), built when asked for -- slow; the analyses take
        `rows` and `decoded`."""
        if not hasattr(self, "_view"):
            self._view = _MessageView(self)
        return self._view


class _MessageView(Mapping):
    def __init__(self, data: BagData):
        self._data, self._built = data, {}

    def __getitem__(self, topic: str) -> list:
        if topic in self._data.decoded:
            return self._data.decoded[topic]
        if topic not in self._built:
            self._built[topic] = self._data.rows[topic].as_messages()
        return self._built[topic]

    def __iter__(self):
        rows, decoded = self._data.rows, self._data.decoded
        return iter(list(rows) + [t for t in decoded if t not in rows])

    def __len__(self) -> int:
        return len(set(self._data.rows) | set(self._data.decoded))
