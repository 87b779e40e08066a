"""The actuator topics as the rig's edge subscribes to them (the simulator node and the I/O
bridge alike): the pump voltage raw (1 kHz: no message conversion), the valve pattern and the
load pressure setpoint with the contract's QoS."""
from __future__ import annotations

from typing import Callable

from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import UInt8MultiArray

from . import contract


def subscribe_actuator_topics(node: Node, on_pump: Callable[[bytes], None],
                              on_valves: Callable[[UInt8MultiArray], None],
                              on_load: Callable[[FluidPressure], None]) -> None:
    """`on_pump` gets the serialized pump voltage (messages.pump_voltage_from_bytes reads it)."""
    node.create_subscription(JointState, contract.PUMP_VOLTAGE.name, on_pump,
                             contract.PUMP_VOLTAGE.qos, raw=True)
    node.create_subscription(UInt8MultiArray, contract.VALVES.name, on_valves, contract.VALVES.qos)
    node.create_subscription(FluidPressure, contract.LOAD_PRESSURE.name, on_load,
                             contract.LOAD_PRESSURE.qos)
