"""ROS node `recorder`: the graph's topics into a rosbag2 bag, with rosbags' writer.

    ros2 run hyd_msgs_util recorder [--ros-args -p storage:=sqlite3 -p topics:=/hyd/sample,/clock]

- `topics` (default: every topic of the contract but the loop's own, contract.TOPICS) are
  subscribed *raw* -- the serialized CDR bytes as they came, never deserialised -- with a deep
  queue and the contract's reliability and durability (so latched states are recorded too); each
  message is written with its receive time (system clock, as `ros2 bag record`) and the Jazzy
  type definition. The loop topics (the sample, the controller's and the selector's pump
  commands, 1 kHz each) are recorded from their 50 Hz batches (`<topic>/batch`, reliable): the
  same rows, every one of them, at 1/20 of the messages a real-time graph pays for (contract:
  the per-period budget). Name a loop topic in `topics` to record it as well.
- `storage`: mcap (default, as Jazzy's `ros2 bag record`) or sqlite3; the bag is
  `output_dir/<prefix>_<YYYYmmdd-HHMMSS>`, split into `_1`, `_2`, … parts by `split.max_bytes` or
  `split.max_duration_s` (0 = no split); every closed part is a complete bag.
- SIGINT / SIGTERM close the bag (metadata written). After a SIGKILL the open part has no
  metadata; `hyd_bag` says so and reads what it can (bag_reader.py).
- /diagnostics (1 Hz): per topic received and written, and for the samples (their batches, or
  the sample topic if that alone is recorded) the stamps that did not follow the period (samples
  lost upstream) or restarted (a reset) -- drops are counted, never hidden.
"""
from __future__ import annotations

import importlib
import struct
import time
from pathlib import Path
from typing import Any, Optional

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile

from . import contract, diagnostics, messages
from .bag_writer import STORAGES, BagWriteError, SplitBagWriter, bag_name
from .node_main import run_node
from .rig_errors import StartupError
from .sample_clock import clock_restarted
from .ros_params import ParamDef, ParameterBinder
from .units import NS_PER_S

NODE_NAME = contract.RECORDER_NODE
QUEUE_DEPTH = 10000   # messages a subscription holds while the writer is busy: 10 s at 1 kHz

PARAM_DEFS = (
    ParamDef("topics", "comma-separated topics to record ('' = every topic of the contract but "
             "the 1 kHz loop topics, which their batches carry)", kind=str, read_only=True),
    ParamDef("storage", "storage plugin", kind=str, choices=STORAGES, read_only=True),
    ParamDef("output_dir", "bags are created in this directory", kind=str, read_only=True),
    ParamDef("prefix", "bag name prefix (a timestamp follows)", kind=str, read_only=True),
    ParamDef("split.max_bytes", "start a new part beyond this size (0: never)", "bytes", 0,
             1 << 40, kind=int, read_only=True),
    ParamDef("split.max_duration_s", "start a new part after this long (0: never)", "s", 0.0,
             1e6, read_only=True),
    ParamDef("sample_period_s", "expected sample period, for the drop count", "s", 1e-5, 1.0,
             read_only=True),
)


def message_class(type_name: str):
    """`pkg/msg/Name` -> the Python message class (ImportError / AttributeError if unknown)."""
    pkg, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def header_stamp_ns(cdr: bytes) -> Optional[int]:
    """std_msgs/Header.stamp of a serialized message whose first field is the header (JointState):
    4 bytes of CDR encapsulation, then int32 sec, uint32 nanosec. None if it cannot be read."""
    if len(cdr) < 12:
        return None
    little = cdr[1] & 1
    sec, nsec = struct.unpack_from("<iI" if little else ">iI", cdr, 4)
    return sec * NS_PER_S + nsec


class RecorderNode(Node):
    def __init__(self, **node_options) -> None:
        super().__init__(NODE_NAME, **node_options)
        self.params = ParameterBinder(self, PARAM_DEFS, ("recorder.yaml",))
        v = self.params.values
        known = {t.name: t for t in contract.TOPICS}
        names = ([n.strip() for n in v["topics"].split(",") if n.strip()]
                 or [t.name for t in contract.TOPICS if not t.loop])
        unknown = [n for n in names if n not in known]
        if unknown:
            raise StartupError(f"topics not in the contract: {', '.join(unknown)} "
                               f"(known: {', '.join(known)})")
        self.period_ns = int(round(v["sample_period_s"] * NS_PER_S))
        # the drop count reads the sample batches, or the sample topic if only that is recorded
        self._stamp_topic = (contract.SAMPLE_BATCH.name if contract.SAMPLE_BATCH.name in names
                             else contract.SAMPLE.name)
        name = bag_name(v["prefix"])
        try:
            self.writer = SplitBagWriter(Path(v["output_dir"]), name,
                                         {n: known[n].type_name for n in names}, v["storage"],
                                         v["split.max_bytes"], v["split.max_duration_s"])
        except BagWriteError as exc:
            raise StartupError(str(exc)) from exc
        self._gaps = 0          # sample stamps further apart than one period
        self._missing = 0       # samples those gaps leave out
        self._restarts = 0      # the clock restarted (resets): stamps back or off the grid
        self._last_stamp: Optional[int] = None
        self._error = ""
        for n in names:
            t = known[n]
            qos = QoSProfile(depth=QUEUE_DEPTH, reliability=t.qos.reliability,
                             durability=t.qos.durability, history=t.qos.history)
            self.create_subscription(message_class(t.type_name), n,
                                     lambda data, topic=n: self._on_message(topic, data), qos,
                                     raw=True)
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS.name,
                                              contract.DIAGNOSTICS.qos)
        self.create_timer(1.0, self._publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"recording {len(names)} topics to {self.writer.path} ({v['storage']})")

    def _on_message(self, topic: str, data: bytes) -> None:
        if self._error:
            return
        try:
            self.writer.write(topic, time.time_ns(), bytes(data))
        except Exception as exc:  # noqa: BLE001 -- a full disk, say: stop writing, say why
            self._error = f"writing {topic} failed: {exc!r}"
            self.get_logger().error(self._error)
            return
        if topic == self._stamp_topic:
            if topic == contract.SAMPLE_BATCH.name:
                self._check_batch(data)
            else:
                self._check_stamp(header_stamp_ns(data))

    def _check_batch(self, data: bytes) -> None:
        try:
            _, rows = messages.series_from_bytes(bytes(data))
        except messages.MessageError:  # a malformed batch: written as it came, not counted
            return
        for stamp, _ in rows:
            self._check_stamp(stamp)

    def _check_stamp(self, stamp: Optional[int]) -> None:
        if stamp is None:
            return
        last = self._last_stamp
        if last is not None:
            if clock_restarted(last, None, stamp, None, self.period_ns):
                self._restarts += 1      # a reset: back (lockstep) or off the grid (real time)
            elif stamp - last > self.period_ns:
                self._gaps += 1
                self._missing += (stamp - last) // self.period_ns - 1
        self._last_stamp = stamp

    def stats(self) -> dict[str, Any]:
        c = self.writer.counts
        out: dict[str, Any] = {"bag": str(self.writer.path), "parts": len(self.writer.parts),
                               "sample_gaps": self._gaps, "samples_missing": self._missing,
                               "sample_clock_restarts": self._restarts, "error": self._error}
        for topic, n in c.items():
            out[f"{topic} received"] = n.received
            out[f"{topic} written"] = n.written
        return out

    def _publish_diagnostics(self) -> None:
        values = self.stats()
        unwritten = sum(n.received - n.written for n in self.writer.counts.values())
        if self._error:
            level, message = diagnostics.ERROR, self._error
        elif unwritten or self._missing:
            level = diagnostics.WARN
            message = f"{unwritten} not written, {self._missing} samples missing upstream"
        else:
            level, message = diagnostics.OK, f"recording to {self.writer.path}"
        self.pub_diag.publish(diagnostics.array(
            self.get_clock().now().to_msg(),
            diagnostics.status(f"{NODE_NAME}: bag recording", level, message, values)))

    @property
    def failed(self) -> str:
        """Why the recording is incomplete ('' if it is not): the process then exits with 1."""
        return self._error

    def close(self) -> None:
        total = sum(n.written for n in self.writer.counts.values())
        try:
            self.writer.close()
        except Exception as exc:  # noqa: BLE001 -- the disk that refused the data refuses the end too
            self._error = self._error or f"closing the bag failed: {exc!r}"
            self.get_logger().error(
                f"bag NOT closed cleanly ({exc!r}): {total} messages written before the fault; "
                f"`hyd_bag summary {self.writer.path}` recovers what is readable")
            return
        # what it missed, said once more at the end (a cut link, a stalled publisher): the
        # operator reading the log need not have watched /diagnostics
        self.get_logger().info(f"sample stamps: {self._gaps} gaps, {self._missing} samples missing "
                               f"upstream, {self._restarts} clock restarts")
        self.get_logger().info(f"bag closed: {total} messages in {', '.join(map(str, self.writer.parts))}")


def main(args=None) -> int:
    return run_node(RecorderNode, args, name=NODE_NAME)


if __name__ == "__main__":
    raise SystemExit(main())
