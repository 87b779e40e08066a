"""Helpers for tests that talk to real nodes over DDS."""
from __future__ import annotations

import time
from typing import Callable, Optional

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from hyd_msgs_util import contract, messages


class Probe:
    """A node of the test's own: publishers, collected messages, and spinning until a condition."""

    def __init__(self, name: str = "test_probe"):
        self.node = Node(name)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.received: dict[str, list] = {}
        self._clients: dict = {}

    def collect(self, topic: contract.Topic, msg_type, qos=None, callback=None) -> list:
        """Subscribe to `topic`; messages land in the returned list (and go to `callback`)."""
        store = self.received.setdefault(topic.name, [])

        def on_msg(msg):
            store.append(msg)
            if callback is not None:
                callback(msg)
        self.node.create_subscription(msg_type, topic.name, on_msg, qos or topic.qos)
        return store

    def publisher(self, topic: contract.Topic, msg_type, qos=None):
        return self.node.create_publisher(msg_type, topic.name, qos or topic.qos)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def spin_until(self, condition: Callable[[], bool], timeout: float, what: str = "") -> None:
        """Spin until `condition()` holds; AssertionError naming `what` after `timeout` seconds."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if condition():
                return
            self.executor.spin_once(timeout_sec=0.01)
        if condition():
            return
        raise AssertionError(f"timed out after {timeout:g} s waiting for {what or condition}")

    def wait_future(self, future, timeout: float, what: str = "a reply"):
        self.spin_until(future.done, timeout, what)
        return future.result()

    def set_parameters(self, node_name: str, values: dict, timeout: float = 10.0):
        """Set parameters through the standard parameter service; list of SetParametersResult."""
        client = AsyncParameterClient(self.node, node_name)
        self.spin_until(lambda: client.services_are_ready(), timeout,
                        f"parameter services of {node_name}")
        for attempt in range(3):
            future = client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
            try:
                return self.wait_future(future, timeout / 3, f"set_parameters on {node_name}").results
            except AssertionError:
                if attempt == 2:
                    raise

    def get_parameters(self, node_name: str, names: list[str], timeout: float = 10.0) -> dict:
        client = AsyncParameterClient(self.node, node_name)
        self.spin_until(lambda: client.services_are_ready(), timeout,
                        f"parameter services of {node_name}")
        for attempt in range(3):  # a lost reply has been seen under load (see call())
            future = client.get_parameters(names)
            try:
                values = self.wait_future(future, timeout / 3, f"get_parameters on {node_name}").values
                break
            except AssertionError:
                if attempt == 2:
                    raise
        return {n: Parameter.from_parameter_msg(_named(n, v)).value for n, v in zip(names, values)}

    def call(self, srv_type, name: str, request, timeout: float = 20.0):
        """Call a service; an unanswered request is sent again after timeout/3 (the services
        called here are idempotent; a lost reply has been seen on this machine under load)."""
        # one client per service, kept: a new client's first request can be answered before the
        # server has matched its reply reader, and that reply is lost (seen late in a long run)
        key = (srv_type, name)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv_type, name)
        client = self._clients[key]
        self.spin_until(lambda: client.service_is_ready(), timeout, f"service {name}")
        for attempt in range(3):
            future = client.call_async(request)
            try:
                return self.wait_future(future, timeout / 3, f"reply of {name}")
            except AssertionError:
                if attempt == 2:
                    raise

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.node.destroy_node()


def _named(name, value):
    from rcl_interfaces.msg import Parameter as ParameterMsg
    return ParameterMsg(name=name, value=value)


def samples_of(msgs: list) -> list:
    """Measured samples from collected JointState messages."""
    return [messages.sample_from_msg(m) for m in msgs]


def last_or_none(items: list) -> Optional[object]:
    return items[-1] if items else None
