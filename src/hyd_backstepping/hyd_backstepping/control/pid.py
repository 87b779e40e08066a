"""PID position controller, the baseline against backstepping (seed 004 §8.1). No rclpy import.

    u = Kp (e + (1/Ti) int e dt - Td dx_f/dt),   e = x_d - x   [m], u [V]

- derivative on the measurement (a reference step does not kick the output), through a first-
  order filter of time constant Td/N (the 20 um encoder step differentiated at 1 kHz would be
  20 mm/s of noise otherwise);
- anti-windup by back-calculation: while the output is clamped to +-u_limit the integrator is
  driven back by (u_clamped - u_unclamped)/Tt, Tt = sqrt(Ti Td) (Astrom-Hagglund's choice; Ti
  when Td = 0);
- Ti = inf: no integral action. Discretised with the sample period, output held for one period
  (as the rig holds it).
Gains may be changed at run time (`set_gains`): the integral is held in volts, so a change of Kp
or Ti does not make it jump.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from hyd_msgs_util.sample import MeasuredSample

from hyd_backstepping.control.backstepping import ControlOutput
from hyd_backstepping.identification.relay import PidGains
from hyd_backstepping.reference.trajectories import RefPoint


@dataclass(frozen=True)
class PidSettings:
    gains: PidGains
    derivative_n: float = 10.0    # derivative filter: time constant Td / N
    u_limit: float = 10.0         # V


class PidController:
    """update(sample, reference) -> ControlOutput, like BacksteppingController."""

    def __init__(self, settings: PidSettings, period: float):
        if not period > 0.0:
            raise ValueError("period must be > 0 s")
        self.s, self.period = settings, period
        check_gains(settings.gains)
        self.reset()

    def reset(self) -> None:
        self.u = 0.0
        self._i = 0.0          # integral term, in V (Kp/Ti int e dt)
        self._d = 0.0          # filtered derivative term, in V
        self._x_prev: float | None = None

    def set_gains(self, gains: PidGains, *_ignored) -> None:
        check_gains(gains)
        self.s = replace(self.s, gains=gains)

    def update(self, s: MeasuredSample, ref: RefPoint) -> ControlOutput:
        g, h = self.s.gains, self.period
        x, xd = s.x, ref[0]
        if not (math.isfinite(x) and math.isfinite(xd)):
            self.reset()
            return ControlOutput(0.0, "non-finite position or reference: 0 V, PID reset",
                                 False, x, float("nan"), float("nan"))
        e = xd - x
        if self._x_prev is None:
            self._x_prev = x
        if g.td > 0.0:
            tf = g.td / self.s.derivative_n
            a = h / (tf + h)  # backward-Euler first-order filter of the derivative
            self._d = (1.0 - a) * self._d + a * (-g.kp * g.td * (x - self._x_prev) / h)
        else:
            self._d = 0.0
        self._x_prev = x
        v = g.kp * e + self._i + self._d
        lim = self.s.u_limit
        u = max(-lim, min(lim, v))
        if not math.isinf(g.ti):
            tt = math.sqrt(g.ti * g.td) if g.td > 0.0 else g.ti
            self._i += h * (g.kp / g.ti * e + (u - v) / tt)
        else:
            self._i = 0.0
        self.u = u
        return ControlOutput(u, "", u != v, x, float("nan"), -e)


def check_gains(g: PidGains) -> None:
    """ValueError unless Kp >= 0, Ti > 0 (inf allowed), Td >= 0, all finite except Ti."""
    if not (math.isfinite(g.kp) and g.kp >= 0.0):
        raise ValueError(f"Kp must be finite and >= 0 V/m, got {g.kp!r}")
    if not (g.ti > 0.0) or math.isnan(g.ti):
        raise ValueError(f"Ti must be > 0 s (inf: no integral action), got {g.ti!r}")
    if not (math.isfinite(g.td) and g.td >= 0.0):
        raise ValueError(f"Td must be finite and >= 0 s, got {g.td!r}")
