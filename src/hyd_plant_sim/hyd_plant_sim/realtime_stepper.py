"""Keeping a RigSimulator locked to the wall clock (real time). No rclpy import.

A real-time simulator is driven by a periodic timer whose callbacks come late by a varying amount
(never early). `RealTimeStepper.tick(now_ns, emit)` is that callback's work:
- after start or reset it first finds the timer's phase: the most punctual of PHASE_TICKS ticks
  shows the schedule, and the current sample is re-stamped onto it -- so consumers see one clock,
  not a reset stamp and then a second change of phase;
- afterwards every period that is due is stepped (a late callback catches up), at most
  MAX_CATCH_UP in one tick; beyond that the stamps slip (the gap shows) instead.
Each sample produced is handed to `emit` at once, before the next step: whatever the caller
publishes with it (the true state, say) is that step's.
"""
from __future__ import annotations

from typing import Callable

from hyd_msgs_util.sample import MeasuredSample

from .simulator import RigSimulator

PHASE_TICKS = 20
"""Ticks watched after start or reset to find the timer's phase (20 ms at 1 kHz)."""
MAX_CATCH_UP = 1000
"""At most this many periods (1 s at 1 kHz) are caught up in one late tick; a longer stall (the
process was suspended) slips the stamps instead, and the gap shows."""

Emit = Callable[[MeasuredSample], None]


class RealTimeStepper:
    """Steps `sim` for the wall time that passed (see module docstring); counts what it did."""

    def __init__(self, sim: RigSimulator, phase_ticks: int = PHASE_TICKS,
                 max_catch_up: int = MAX_CATCH_UP):
        if phase_ticks < 1 or max_catch_up < 1:
            raise ValueError("phase_ticks and max_catch_up must be >= 1")
        self.sim = sim
        self.phase_ticks = int(phase_ticks)
        self.max_catch_up = int(max_catch_up)
        self.catch_ups = 0
        """Periods stepped beyond the first in a tick (the timer was late)."""
        self.slipped = 0
        """Periods not stepped but skipped in the stamps (a stall beyond max_catch_up)."""
        self._ticks: list[int] = []   # tick times while the phase is found [ns]
        self._phasing = True

    @property
    def phasing(self) -> bool:
        """True while the timer's phase is being found (no sample goes out yet)."""
        return self._phasing

    def rephase(self) -> None:
        """Find the timer's phase again before the next sample (after a reset of `sim`)."""
        self._phasing, self._ticks = True, []

    def tick(self, now_ns: int, emit: Emit) -> int:
        """One timer callback at clock time `now_ns` [ns]; each new sample goes to `emit`.
        Returns the number of samples emitted."""
        if self._phasing:
            return self._find_phase(now_ns, emit)
        period = self.sim.period_ns
        due = (now_ns - self.sim.stamp_ns) // period
        if due > self.max_catch_up:
            self.slipped += due - self.max_catch_up
            self.sim.slip(due - self.max_catch_up)
            due = self.max_catch_up
        if due > 1:
            self.catch_ups += due - 1
        for _ in range(max(due, 0)):
            emit(self.sim.step())
        return max(due, 0)

    def _find_phase(self, now_ns: int, emit: Emit) -> int:
        # A tick comes at its scheduled time plus some lateness, never before it. (Taken from the
        # first tick alone, its lateness went into the grid: seen, 0.65 ms late -> every later
        # tick looked 0.9 periods late, and 3 % of them stepped twice.) The sampling instants go
        # a quarter period before the scheduled ticks. (Timer.time_until_next_call() does not
        # follow the schedule under the EventsExecutor.)
        self._ticks.append(now_ns)
        if len(self._ticks) < self.phase_ticks:
            return 0
        period = self.sim.period_ns
        t0 = self._ticks[0]
        early = min(t - t0 - i * period for i, t in enumerate(self._ticks))
        scheduled = t0 + early + (len(self._ticks) - 1) * period
        self._phasing, self._ticks = False, []
        emit(self.sim.restamp(scheduled - period // 4))
        return 1
