"""The loop's pre-serialized messages (cdr) are the standard types' bytes: what rclpy
deserializes from ours is the message we meant, and what we decode from rclpy's is its message."""
import random

import pytest
from builtin_interfaces.msg import Duration
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from hyd_msgs_util import cdr, messages
from hyd_msgs_util.sample import MeasuredSample


def _names(rng):
    return ["".join(rng.choice("abcxyz_") for _ in range(rng.randint(0, 9)))
            for _ in range(rng.randint(0, 8))]


def _values(rng, n):
    return [rng.uniform(-1e9, 1e9) for _ in range(n)]


def test_joint_state_both_ways_against_rclpy():
    rng = random.Random(1)
    for _ in range(1500):
        names = _names(rng)
        m = JointState()
        m.header.stamp.sec, m.header.stamp.nanosec = rng.randint(0, 2**31 - 1), rng.randint(0, 999_999_999)
        m.header.frame_id = rng.choice(["", "a", "abc", "abcd", "rig"])
        m.name, m.position = names, _values(rng, len(names))
        stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        assert deserialize_message(cdr.encode_joint_state(stamp, names, m.position, m.header.frame_id),
                                   JointState) == m
        m.velocity = m.position[:rng.randint(0, len(names))]   # a peer may send these: skipped
        m.effort = m.position[:rng.randint(0, len(names))]
        assert cdr.decode_joint_state(serialize_message(m)) == (stamp, tuple(names), tuple(m.position))


def test_joint_trajectory_both_ways_against_rclpy():
    rng = random.Random(2)
    for _ in range(1500):
        t = JointTrajectory()
        t.header.stamp.sec, t.header.stamp.nanosec = rng.randint(0, 2**31 - 1), rng.randint(0, 999_999_999)
        t.header.frame_id = rng.choice(["", "ab", "abc"])
        t.joint_names = _names(rng)
        points = []
        for _ in range(rng.randint(0, 5)):
            p = JointTrajectoryPoint()
            p.positions, p.velocities = _values(rng, rng.randint(0, 3)), _values(rng, rng.randint(0, 3))
            p.accelerations, p.effort = _values(rng, rng.randint(0, 3)), _values(rng, rng.randint(0, 3))
            p.time_from_start = Duration(sec=rng.randint(0, 10**6), nanosec=rng.randint(0, 999_999_999))
            points.append(p)
        t.points = points
        stamp = t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec
        ours = [cdr.TrajectoryPoint(p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec,
                                    tuple(p.positions), tuple(p.velocities), tuple(p.accelerations),
                                    tuple(p.effort)) for p in points]
        assert deserialize_message(cdr.encode_joint_trajectory(stamp, t.joint_names, ours,
                                                               t.header.frame_id), JointTrajectory) == t
        assert cdr.decode_joint_trajectory(serialize_message(t)) == (stamp, tuple(t.joint_names), ours)


def test_contract_messages_round_trip_and_bad_bytes_are_refused():
    s = MeasuredSample(1_234_567_000_000, 0.25, 52e5, 2e5, 50e5, 0.001, False, True, 0.3734)
    assert messages.sample_from_bytes(messages.sample_bytes(s)) == s
    assert messages.sample_from_msg(deserialize_message(messages.sample_bytes(s), JointState)) == s
    assert messages.pump_voltage_from_bytes(messages.pump_voltage_bytes(-3.5, 42)) == (42, -3.5)
    rows = [(k * 1_000_000, (float(k), 2.0 * k)) for k in range(1, 21)]
    assert messages.series_from_bytes(messages.series_bytes(["a", "b"], rows)) == (("a", "b"), rows)
    pts = [(k * 1_000_000, (0.25 + k * 1e-6, 1e-3, 1e-4, 0.0)) for k in range(5)]
    assert messages.reference_chunk_from_bytes(messages.reference_chunk_bytes(pts)) == pts
    for bad in (b"", b"\x00\x01\x00\x00", b"\x07\x07\x00\x00" + bytes(40),
                messages.sample_bytes(s)[:30]):
        with pytest.raises(messages.MessageError):
            messages.sample_from_bytes(bad)
        with pytest.raises(messages.MessageError):
            messages.series_from_bytes(bad)
    with pytest.raises(messages.MessageError, match="channels"):
        messages.series_from_bytes(messages.series_bytes(["a", "b"], rows), ("a", "c"))
    with pytest.raises(messages.MessageError, match="not finite"):
        messages.pump_voltage_from_bytes(messages.pump_voltage_bytes(float("nan"), 1))
    with pytest.raises(messages.MessageError, match="joint"):
        messages.reference_chunk_from_bytes(messages.series_bytes(["x_d"], [(0, (1.0,))]))
