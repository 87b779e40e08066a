"""The relay identification's sweep as a pump law (loop.PumpLaw) for the pump-command loop. No
rclpy import.

`SweepLaw` holds the present RelaySweep (none before the first start): 0 V while idle and after
the sweep ended, the sweep's command while it runs. It follows no reference (the loop gives it
none); `interrupt` aborts a running sweep -- the loop answered a sample in its stead (a stale
sample), the selector latched an all-stop, a malformed sample came -- and a restart of the rig's
clock (`reset`: a simulator reset, the piston is elsewhere and the sweep's time went back) aborts
it too. `on_progress` hears the sweep's progress text whenever it changes, `on_position` each
position's result as it is finished, both within `update`, before the command goes out.
"""
from __future__ import annotations

import math
from typing import Callable, Optional

from hyd_msgs_util.sample import MeasuredSample
from hyd_msgs_util.units import S_PER_NS

from hyd_backstepping.control.backstepping import ControlOutput
from hyd_backstepping.identification.sweep import IdentificationSettings, PositionResult, RelaySweep
from hyd_backstepping.reference.trajectories import RefPoint

CLOCK_RESTART = "the rig's clock restarted (simulator reset)"


class SweepLaw:
    """The sweep of the module docstring; `sweep` None until the first `start`."""

    def __init__(self, on_progress: Callable[[str], None] = lambda text: None,
                 on_position: Callable[[int, PositionResult], None] = lambda i, r: None):
        self.sweep: Optional[RelaySweep] = None
        self.u = 0.0
        self.on_progress = on_progress
        self.on_position = on_position
        self.stopped = False
        """The selector's all-stop is latched: no sweep may run."""

    @property
    def running(self) -> bool:
        """A sweep was started and has not ended (done or aborted)."""
        return self.sweep is not None and not self.sweep.finished

    def start(self, settings: IdentificationSettings) -> RelaySweep:
        """A new sweep, from the next sample on (ValueError for settings it cannot run)."""
        self.sweep = RelaySweep(settings)
        return self.sweep

    def interrupt(self, reason: str) -> None:
        """Abort a running sweep: 0 V from now on (nothing happens when none runs)."""
        if self.running:
            self.sweep.abort(reason)

    def all_stop(self, stopped: bool, cause: str = "") -> None:
        """The selector's latched all-stop (`stopped`) with its cause: aborts a running sweep."""
        self.stopped = stopped
        if stopped:
            self.interrupt(f"all-stop: {cause}")

    def reset(self) -> None:
        self.interrupt(CLOCK_RESTART)

    def update(self, s: MeasuredSample, ref: Optional[RefPoint] = None) -> ControlOutput:
        """The sweep's command for `s` (0 V unless a sweep runs); `ref` is not used."""
        self.u = self._command(s)
        return ControlOutput(self.u, "", False, s.x, math.nan, math.nan)

    def _command(self, s: MeasuredSample) -> float:
        sweep = self.sweep
        if not self.running:
            return 0.0
        if self.stopped:
            sweep.abort("all-stop")
            return 0.0
        index, state = sweep.index, sweep.state
        u = sweep.update(s.stamp_ns * S_PER_NS, s.x)
        if sweep.index != index:
            self.on_position(index, sweep.results[-1])
        if (sweep.index, sweep.state) != (index, state):
            self.on_progress(sweep.progress())
        return 0.0 if sweep.finished else u
