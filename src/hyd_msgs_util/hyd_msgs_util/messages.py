"""Conversion between hyd-rig values and the contract's standard ROS messages.

The only code that knows how channels sit in messages. Readers validate and raise
`MessageError` (a ValueError) with the reason, so a node can refuse a bad message and say why.
"""
from __future__ import annotations

import math
from typing import Sequence

from builtin_interfaces.msg import Time
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import UInt8MultiArray

from .contract import PUMP_CHANNEL, REFERENCE_CHANNELS
from .sample import GROUND_TRUTH_CHANNELS, MeasuredSample, SampleError, sample_from_channels
from .valve_modes import Pattern, ValveModeError, validate_pattern


class MessageError(ValueError):
    """A message that does not carry what its topic promises."""


def time_from_ns(t_ns: int) -> Time:
    """builtin_interfaces/Time from integer nanoseconds (t >= 0)."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nsec)


def ns_from_time(t: Time) -> int:
    """Integer nanoseconds from builtin_interfaces/Time."""
    return t.sec * 1_000_000_000 + t.nanosec


# ----------------------------------------------------------------------------- measured sample
def sample_to_msg(sample: MeasuredSample, frame_id: str = "") -> JointState:
    msg = JointState()
    msg.header.stamp = time_from_ns(sample.stamp_ns)
    msg.header.frame_id = frame_id
    msg.name = list(sample.channel_names())
    msg.position = sample.values()
    return msg


def sample_from_msg(msg: JointState) -> MeasuredSample:
    """Validated sample from a JointState; MessageError says what is wrong."""
    try:
        return sample_from_channels(ns_from_time(msg.header.stamp), msg.name, msg.position)
    except SampleError as exc:
        raise MessageError(f"bad sample: {exc}") from None


# ----------------------------------------------------------------------------- pump voltage
def pump_voltage_msg(u: float, stamp_ns: int) -> JointState:
    """Pump valve voltage command `u` [V], stamped with the sample it answers."""
    msg = JointState()
    msg.header.stamp = time_from_ns(stamp_ns)
    msg.name = [PUMP_CHANNEL]
    msg.position = [float(u)]
    return msg


def pump_voltage_from_msg(msg: JointState) -> tuple[int, float]:
    """(stamp [ns], u [V]); MessageError for a wrong layout or a non-finite value (range: caller)."""
    if list(msg.name) != [PUMP_CHANNEL] or len(msg.position) != 1:
        raise MessageError(f"pump command must carry exactly channel {PUMP_CHANNEL!r} "
                           f"(got names {list(msg.name)}, {len(msg.position)} values)")
    u = float(msg.position[0])
    if not math.isfinite(u):
        raise MessageError(f"pump command is not finite ({u})")
    return ns_from_time(msg.header.stamp), u


# ----------------------------------------------------------------------------- reference
def reference_msg(point: Sequence[float], stamp_ns: int) -> JointState:
    """Reference (x_d, v_d, a_d, j_d) applying at `stamp_ns`."""
    msg = JointState()
    msg.header.stamp = time_from_ns(stamp_ns)
    msg.name = list(REFERENCE_CHANNELS)
    msg.position = [float(v) for v in point]
    return msg


def reference_from_msg(msg: JointState) -> tuple[int, tuple[float, float, float, float]]:
    """(stamp [ns], (x_d, v_d, a_d, j_d)); MessageError for a wrong layout or non-finite values."""
    if list(msg.name) != list(REFERENCE_CHANNELS) or len(msg.position) != len(REFERENCE_CHANNELS):
        raise MessageError(f"reference must carry channels {list(REFERENCE_CHANNELS)} "
                           f"(got {list(msg.name)})")
    vals = tuple(float(v) for v in msg.position)
    if not all(math.isfinite(v) for v in vals):
        raise MessageError(f"reference has a non-finite value {vals}")
    return ns_from_time(msg.header.stamp), vals  # type: ignore[return-value]


# ----------------------------------------------------------------------------- valves
def valves_msg(pattern: Sequence[int]) -> UInt8MultiArray:
    return UInt8MultiArray(data=bytes(validate_pattern(pattern)))


def valves_from_msg(msg: UInt8MultiArray) -> Pattern:
    try:
        return validate_pattern(list(msg.data))
    except ValveModeError as exc:
        raise MessageError(f"bad valve pattern: {exc}") from None


# ----------------------------------------------------------------------------- load pressure
def load_pressure_msg(p: float, stamp_ns: int = 0) -> FluidPressure:
    msg = FluidPressure()
    msg.header.stamp = time_from_ns(stamp_ns)
    msg.fluid_pressure = float(p)
    msg.variance = 0.0
    return msg


def load_pressure_from_msg(msg: FluidPressure) -> float:
    p = float(msg.fluid_pressure)
    if not math.isfinite(p):
        raise MessageError(f"load pressure setpoint is not finite ({p})")
    return p


# ----------------------------------------------------------------------------- ground truth
def ground_truth_msg(values: Sequence[float], stamp_ns: int) -> JointState:
    msg = JointState()
    msg.header.stamp = time_from_ns(stamp_ns)
    msg.name = list(GROUND_TRUTH_CHANNELS)
    msg.position = [float(v) for v in values]
    return msg


def ground_truth_from_msg(msg: JointState) -> dict[str, float]:
    if list(msg.name) != list(GROUND_TRUTH_CHANNELS) or len(msg.position) != len(GROUND_TRUTH_CHANNELS):
        raise MessageError("ground truth message does not have the contract's channels")
    return dict(zip(GROUND_TRUTH_CHANNELS, msg.position))

