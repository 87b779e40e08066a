"""Conversion between hyd-rig values and the contract's standard ROS messages.

The only code that knows how channels sit in messages. Readers validate and raise
`MessageError` (a ValueError) with the reason, so a node can refuse a bad message and say why.
"""
from __future__ import annotations

import math
from typing import Optional, Sequence

from builtin_interfaces.msg import Time
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import UInt8MultiArray

from . import cdr
from .contract import PUMP_CHANNEL, REFERENCE_JOINT
from .sample import GROUND_TRUTH_CHANNELS, MeasuredSample, SampleError, sample_from_channels
from .units import NS_PER_S
from .valve_modes import Pattern, ValveModeError, validate_pattern


class MessageError(ValueError):
    """A message that does not carry what its topic promises."""


def time_from_ns(t_ns: int) -> Time:
    """builtin_interfaces/Time from integer nanoseconds (t >= 0)."""
    sec, nsec = divmod(int(t_ns), NS_PER_S)
    return Time(sec=sec, nanosec=nsec)


def ns_from_time(t: Time) -> int:
    """Integer nanoseconds from builtin_interfaces/Time."""
    return t.sec * NS_PER_S + t.nanosec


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


# The loop's 1 kHz messages travel pre-serialized (cdr: the same standard bytes,
# without rclpy's message conversion): publish the bytes, subscribe with raw=True.
def sample_bytes(sample: MeasuredSample) -> bytes:
    """The sample as a serialized JointState (as sample_to_msg, serialized)."""
    return cdr.encode_joint_state(sample.stamp_ns, sample.channel_names(), sample.values())


def _decoded(data: bytes, what: str) -> tuple[int, tuple[str, ...], tuple[float, ...]]:
    try:
        return cdr.decode_joint_state(data)
    except cdr.CdrError as exc:
        raise MessageError(f"{what}: {exc}") from None


def sample_from_bytes(data: bytes) -> MeasuredSample:
    """Validated sample from a serialized JointState; MessageError says what is wrong."""
    stamp, names, values = _decoded(data, "bad sample")
    try:
        return sample_from_channels(stamp, names, values)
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
    return _pump_voltage(ns_from_time(msg.header.stamp), list(msg.name), list(msg.position))


def _pump_voltage(stamp: int, names: Sequence[str], values: Sequence[float]) -> tuple[int, float]:
    if list(names) != [PUMP_CHANNEL] or len(values) != 1:
        raise MessageError(f"pump command must carry exactly channel {PUMP_CHANNEL!r} "
                           f"(got names {list(names)}, {len(values)} values)")
    u = float(values[0])
    if not math.isfinite(u):
        raise MessageError(f"pump command is not finite ({u})")
    return stamp, u


_PUMP_NAMES = (PUMP_CHANNEL,)


def pump_voltage_bytes(u: float, stamp_ns: int) -> bytes:
    """The pump command as a serialized JointState (as pump_voltage_msg, serialized)."""
    return cdr.encode_joint_state(stamp_ns, _PUMP_NAMES, (float(u),))


def pump_voltage_from_bytes(data: bytes) -> tuple[int, float]:
    """(stamp [ns], u [V]) of a serialized pump command; MessageError as pump_voltage_from_msg."""
    return _pump_voltage(*_decoded(data, "pump command is not a JointState"))


def stamp_of_bytes(data: bytes) -> int:
    """header.stamp [ns] of a serialized JointState (0 if it does not parse)."""
    try:
        return cdr.decode_joint_state(data)[0]
    except cdr.CdrError:
        return 0


# ----------------------------------------------------------------------------- series (batches)
# Batches and reference chunks (trajectory_msgs/JointTrajectory) travel as bytes too (cdr): the
# loop's processes send and read them at 50 Hz, where rclpy's conversion of a 20-point message
# costs ~0.25 ms each way. Publish the bytes; subscribe with raw=True.
def series_bytes(names: Sequence[str], rows: Sequence[tuple[int, Sequence[float]]]) -> bytes:
    """A batch of rows (stamp [ns], values in `names` order) as a serialized JointTrajectory:
    header.stamp is the first row's stamp, each point's positions are a row's values and its
    time_from_start the row's stamp minus the header's."""
    t0 = rows[0][0] if rows else 0
    return cdr.encode_joint_trajectory(
        t0, names, [cdr.TrajectoryPoint(stamp - t0, tuple(values)) for stamp, values in rows])


def _trajectory(data: bytes, what: str) -> tuple[int, tuple[str, ...], list]:
    try:
        return cdr.decode_joint_trajectory(data)
    except cdr.CdrError as exc:
        raise MessageError(f"{what} is not a JointTrajectory: {exc}") from None


def series_from_bytes(data: bytes, names: Optional[Sequence[str]] = None
                      ) -> tuple[tuple[str, ...], list[tuple[int, tuple[float, ...]]]]:
    """(channel names, rows (stamp [ns], values)) of a serialized batch; MessageError if `names`
    is given and differs, a point has the wrong number of values, or a value is not finite."""
    t0, got, points = _trajectory(data, "batch")
    if names is not None and tuple(got) != tuple(names):
        raise MessageError(f"batch must carry channels {list(names)} (got {list(got)})")
    rows = []
    for p in points:
        if len(p.positions) != len(got):
            raise MessageError(f"a batch point has {len(p.positions)} values for {len(got)} channels")
        if not all(math.isfinite(v) for v in p.positions):
            raise MessageError(f"a batch point has a non-finite value {p.positions}")
        rows.append((t0 + p.time_from_start_ns, p.positions))
    return got, rows


def samples_from_batch(data: bytes) -> list[MeasuredSample]:
    """The validated samples of a serialized sample batch; MessageError says what is wrong with
    the first bad one (a batch is refused whole: its rows come from one source at one time)."""
    names, rows = series_from_bytes(data)
    try:
        return [sample_from_channels(stamp, names, values) for stamp, values in rows]
    except SampleError as exc:
        raise MessageError(f"bad sample in a batch: {exc}") from None


# ----------------------------------------------------------------------------- reference
RefRow = tuple[int, tuple[float, float, float, float]]


def reference_chunk_bytes(points: Sequence[tuple[int, Sequence[float]]]) -> bytes:
    """A chunk of reference points (stamp [ns], (x_d, v_d, a_d, ...)) as a serialized
    JointTrajectory of the joint REFERENCE_JOINT, in the joint trajectory controller's
    convention: positions, velocities and accelerations at header.stamp + time_from_start
    (header = the first point's stamp)."""
    t0 = points[0][0] if points else 0
    return cdr.encode_joint_trajectory(t0, (REFERENCE_JOINT,), [
        cdr.TrajectoryPoint(stamp - t0, (float(p[0]),), (float(p[1]),), (float(p[2]),))
        for stamp, p in points])


def reference_chunk_from_bytes(data: bytes) -> list[RefRow]:
    """[(stamp [ns], (x_d, v_d, a_d, 0.0))] of a serialized chunk -- the jerk is not sent (the
    law does not use it) and is 0 here; MessageError for a wrong joint, a point without one
    position, velocity and acceleration, a non-finite value or stamps that do not increase."""
    t0, names, points = _trajectory(data, "reference chunk")
    if tuple(names) != (REFERENCE_JOINT,):
        raise MessageError(f"reference chunk must name the joint {REFERENCE_JOINT!r} "
                           f"(got {list(names)})")
    out: list[RefRow] = []
    for p in points:
        if len(p.positions) != 1 or len(p.velocities) != 1 or len(p.accelerations) != 1:
            raise MessageError("a reference point must carry one position, velocity and "
                               "acceleration")
        vals = (p.positions[0], p.velocities[0], p.accelerations[0])
        if not all(math.isfinite(v) for v in vals):
            raise MessageError(f"reference has a non-finite value {vals}")
        stamp = t0 + p.time_from_start_ns
        if out and stamp <= out[-1][0]:
            raise MessageError("reference chunk stamps must increase")
        out.append((stamp, (*vals, 0.0)))
    return out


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
def ground_truth_from_bytes(data: bytes) -> list[tuple[int, dict[str, float]]]:
    """[(stamp [ns], {channel: value})] of a serialized ground-truth batch."""
    _, rows = series_from_bytes(data, GROUND_TRUTH_CHANNELS)
    return [(stamp, dict(zip(GROUND_TRUTH_CHANNELS, values))) for stamp, values in rows]
