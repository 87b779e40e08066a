"""Pacing a lockstep simulation: at most `speed` times real time. No rclpy import.

In lockstep the plant advances one period per answered sample, as fast as the graph answers.
That is what a deterministic evaluation wants; an operator at the desk wants the rig to move at
the speed of the real one -- as Simulink's simulation pacing does -- and a loop that never
trips on a stall of the PC it runs on: paced, each sample goes out no sooner than one period of
wall time (divided by `speed`) after the one before. When the graph answers slower than that,
the simulated time runs slower than the wall clock for that spell (nothing trips: the loop's
watchdogs read simulated time) and catches up at most CATCH_UP_S of the lag afterwards; a
longer lag is given up, so that a stall is never followed by a burst of faster-than-real-time
motion.
"""
from __future__ import annotations

import math
from typing import Optional

CATCH_UP_S = 0.05
"""Of a lag behind the wall clock, at most this much [s] is caught up by sending samples as
soon as they are answered; the rest is given up (the simulated time stays behind)."""


class LockstepPacer:
    """When the next sample of a lockstep simulation may go out (see module docstring).

    `period_s`: the simulation's period [s]; `speed`: at most this many simulated seconds per
    wall second (0: unpaced, every delay is 0)."""

    def __init__(self, period_s: float, speed: float, catch_up_s: float = CATCH_UP_S):
        if not (math.isfinite(period_s) and period_s > 0.0):
            raise ValueError(f"period must be a positive number of seconds, got {period_s}")
        if not (math.isfinite(speed) and speed >= 0.0):
            raise ValueError(f"speed must be >= 0 (0: unpaced), got {speed}")
        if not (math.isfinite(catch_up_s) and catch_up_s >= 0.0):
            raise ValueError(f"catch_up_s must be >= 0, got {catch_up_s}")
        self.step_s = period_s / speed if speed > 0.0 else 0.0
        self.catch_up_s = catch_up_s
        self._due: Optional[float] = None   # wall time [s] the next sample is due
        self.given_up_s = 0.0
        """Lag [s] given up so far: how far the simulated time fell behind the wall clock."""

    @property
    def paced(self) -> bool:
        return self.step_s > 0.0

    def delay_s(self, now_s: float) -> float:
        """Seconds to wait from `now_s` (a monotonic wall time) before sending the next sample;
        the one after it is then due one step later."""
        if not self.paced:
            return 0.0
        due = now_s if self._due is None else self._due
        lag = now_s - due
        if lag > self.catch_up_s:
            self.given_up_s += lag - self.catch_up_s
            due = now_s - self.catch_up_s
        self._due = due + self.step_s
        return max(0.0, due - now_s)

    def restart(self) -> None:
        """Forget the schedule (a reset: the next sample goes out at once)."""
        self._due = None
