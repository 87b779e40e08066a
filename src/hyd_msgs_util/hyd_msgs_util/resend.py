"""Sending a request again when its reply does not come: the one schedule the operator session
and the tests' probe share. Only for requests whose repetition changes nothing (parameter sets
and gets, hyd-rig's idempotent services): a reply has been seen to go missing on this machine
under load, and a request sent to a node restarted an instant ago goes to its dead predecessor
(discovery still lists it) and is never answered. No rclpy import.
"""
from __future__ import annotations

import time
from typing import Any, Callable, Optional

RESEND_FIRST_S = 1.0
"""A request unanswered this long [s] is sent again, then after twice as long, and so on."""


def resend_until_answered(send: Callable[[], Any], answered: Callable[[Any, float], bool],
                          timeout: float, on_resend: Callable[[float], None]) -> Optional[Any]:
    """`send()` -> a future; `answered(future, seconds)` waits at most that long [s] and says
    whether its reply came. Sent again after RESEND_FIRST_S, then 2x, 4x ... as long, until
    `timeout` [s] is spent; `on_resend(interval)` before each resend (say it: a lost reply must
    show). Returns the answered future, or None if none was answered in time."""
    end = time.monotonic() + timeout
    interval = RESEND_FIRST_S
    while True:
        future = send()
        if answered(future, max(min(interval, end - time.monotonic()), 0.0)):
            return future
        if time.monotonic() >= end:
            return None
        on_resend(interval)
        interval *= 2
