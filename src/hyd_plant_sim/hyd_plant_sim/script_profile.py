"""A piecewise-constant pump voltage script for open-loop runs. No rclpy import."""
from __future__ import annotations

import math
from typing import Sequence

from hyd_msgs_util.rig_limits import VALVE_VOLTAGE_MAX_V as U_LIMIT  # the valve's +-10 V


class VoltageScript:
    """Segments of (duration [s], voltage [V]); after the last one the voltage is 0 V."""

    def __init__(self, durations: Sequence[float], voltages: Sequence[float]):
        if len(durations) != len(voltages):
            raise ValueError(f"{len(durations)} segment durations but {len(voltages)} voltages")
        if not durations:
            raise ValueError("a script needs at least one segment")
        for d in durations:
            if not (isinstance(d, (int, float)) and math.isfinite(d) and d > 0):
                raise ValueError(f"segment duration {d!r} must be a positive number of seconds")
        for u in voltages:
            if not (isinstance(u, (int, float)) and math.isfinite(u) and abs(u) <= U_LIMIT):
                raise ValueError(f"segment voltage {u!r} must lie within +-{U_LIMIT:g} V")
        self.segments = [(float(d), float(u)) for d, u in zip(durations, voltages)]
        self.duration = sum(d for d, _ in self.segments)

    def voltage(self, t: float) -> float:
        """Pump voltage [V] at script time t [s]."""
        end = 0.0
        for d, u in self.segments:
            end += d
            if t < end:
                return u
        return 0.0
