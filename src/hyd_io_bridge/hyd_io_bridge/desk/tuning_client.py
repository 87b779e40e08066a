"""The desk's side of the nodes' parameter services: the tuning panel's table and its sets.

One AsyncParameterClient per node, kept (a new client's first reply can be lost). Every answer
goes to the page that asked, through `reply(page, op, ok, text, **extra)` and `send(page, msg)`;
the node judges every set itself (its on-set callback), the desk only shows its answer.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence

from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from .param_table import parameter_rows, value_for_set


class TuningClient:
    """Lists, describes, reads and sets the parameters of `nodes` for the desk's pages; only the
    `tunable` ones take sets from the tuning panel."""

    def __init__(self, node: Node, nodes: Sequence[str], tunable: Sequence[str],
                 reply: Callable[..., None], send: Callable[[str, dict], None]):
        self.clients = {n: AsyncParameterClient(node, n) for n in nodes}
        self.tunable = tuple(tunable)
        self.reply, self.send = reply, send

    def ready(self, node: str) -> bool:
        client = self.clients.get(node)
        return client is not None and client.services_are_ready()

    def send_table(self, page: str, node: str) -> None:
        """The node's parameters (names, descriptors, values) as rows to the page."""
        if node not in self.clients:
            self.reply(page, "params", False, f"{node} is not a node the desk tunes")
            return
        if not self.ready(node):
            self.reply(page, "params", False, f"{node} is not running", node=node)
            return
        client = self.clients[node]

        def got_list(f) -> None:
            names = sorted(f.result().result.names)

            def got_descriptors(fd) -> None:
                descs = fd.result().descriptors

                def got_values(fv) -> None:
                    vals = [parameter_value_to_python(pv) for pv in fv.result().values]
                    self.send(page, {"type": "params", "node": node,
                                     "rows": parameter_rows(names, descs, vals)})
                client.get_parameters(names).add_done_callback(got_values)
            client.describe_parameters(names).add_done_callback(got_descriptors)
        client.list_parameters().add_done_callback(got_list)

    def set_from_page(self, page: str, node: str, name: str, value: Any) -> None:
        """A page's value for one parameter, in the parameter's own type, to the node."""
        if node not in self.tunable:
            self.reply(page, "set_param", False, f"{node} is not a node the desk tunes")
            return
        if not self.ready(node):
            self.reply(page, "set_param", False, f"{node} is not running")
            return

        def described(f) -> None:
            d = f.result().descriptors[0]
            try:
                param = Parameter(name, Parameter.Type(d.type), value_for_set(name, d.type, value))
            except ValueError as exc:
                self.reply(page, "set_param", False, str(exc), node=node, name=name)
                return
            self.set(page, "set_param", node, [param], name=name)
        self.clients[node].describe_parameters([name]).add_done_callback(described)

    def set(self, page: str, op: str, node: str, params: list, **extra) -> None:
        """Set `params` on `node`; the node's answer (its reason for a refusal) to the page."""
        if not self.ready(node):
            self.reply(page, op, False, f"{node} is not running", node=node, **extra)
            return

        def done(f) -> None:
            r = f.result().results[0]
            text = "set" if r.successful else (r.reason or "refused")
            self.reply(page, op, bool(r.successful), text, node=node, **extra)
            if op == "set_param":
                self.send_table(page, node)    # the table as the node holds it now
        self.clients[node].set_parameters(params).add_done_callback(done)
