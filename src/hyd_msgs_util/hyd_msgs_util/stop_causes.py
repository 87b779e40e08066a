"""Why the selector latched an all-stop: one stable code per kind of cause (issue 12).

Published as the value `cause_code` (the member's name) beside the readable `cause` on
/hyd/safety/state. Sessions, jobs and tests match these codes, never substrings of the text.
No rclpy here: the selector core uses it.
"""
from __future__ import annotations

import enum


class StopCause(str, enum.Enum):
    """The kinds of all-stop cause; the value is the code as published."""

    NONE = "NONE"                      # not latched
    REQUEST = "REQUEST"                # a request: service, topic (any node, incl. a sensor fault)
    WATCHDOG = "WATCHDOG"              # controller command stale in automatic operation
    NO_SAMPLE = "NO_SAMPLE"            # samples stale or stopped (lost plant / I/O data)
    BAD_INPUT = "BAD_INPUT"            # a malformed or non-finite message on an input
    COMMAND_RANGE = "COMMAND_RANGE"    # controller command outside the valve range
    END_SWITCH = "END_SWITCH"          # an end switch in the direction of motion
    OVERPRESSURE = "OVERPRESSURE"      # a pressure above the system limit

    @property
    def timing(self) -> bool:
        """A watchdog or the sample timeout: what a stall of the machine trips, which an operator
        repeats a run after -- not a pressure, an end switch, a bad value or a request."""
        return self in (StopCause.WATCHDOG, StopCause.NO_SAMPLE)

    @classmethod
    def parse(cls, text: str) -> "StopCause":
        """The code from its published name; ValueError for anything else."""
        try:
            return cls(text)
        except ValueError:
            raise ValueError(f"unknown all-stop cause code {text!r}") from None
