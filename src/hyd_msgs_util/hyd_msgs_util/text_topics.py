"""The one home of the std_msgs/String topics' formats: a typed encoder and decoder for each
(contract.py names the topics). Publishers encode, subscribers -- nodes, the session, the bag
analyses -- decode here; nobody else splits these strings. No rclpy import.

- /hyd/reference/status: ReferenceStatus, '<trajectory>:<idle|running|done|stopped>:<start stamp ns>'
- /hyd/identification/progress: IdentificationProgress, 'position i of N (x mm): move|rest|relay[, k
  cycles]', 'done: N positions in t s', 'aborted at position i of N: <reason>' or 'idle'
- /hyd/identification/result: the sweep's result as YAML (a mapping; identification/result.py
  gives its layout)
- /hyd/safety/all_stop_request: the cause, free text, not empty
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any, Optional

import yaml


class TextTopicError(ValueError):
    """A message on a text topic that is not in its format (the text says which and why)."""


# ------------------------------------------------------------------ reference status
IDLE, RUNNING, DONE, STOPPED = "idle", "running", "done", "stopped"
REFERENCE_STATES = (IDLE, RUNNING, DONE, STOPPED)


@dataclass(frozen=True)
class ReferenceStatus:
    trajectory: str
    state: str          # one of REFERENCE_STATES
    start_ns: int       # the run's start stamp [ns] (0 before any start)

    def text(self) -> str:
        """The topic's form: '<trajectory>:<state>:<start stamp ns>'."""
        return f"{self.trajectory}:{self.state}:{self.start_ns}"

    @classmethod
    def parse(cls, text: str) -> "ReferenceStatus":
        """TextTopicError unless `text` is in the topic's form (a trajectory name may hold ':')."""
        try:
            name, state, start = text.rsplit(":", 2)
            start_ns = int(start)
        except ValueError:
            raise TextTopicError(f"reference status {text!r}: not '<trajectory>:<state>:<start ns>'") \
                from None
        if state not in REFERENCE_STATES:
            raise TextTopicError(f"reference status {text!r}: state {state!r} is not one of "
                                 f"{', '.join(REFERENCE_STATES)}")
        return cls(name, state, start_ns)


# ------------------------------------------------------------------ identification progress
MOVE, REST, RELAY, SWEEP_DONE, SWEEP_ABORTED, SWEEP_IDLE = "move", "rest", "relay", "done", "aborted", "idle"
_POSITION = re.compile(r"position (\d+) of (\d+) \(([-0-9.]+) mm\): (move|rest|relay)(?:, (\d+) cycles)?$")
_DONE = re.compile(r"done: (\d+) positions in ([0-9.]+) s$")
_ABORTED = re.compile(r"aborted at position (\d+) of (\d+): (.*)$", re.S)


@dataclass(frozen=True)
class IdentificationProgress:
    phase: str                    # MOVE, REST, RELAY (at a position), SWEEP_DONE, SWEEP_ABORTED, SWEEP_IDLE
    index: int = 0                # position, from 1 (0: none)
    count: int = 0                # positions in the sweep
    position: float = 0.0         # m, the position's set point (move/rest/relay)
    cycles: Optional[int] = None  # relay cycles counted so far (relay)
    rig_time: float = 0.0         # s, the whole sweep's (done)
    reason: str = ""              # why it was aborted

    def text(self) -> str:
        if self.phase == SWEEP_IDLE:
            return "idle"
        if self.phase == SWEEP_DONE:
            return f"done: {self.count} positions in {self.rig_time:.1f} s"
        if self.phase == SWEEP_ABORTED:
            return f"aborted at position {self.index} of {self.count}: {self.reason}"
        extra = f", {self.cycles} cycles" if self.phase == RELAY and self.cycles is not None else ""
        return f"position {self.index} of {self.count} ({self.position * 1e3:.1f} mm): {self.phase}{extra}"

    @classmethod
    def parse(cls, text: str) -> "IdentificationProgress":
        if text == "idle":
            return cls(SWEEP_IDLE)
        m = _POSITION.match(text)
        if m:
            return cls(m.group(4), int(m.group(1)), int(m.group(2)), float(m.group(3)) * 1e-3,
                       None if m.group(5) is None else int(m.group(5)))
        m = _DONE.match(text)
        if m:
            return cls(SWEEP_DONE, count=int(m.group(1)), rig_time=float(m.group(2)))
        m = _ABORTED.match(text)
        if m:
            return cls(SWEEP_ABORTED, int(m.group(1)), int(m.group(2)), reason=m.group(3))
        raise TextTopicError(f"identification progress {text!r}: not in the topic's format")


# ------------------------------------------------------------------ identification result
def encode_result(result: dict[str, Any]) -> str:
    """The sweep's result (identification/result.py's mapping) as the topic's YAML."""
    return yaml.safe_dump(result, sort_keys=False)


def decode_result(text: str) -> dict[str, Any]:
    """The mapping of a result message; TextTopicError if it is not YAML or not a mapping."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise TextTopicError(f"identification result: not YAML ({exc})") from None
    if not isinstance(value, dict):
        raise TextTopicError(f"identification result: a {type(value).__name__}, not a mapping")
    return value


# ------------------------------------------------------------------ all-stop request
def encode_stop_request(cause: str) -> str:
    """A request's text: its cause (a request without one would be a stop nobody can explain)."""
    cause = cause.strip()
    if not cause:
        raise TextTopicError("an all-stop request needs a cause")
    return cause


def decode_stop_request(text: str) -> str:
    """The cause of a request; an empty one is still a request (fail closed), named as such."""
    return text.strip() or "(no cause given)"
