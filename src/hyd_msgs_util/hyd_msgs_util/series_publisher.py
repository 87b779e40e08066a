"""Publishing a 1 kHz signal in batches (batching.Batcher) on its contract topic.

A node adds one row per period with `add`; the batches go out as `trajectory_msgs/JointTrajectory`
(messages.series_bytes, pre-serialized) when full, at a clock restart, and -- from `poll`, which the node calls
from a timer it has anyway -- when the oldest row has waited `max_age_s` (contract.BATCH_INTERVAL_S
by default 20 ms per batch, 50 messages a second).
"""
from __future__ import annotations

import threading
import time
from typing import Sequence

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory

from . import messages
from .batching import Batcher, batch_size
from .contract import BATCH_INTERVAL_S, CLOCK, Topic
from .units import NS_PER_S


class SeriesPublisher:
    def __init__(self, node: Node, topic: Topic, names: Sequence[str], period_ns: int,
                 max_age_s: float = 0.1):
        self.names = list(names)
        self.topic = topic
        self.batcher = Batcher(period_ns, batch_size(NS_PER_S / period_ns, BATCH_INTERVAL_S), max_age_s)
        self._pub = node.create_publisher(JointTrajectory, topic.name, topic.qos)
        self._context = node.context
        self._lock = threading.Lock()
        self.published = 0

    def add(self, stamp_ns: int, values: Sequence[float]) -> None:
        """One row: the values (in `names` order) at `stamp_ns`."""
        with self._lock:
            for rows in self.batcher.add(stamp_ns, values, time.monotonic()):
                self._send(rows)

    def poll(self) -> None:
        """Send the open batch if it waited too long (a loop that stopped or waits)."""
        with self._lock:
            rows = self.batcher.due(time.monotonic())
            if rows:
                self._send(rows)

    def flush(self) -> None:
        with self._lock:
            rows = self.batcher.flush()
            if rows:
                self._send(rows)

    def _send(self, rows) -> None:
        if not self._context.ok():
            return  # shutting down (a signal): the publisher is going away
        self._pub.publish(messages.series_bytes(self.names, rows))
        self.published += 1


class ClockPublisher:
    """Lockstep: simulated time on /clock, from the node that sends the samples -- every
    contract.BATCH_INTERVAL_S of it and at once when the sample clock goes back (a reset), not
    every period: the watchdogs that read it act on tens of milliseconds. The samples' sender is
    the clock's sender so that a node never has the one without the other (a restarted virtual rig
    behind the I/O bridge is a new DDS participant: its own /clock reached the controller only
    after discovery, ~2 s later, and the controller judged the bridge's new samples stale
    against the old time)."""

    def __init__(self, node: Node):
        self._pub = node.create_publisher(Clock, CLOCK.name, CLOCK.qos)
        self._every_ns = int(round(BATCH_INTERVAL_S * NS_PER_S))
        self._sent: int | None = None

    def tick(self, stamp_ns: int) -> None:
        """The simulated time is now `stamp_ns` (a sample of that stamp goes out)."""
        last = self._sent
        if last is None or stamp_ns < last or stamp_ns - last >= self._every_ns:
            self._pub.publish(Clock(clock=messages.time_from_ns(stamp_ns)))
            self._sent = stamp_ns
