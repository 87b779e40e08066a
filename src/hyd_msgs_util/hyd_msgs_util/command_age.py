"""The actuator edge's own command-age limit (issue 12, rule 3: a dead selector leaves no voltage
on the outputs). No rclpy import.

The simulator and the I/O bridge hold the last actuator command between commands. Without a
limit on its age, a selector that dies (SIGKILL, a crash, a frozen process) leaves the last pump
voltage on the rig for good. `CommandAgeLimit` judges the age of the newest valid pump command on
a steady clock (the caller's, seconds -- `time.monotonic()`): once it is older than `limit_s`
(whatever the reason: the selector dead or frozen, or cut off from the samples -- a live selector
answers every sample itself whenever it is not forwarding a controller's command, idle in
mode 2 included), the outputs go to 0 V and the mode-2 valve pattern (the caller applies them), once, with a cause
to log and report; the next valid command clears it (the selector, running again, decides).
Before the first command nothing is judged: the outputs are at their power-up 0 V already.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional


@dataclass
class CommandAgeLimit:
    """Age limit of the pump command at the actuator edge (see module docstring).

    `limit_s` [s]: the longest admissible gap between two valid pump commands (a few of the
    selector's watchdog periods: the selector answers every 1 ms sample)."""

    limit_s: float
    last_s: Optional[float] = None
    """Steady-clock time of the newest valid command [s]; None: none yet since power-up."""
    timed_out: bool = False
    """The outputs are held at 0 V and mode 2 for want of a fresh command."""
    count: int = 0
    """Timeouts since start."""
    cause: str = ""
    """The newest timeout's cause, for the log and /diagnostics ('' if none yet)."""

    def __post_init__(self) -> None:
        if not self.limit_s > 0.0:
            raise ValueError(f"the command age limit must be > 0 s, got {self.limit_s!r}")

    def fresh(self, now_s: float) -> bool:
        """A valid pump command arrived at `now_s` [s]; True if it ends a timeout."""
        self.last_s = now_s
        if self.timed_out:
            self.timed_out = False
            return True
        return False

    def check(self, now_s: float) -> bool:
        """Judge the age at `now_s` [s]; True exactly when a timeout begins now (the caller
        applies 0 V and mode 2, logs `cause` once and reports it). Cheap: call it every period."""
        if self.timed_out or self.last_s is None:
            return False
        age = now_s - self.last_s
        if age <= self.limit_s:
            return False
        self.timed_out = True
        self.count += 1
        self.cause = (f"no actuator pump command for {age * 1e3:.0f} ms (limit "
                      f"{self.limit_s * 1e3:.0f} ms): the selector gone, stalled or silent -- "
                      f"outputs at 0 V, valves in mode 2 until fresh commands come")
        return True
