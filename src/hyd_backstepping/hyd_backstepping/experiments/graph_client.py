"""A ROS node of an operator's own on the graph, and the calls it makes: waiting on its own
executor, parameters set and services called with a retry when a reply goes missing. The base of
RigSession (session.py)."""
from __future__ import annotations

import time
from typing import Callable, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from std_srvs.srv import Trigger

from hyd_msgs_util import contract, diagnostics
from hyd_msgs_util.node_main import make_executor
from hyd_msgs_util.resend import resend_until_answered

from hyd_backstepping.experiments.errors import SessionError

class GraphClient:
    """A node of its own, spun by its own executor only while this client waits."""

    def __init__(self, name: str):
        self.log = print
        """Where the client says what it does (a resend; the session: its resets)."""
        self.node = Node(name)
        self._parameter_clients: dict[str, AsyncParameterClient] = {}
        self.executor = make_executor()
        self.executor.add_node(self.node)

    def parameters_of(self, node: str) -> AsyncParameterClient:
        """One parameter client per node, kept: a new client's first request can be answered
        before the node has matched its reply reader, and that reply is lost (a resend each)."""
        if node not in self._parameter_clients:
            self._parameter_clients[node] = AsyncParameterClient(self.node, node)
        return self._parameter_clients[node]

    def draining(self) -> bool:
        """True while a burst of messages is expected: spin_until then takes up to 50 of them
        per check of its condition."""
        return False

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.node.destroy_node()

    def spin_until(self, cond: Callable[[], bool], timeout: float,
                   what: str | Callable[[], str]) -> None:
        """Spin until `cond()` holds; else a SessionError after `timeout` [s] naming `what` (a
        text, or a function giving it then: what the wait saw last goes into the error)."""
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end:
                said = what() if callable(what) else what
                raise SessionError(f"timed out after {timeout:g} s waiting for {said}")
            for _ in range(50 if self.draining() else 1):  # drain a burst, then check again
                self.executor.spin_once(timeout_sec=0.01)

    def wait_for_recorder(self, topics: Sequence[str], timeout: float = 30.0) -> None:
        """Until the recorder's diagnostics show messages received on each of `topics`: what is
        published before it has discovered a publisher is not in the bag."""
        seen: dict = {}

        def on_diag(msg: DiagnosticArray) -> None:
            for st in msg.status:
                if st.name.startswith("recorder:"):
                    seen.update(diagnostics.values_of(st))
        sub = self.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS.name, on_diag,
                                            contract.DIAGNOSTICS.qos)
        try:
            self.spin_until(lambda: all(int(seen.get(f"{t} received", "0")) > 0 for t in topics),
                            timeout, "the recorder to receive " + ", ".join(topics))
        finally:
            self.node.destroy_subscription(sub)

    def _retrying(self, send, timeout: float, what: str):
        """`send()` -> Future, sent again while no reply comes (hyd_msgs_util.resend: after 1 s,
        then 2, 4 ... s, until `timeout` is spent) -- a retry, as an operator would, rather than a
        failed session; with a third of the timeout as the interval, each node restart cost 10 s
        of waiting. Setting a value, selecting a mode, a start, a stop and a reset are
        idempotent: a repeat gets the first one's success. Every resend is logged."""
        resends = []

        def answered(future, seconds: float) -> bool:
            try:
                self.spin_until(future.done, seconds, what)
            except SessionError:
                return False
            return True

        def said(interval: float) -> None:
            resends.append(interval)
            self.log(f"[{self.node.get_name()}] no reply to {what} within {interval:g} s: sent again")
        future = resend_until_answered(send, answered, timeout, said)
        if future is None:
            raise SessionError(f"no reply to {what} in {len(resends) + 1} attempts ({timeout:g} s)")
        return future.result()

    def _set(self, client: AsyncParameterClient, node: str, values: dict, timeout: float) -> None:
        self.spin_until(client.services_are_ready, timeout, f"parameter services of {node}")
        res = self._retrying(
            lambda: client.set_parameters([Parameter(k, value=v) for k, v in values.items()]),
            timeout, f"set_parameters on {node}")
        for (k, _), r in zip(values.items(), res.results):
            if not r.successful:
                raise SessionError(f"{node} refused {k}: {r.reason}")

    def _call(self, client, name: str, timeout: float) -> Trigger.Response:
        """Call a Trigger service (see `_retrying`: every hyd-rig service is idempotent, so a
        request sent again after a lost reply gets the first one's answer)."""
        self.spin_until(client.service_is_ready, timeout, f"service {name}")
        return self._retrying(lambda: client.call_async(Trigger.Request()), timeout, f"reply of {name}")

    def _pause(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)
