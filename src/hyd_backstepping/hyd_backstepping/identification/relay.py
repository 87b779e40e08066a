"""Relay feedback and the formulas of the relay test (seed 004 §6-8, eq. 7.1-7.3, Table 2).

No rclpy import. Units: position and error in m, relay output in V, times in s, R_crit in V/m.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


class RelayFeedback:
    """u = bias + M when the error e = x_set - x exceeds +eps, bias - M below -eps, and the last
    value in between (a relay with hysteresis; eps = 0 is the ideal relay of seed 004 Fig. 20).

    `bias` is the input that holds the piston at rest (the load needs some pump flow): the relay
    then swings symmetrically about the operating point, as seed 004 §6.1 step 2 asks."""

    def __init__(self, amplitude: float, hysteresis: float = 0.0, bias: float = 0.0,
                 u_limit: float = 10.0):
        if not (amplitude > 0.0 and math.isfinite(amplitude)):
            raise ValueError(f"relay amplitude must be > 0 V, got {amplitude!r}")
        if not (hysteresis >= 0.0 and math.isfinite(hysteresis)):
            raise ValueError(f"relay hysteresis must be >= 0 m, got {hysteresis!r}")
        if not math.isfinite(bias) or abs(bias) + amplitude > u_limit + 1e-9:
            raise ValueError(f"relay bias {bias!r} V +- amplitude {amplitude} V leaves "
                             f"+-{u_limit} V")
        self.amplitude, self.hysteresis, self.bias = amplitude, hysteresis, bias
        self.high = True          # start pushing: a relay at rest with e = 0 would never switch
        self.switches: int = 0

    def update(self, error: float) -> float:
        """The relay output [V] for the error e = x_set - x [m]; counts switches."""
        if error > self.hysteresis and not self.high:
            self.high, self.switches = True, self.switches + 1
        elif error < -self.hysteresis and self.high:
            self.high, self.switches = False, self.switches + 1
        return self.bias + (self.amplitude if self.high else -self.amplitude)


def critical_gain(amplitude: float, a_osc: float, hysteresis: float = 0.0) -> float:
    """R_crit = 4M / (pi A_osc) (eq. 7.1) [V/m]; with hysteresis eps > 0 the describing function of
    the relay is N(A) = 4M/(pi A) (sqrt(1 - (eps/A)^2) - j eps/A), and the oscillation sits where the
    plant's phase is -pi + asin(eps/A), not -pi: projecting -1/N onto the negative real axis gives
    the usual correction R_crit = 4M / (pi sqrt(A^2 - eps^2))."""
    if not a_osc > hysteresis:
        raise ValueError(f"oscillation amplitude {a_osc!r} m must exceed the hysteresis {hysteresis} m")
    return 4.0 * amplitude / (math.pi * math.sqrt(a_osc ** 2 - hysteresis ** 2))


def damping_ratio(r_crit: float, t_crit: float) -> float:
    """xi = R_crit T_crit / sqrt(16 pi^2 + R_crit^2 T_crit^2) (eq. 7.3). Not dimensionless: seed 004
    measured position in sensor volts, so R_crit must be given in the unit the caller chooses
    (see `IdentificationSettings.damping_position_unit`)."""
    rt = r_crit * t_crit
    return rt / math.sqrt(16.0 * math.pi ** 2 + rt ** 2)


def critical_frequency(t_crit: float, xi: float) -> float:
    """omega_crit = 2 pi / (T_crit sqrt(1 - xi^2)) (eq. 7.2) [rad/s]."""
    if not 0.0 <= xi < 1.0:
        raise ValueError(f"damping ratio must be in [0, 1), got {xi!r}")
    return 2.0 * math.pi / (t_crit * math.sqrt(1.0 - xi ** 2))


@dataclass(frozen=True)
class PidGains:
    """u = Kp (e + 1/Ti int e dt + Td de/dt) (seed 004 eq. 8.1). Kp [V/m], Ti, Td [s];
    Ti = inf: no integral action."""

    kind: str
    kp: float
    ti: float
    td: float

    @property
    def ki(self) -> float:
        """Kp / Ti [V/(m s)]."""
        return 0.0 if math.isinf(self.ti) else self.kp / self.ti

    @property
    def kd(self) -> float:
        """Kp Td [V s/m]."""
        return self.kp * self.td


# Ziegler-Nichols from the relay test (seed 004 Table 2): (Kp / R_crit, Ti / T_c, Td / T_c)
ZIEGLER_NICHOLS = {
    "P": (0.5, math.inf, 0.0),
    "PI": (0.45, 1.0 / 1.2, 0.0),
    "PD": (0.4, math.inf, 0.05),
    "PID": (0.6, 0.5, 0.125),
}


def ziegler_nichols(r_crit: float, t_crit: float) -> dict[str, PidGains]:
    """P, PI, PD and PID gains of Table 2 for critical gain R_crit [V/m] and period T_c [s]."""
    return {kind: PidGains(kind, kp * r_crit, ti * t_crit, td * t_crit)
            for kind, (kp, ti, td) in ZIEGLER_NICHOLS.items()}
