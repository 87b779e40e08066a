"""Running the relay identification sweep on the graph from a session, and waiting for its result."""
from __future__ import annotations

from std_msgs.msg import String
from std_srvs.srv import Trigger

from hyd_msgs_util.text_topics import TextTopicError, decode_result

from hyd_backstepping.experiments.errors import SessionError
from hyd_backstepping.experiments.session import RigSession
from hyd_backstepping.nodes import identification_node as ident


def run_identification(session: RigSession, timeout: float = 900.0, progress=print) -> dict:
    """Start the relay identification sweep and wait for its result (the parsed YAML of
    /hyd/identification/result); `progress(text)` sees every progress message. SessionError if
    it cannot start; an aborted sweep returns its result with state 'aborted'."""
    got: dict = {}
    seen: list[str] = []
    sub_r = session.node.create_subscription(String, ident.RESULT_TOPIC,
                                          lambda m: got.__setitem__("text", m.data), ident.LATCHED)
    sub_p = session.node.create_subscription(
        String, ident.PROGRESS_TOPIC, lambda m: (seen.append(m.data), progress(m.data)),
        ident.LATCHED)
    start = session.node.create_client(Trigger, ident.START_SERVICE)
    try:
        session._pause(0.2)  # a latched result of an earlier sweep arrives first: drop it
        got.clear()
        reply = session._call(start, ident.START_SERVICE, 30.0)
        if not reply.success:
            raise SessionError(f"identification refused to start: {reply.message}")
        session.spin_until(lambda: "text" in got, timeout, "the identification result")
        try:
            return decode_result(got["text"])
        except TextTopicError as exc:
            raise SessionError(str(exc)) from None
    finally:
        session.node.destroy_subscription(sub_r)
        session.node.destroy_subscription(sub_p)
        session.node.destroy_client(start)
