"""The loop's data for the desk's plots: the 50 Hz batches of samples, reference and commands
into the PlotWindow (never the 1 kHz loop topics: the desk adds no message to the loop's period).
A malformed batch is skipped and said (throttled); the window is shared with the web server's
thread under `lock`."""
from __future__ import annotations

import math
import threading

from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

from hyd_msgs_util import contract, messages

from .plot_window import PlotWindow


class PlotFeed:
    """Subscribes `node` to the three batch topics; `window` holds what came."""

    def __init__(self, node: Node):
        self.log = node.get_logger()
        self.window = PlotWindow()
        self.lock = threading.Lock()
        for topic, handler in ((contract.SAMPLE_BATCH, self._on_samples),
                               (contract.REFERENCE, self._on_reference),
                               (contract.PUMP_VOLTAGE_BATCH, self._on_commands)):
            node.create_subscription(JointTrajectory, topic.name, handler, topic.qos, raw=True)

    def _on_samples(self, data: bytes) -> None:
        try:
            samples = messages.samples_from_batch(data)
        except messages.MessageError as exc:
            self.log.warning(f"ignoring a sample batch: {exc}", throttle_duration_sec=5.0)
            return
        rows = [(s.x, s.p_a, math.nan if s.p_b is None else s.p_b, s.p_l, s.alpha,
                 float(s.end_left), float(s.end_right)) for s in samples]
        with self.lock:
            self.window.add_samples([s.stamp_ns for s in samples], rows)

    def _on_reference(self, data: bytes) -> None:
        try:
            points = messages.reference_chunk_from_bytes(data)
        except messages.MessageError as exc:
            self.log.warning(f"ignoring a reference chunk: {exc}", throttle_duration_sec=5.0)
            return
        with self.lock:
            self.window.add_reference([p[0] for p in points], [p[1][0] for p in points])

    def _on_commands(self, data: bytes) -> None:
        try:
            _, rows = messages.series_from_bytes(data, [contract.PUMP_CHANNEL])
        except messages.MessageError as exc:
            self.log.warning(f"ignoring a command batch: {exc}", throttle_duration_sec=5.0)
            return
        with self.lock:
            self.window.add_command([r[0] for r in rows], [r[1][0] for r in rows])
