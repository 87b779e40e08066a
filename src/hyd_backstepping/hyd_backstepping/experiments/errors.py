"""What can go wrong when a session drives the graph."""
from __future__ import annotations

from hyd_msgs_util.stop_causes import StopCause


class SessionError(RuntimeError):
    """The graph did not do what was asked (the text says what and where)."""


class AllStopDuringRun(SessionError):
    """A run cut by an all-stop; `cause` is the selector's text, `code` its StopCause."""

    def __init__(self, name: str, cause: str, code: StopCause):
        super().__init__(f"all-stop during {name} [{code.value}]: {cause}")
        self.cause, self.code = cause, code

    @property
    def timing(self) -> bool:
        """Tripped by a watchdog or the sample timeout -- what a stall of the machine trips --
        not by a pressure, an end switch, a bad value or a request."""
        return self.code.timing


class UnexpectedAllStop(SessionError):
    """The selector is latched by a cause the session was not told to expect: it does not reset
    it (an operator must look at it)."""

    def __init__(self, cause: str, code: StopCause):
        super().__init__(f"the selector is latched [{code.value}]: {cause} -- a trip this session "
                         f"did not expect, not reset")
        self.cause, self.code = cause, code
