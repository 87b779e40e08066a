"""The answer of a core to an operator's request (start, stop, reset, select): done or refused,
with the text an operator reads. Requests are idempotent: asking for the state that is already
there is done (`already`), not refused -- a request sent again because its reply was lost gets
the same success, so no caller has to match refusal texts. No rclpy import."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Reply:
    done: bool          # the state asked for holds now
    message: str
    changed: bool = True  # False: it held already (a repeat changed nothing)

    @classmethod
    def ok(cls, message: str) -> "Reply":
        return cls(True, message)

    @classmethod
    def already(cls, message: str) -> "Reply":
        return cls(True, message, changed=False)

    @classmethod
    def refused(cls, reason: str) -> "Reply":
        return cls(False, reason, changed=False)

    def fill(self, response):
        """A std_srvs Trigger/SetBool response with this answer."""
        response.success, response.message = self.done, self.message
        return response
