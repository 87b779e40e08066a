"""Helpers for tests that talk to real nodes over DDS."""
from __future__ import annotations

import sys
import time
from typing import Callable, Optional

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import HistoryPolicy, QoSProfile

from hyd_msgs_util import contract, messages
from hyd_msgs_util.resend import resend_until_answered


def every_message(topic: contract.Topic) -> QoSProfile:
    """`topic`'s QoS with a deep reader queue, for a test that counts its messages. A latched
    topic (the all-stop request: keep last 1) keeps only the newest in the reader's queue: two
    requests arriving before the probe takes the first leave one (seen in CI: 14 of 18)."""
    q = topic.qos
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(q.depth, 1000),
                      reliability=q.reliability, durability=q.durability)


class Probe:
    """A node of the test's own: publishers, collected messages, and spinning until a condition."""

    def __init__(self, name: str = "test_probe"):
        self.node = Node(name)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.received: dict[str, list] = {}
        self._clients: dict = {}
        self.resent: list[str] = []
        """Requests sent again for a lost reply (`_resending`)."""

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

    def spin_until(self, condition: Callable[[], bool], timeout: float,
                   what: "str | Callable[[], str]" = "") -> None:
        """Spin until `condition()` holds; AssertionError naming `what` after `timeout` seconds
        (a text, or a function giving it then: what the wait saw last goes into the error)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if condition():
                return
            self.executor.spin_once(timeout_sec=0.01)
        if condition():
            return
        said = what() if callable(what) else what
        raise AssertionError(f"timed out after {timeout:g} s waiting for {said or condition}")

    def wait_future(self, future, timeout: float, what: str = "a reply"):
        self.spin_until(future.done, timeout, what)
        return future.result()

    def _resending(self, send, timeout: float, what: str):
        """`send()` -> Future, sent again while no reply comes (hyd_msgs_util.resend: the
        operator session's schedule), for requests whose repetition changes nothing. Every resend
        is printed and counted in `resent`, so that a lost reply shows in the test's output
        instead of passing unseen; silence for the whole timeout fails the test."""
        def answered(future, seconds: float) -> bool:
            end = time.monotonic() + seconds
            while not future.done() and time.monotonic() < end:
                self.executor.spin_once(timeout_sec=0.01)
            return future.done()

        def said(interval: float) -> None:
            self.resent.append(what)
            print(f"[probe] no {what} within {interval:g} s: sent again", file=sys.stderr)
        future = resend_until_answered(send, answered, timeout, said)
        if future is None:
            raise AssertionError(f"no {what} within {timeout:g} s ({len(self.resent)} resent)")
        return future.result()

    def set_parameters(self, node_name: str, values: dict, timeout: float = 10.0):
        """Set parameters through the standard parameter service; list of SetParametersResult."""
        client = self.parameter_client(node_name)
        self.spin_until(lambda: client.services_are_ready(), timeout,
                        f"parameter services of {node_name}")
        return self._resending(
            lambda: client.set_parameters([Parameter(k, value=v) for k, v in values.items()]),
            timeout, f"set_parameters on {node_name}").results

    def parameter_client(self, node_name: str) -> AsyncParameterClient:
        """One parameter client per node, kept (as `call` keeps its service clients: a new
        client's first request can be answered before the server has matched its reply reader,
        and that reply is lost -- each new client cost a resend, seconds, in parameter-heavy tests)."""
        if node_name not in self._clients:
            self._clients[node_name] = AsyncParameterClient(self.node, node_name)
        return self._clients[node_name]

    def get_parameters(self, node_name: str, names: list[str], timeout: float = 10.0) -> dict:
        client = self.parameter_client(node_name)
        self.spin_until(lambda: client.services_are_ready(), timeout,
                        f"parameter services of {node_name}")
        values = self._resending(lambda: client.get_parameters(names), timeout,
                                 f"get_parameters on {node_name}").values
        return {n: Parameter.from_parameter_msg(_named(n, v)).value for n, v in zip(names, values)}

    def call(self, srv_type, name: str, request, timeout: float = 20.0):
        """Call a service (hyd-rig's services are idempotent: see `_resending`)."""
        # one client per service, kept: a new client's first request can be answered before the
        # server has matched its reply reader, and that reply is lost (seen late in a long run)
        key = (srv_type, name)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv_type, name)
        client = self._clients[key]
        self.spin_until(lambda: client.service_is_ready(), timeout, f"service {name}")
        return self._resending(lambda: client.call_async(request), timeout, f"reply of {name}")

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
