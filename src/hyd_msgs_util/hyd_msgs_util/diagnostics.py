"""Building the /diagnostics entries every hyd-rig node publishes (diagnostic_msgs, 1 Hz)."""
from __future__ import annotations

from typing import Any, Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

# Levels as ints (the message's constants are single bytes); `status` converts.
OK = 0
WARN = 1
ERROR = 2
STALE = 3


def _text(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def status(name: str, level: int, message: str, values: Mapping[str, Any],
           hardware_id: str = "hyd-rig") -> DiagnosticStatus:
    """One DiagnosticStatus; `values` become KeyValue pairs (floats to 6 significant digits)."""
    return DiagnosticStatus(
        level=bytes([level]), name=name, message=message, hardware_id=hardware_id,
        values=[KeyValue(key=str(k), value=_text(v)) for k, v in values.items()])


def array(stamp, *statuses: DiagnosticStatus) -> DiagnosticArray:
    """A DiagnosticArray stamped with `stamp` (builtin_interfaces/Time)."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = list(statuses)
    return msg


def level_of(st: DiagnosticStatus) -> int:
    """The status level as an int (OK, WARN, ERROR, STALE)."""
    return st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)


def values_of(st: DiagnosticStatus) -> dict[str, str]:
    """KeyValue pairs of a status as a dict (for readers and tests)."""
    return {kv.key: kv.value for kv in st.values}
