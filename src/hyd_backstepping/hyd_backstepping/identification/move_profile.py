"""The smooth path of the relay sweep's moves between set positions (sweep.py, `move_profile`
"smooth"). No rclpy import. Units: m, s, m/s, m/s^2."""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class MoveProfile:
    """A trapezoidal velocity profile from `start` to `end` [m] beginning at `t0` [s]: constant
    acceleration `a` [m/s^2] up to `v_max` [m/s] (a triangle if the distance is too short),
    cruise, and the mirror-image deceleration -- position and velocity continuous, the
    acceleration bounded: a path the pump can follow with headroom for the correction."""

    start: float
    end: float
    t0: float
    v_max: float
    a: float

    @property
    def _v(self) -> float:   # the peak speed reached [m/s]
        return min(self.v_max, math.sqrt(abs(self.end - self.start) * self.a))

    @property
    def duration(self) -> float:
        """s from t0 to the end of the move."""
        d, v = abs(self.end - self.start), self._v
        return 0.0 if d == 0.0 else d / v + v / self.a

    def at(self, t: float) -> tuple[float, float]:
        """(position [m], velocity [m/s]) at time t [s]; the end point, at rest, after it."""
        d, v, a = abs(self.end - self.start), self._v, self.a
        sign = 1.0 if self.end >= self.start else -1.0
        tau, total = t - self.t0, self.duration
        if d == 0.0 or tau >= total:
            return self.end, 0.0
        tau = max(tau, 0.0)
        ramp = v / a
        if tau < ramp:
            s, ds = 0.5 * a * tau ** 2, a * tau
        elif tau < total - ramp:
            s, ds = 0.5 * v * ramp + v * (tau - ramp), v
        else:
            left = total - tau
            s, ds = d - 0.5 * a * left ** 2, a * left
        return self.start + sign * s, sign * ds
