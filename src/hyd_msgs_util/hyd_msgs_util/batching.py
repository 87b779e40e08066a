"""Collecting a 1 kHz signal into batches for the observers of the loop. No rclpy import.

Only the loop itself travels at the sample rate (the sample, the controller's command, the
selector's actuator command): rclpy spends of the order of 0.1 ms of a core on every message
event, so on two cores the number of messages per period decides real time. What the recorder,
the reference node and the evaluators need of those signals goes to them in batches of
`size` rows (contract.BATCH_INTERVAL_S, 20 ms: 50 messages a second instead of 1000).

A batch holds rows (stamp [ns], values) of one clock. It closes
- when it holds `size` rows;
- at a clock restart (sample_clock.clock_restarted: a stamp before the last one, off the period
  grid of the rows before, or the same stamp with other values):
  the rows of the old clock go out first, and the first row of the new clock goes out at once
  as a batch of its own -- an observer learns of a restarted rig without waiting a batch (the
  reference node must see the new clock before the controller can be given references for it);
- likewise for the very first row;
- when its first row is older than `max_age_s` of wall time (`due`): a loop that stopped or
  waits (lockstep) still gets its last rows out.
A row repeating the last one (a re-sent sample) stays in the batch: rows are kept as they came.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

from .sample_clock import clock_restarted

Row = tuple[int, tuple[float, ...]]


@dataclass
class Batcher:
    period_ns: int
    size: int
    max_age_s: float = 0.1
    rows: list[Row] = field(default_factory=list)
    _first_wall: float = 0.0
    _last: Optional[Row] = None

    def __post_init__(self) -> None:
        if self.size < 1 or self.period_ns <= 0:
            raise ValueError(f"batch size {self.size} and period {self.period_ns} ns must be positive")

    def restarts(self, stamp_ns: int, values: Sequence[float]) -> bool:
        """True if the row (`stamp_ns`, `values`) starts a new clock (see module docstring)."""
        last = self._last
        return clock_restarted(last[0] if last else None, last[1] if last else None, stamp_ns,
                               values, self.period_ns)

    def add(self, stamp_ns: int, values: Sequence[float], wall: float) -> list[list[Row]]:
        """Add a row; the batches it completes, oldest first (0, 1 or 2 of them)."""
        out = []
        row = (int(stamp_ns), tuple(values))
        restart = self.restarts(*row)
        if restart and self.rows:
            out.append(self._take())
        self._last = row
        if not self.rows:
            self._first_wall = wall
        self.rows.append(row)
        if restart or len(self.rows) >= self.size:
            out.append(self._take())
        return out

    def due(self, wall: float) -> Optional[list[Row]]:
        """The open batch if its first row waited longer than max_age_s, else None."""
        if self.rows and wall - self._first_wall >= self.max_age_s:
            return self._take()
        return None

    def flush(self) -> Optional[list[Row]]:
        """The open batch now (None if empty)."""
        return self._take() if self.rows else None

    def _take(self) -> list[Row]:
        rows, self.rows = self.rows, []
        return rows


def batch_size(rate_hz: float, interval_s: float) -> int:
    """Rows per batch for a signal at `rate_hz` batched every `interval_s` (at least 1)."""
    return max(1, int(round(rate_hz * interval_s)))
