"""Automatic relay identification over the stroke (seed 004 §7, rig.md §6). No rclpy import.

`RelaySweep` is the whole experiment as a state machine fed one measured sample per period; it
returns the pump command for that sample. For each set position in turn:

  move   -- a P controller (saturated, `position_gain`) brings the piston to the set position:
            at full flow (`move_profile` "p"), or along a smooth feasible path (`move_profile`
            "smooth": a trapezoidal velocity profile within `move_speed` and
            `move_acceleration`, its speed fed forward through `speed_per_volt`, the P term
            correcting what the feed-forward misses -- MoveProfile);
  rest   -- the error stays within `rest_band` for `rest_time`; the mean command over that time is
            the bias that holds the piston against the load (the relay swings about it);
  relay  -- RelayFeedback(M, eps, bias) in place of the controller; an OnlineDetector decides when
            the oscillation is sustained;
then the position's result (T_crit, A_osc, R_crit, xi, omega_crit, Ziegler-Nichols gains) is kept
and the next position follows. The sweep aborts -- and from then on commands 0 V -- on leaving
`band` around the set position, on no convergence, on a positioning timeout, on bad samples, or
when the caller calls `abort` (an all-stop). Units: SI (m, s, V; R_crit in V/m).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from hyd_plant_sim.rig_params import default_rig_params

from hyd_msgs_util.text_topics import (MOVE, RELAY, REST, SWEEP_ABORTED, SWEEP_DONE, SWEEP_IDLE,
                                      IdentificationProgress)

from hyd_backstepping.identification.move_profile import MoveProfile
from hyd_backstepping.identification.limit_cycle import DetectorSettings, LimitCycle, OnlineDetector
from hyd_backstepping.identification.relay import PidGains, RelayFeedback, critical_frequency, critical_gain, damping_ratio, \
    ziegler_nichols

# the sweep's states; those at a position are the progress topic's phase words (text_topics)
IDLE, DONE, ABORTED = "idle", "done", "aborted"
MOVE_PROFILES = ("p", "smooth")


@dataclass
class IdentificationSettings:
    """Parameters of the sweep (the node's ROS parameters, SI)."""

    positions: Sequence[float] = (0.05, 0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40, 0.45)  # m
    amplitude: float = 10.0         # V, relay amplitude M
    hysteresis: float = 0.0         # m, relay hysteresis eps
    position_gain: float = 5000.0   # V/m, P controller for moving to a set position
    move_profile: str = "p"         # "p": P at full flow; "smooth": MoveProfile + feed-forward
    move_speed: float = 0.0125      # m/s, the smooth profile's cruise (full flow: ~12.7 mm/s)
    move_acceleration: float = 0.2  # m/s^2, its acceleration and deceleration
    speed_per_volt: float = field(default_factory=lambda: default_rig_params().max_speed / 10.0)
    """m/s per V: the rig's piston speed per volt of pump command (full flow at 10 V), for the
    smooth profile's feed-forward"""
    rest_band: float = 50e-6        # m, |e| within this ...
    rest_time: float = 0.3          # s, ... for this long = at rest
    move_timeout: float = 30.0      # s, to reach rest at a set position
    band: float = 2e-3              # m, the relay phase aborts beyond this from the set position
    damping_position_unit: float = 1e-3  # m: eq. (7.3) takes R_crit in V per this length
    detector: DetectorSettings = field(default_factory=DetectorSettings)
    u_limit: float = 10.0           # V

    def check(self) -> str:
        """'' or why these settings cannot run."""
        if not self.positions:
            return "no positions"
        if any(not math.isfinite(p) for p in self.positions):
            return "positions must be finite"
        if not 0.0 < self.amplitude <= self.u_limit:
            return f"relay amplitude must be in (0, {self.u_limit}] V"
        if self.hysteresis < 0.0 or self.hysteresis >= self.band:
            return "hysteresis must be >= 0 and below the band"
        if self.rest_band <= 0.0 or self.rest_band >= self.band:
            return "rest band must be > 0 and below the band"
        if self.move_profile not in MOVE_PROFILES:
            return f"move profile must be one of {', '.join(MOVE_PROFILES)}"
        if not (self.move_speed > 0.0 and self.move_acceleration > 0.0
                and self.speed_per_volt > 0.0):
            return "move speed, acceleration and speed per volt must be > 0"
        if self.move_profile == "smooth" and self.move_speed > self.speed_per_volt * self.u_limit:
            return (f"move speed {self.move_speed * 1e3:g} mm/s exceeds the full flow "
                    f"{self.speed_per_volt * self.u_limit * 1e3:.3g} mm/s")
        return ""


@dataclass(frozen=True)
class PositionResult:
    """The relay test at one set position."""

    position: float        # m, set position
    limit_cycle: LimitCycle
    amplitude: float       # V, relay amplitude M
    hysteresis: float      # m
    bias: float            # V, the command that held the piston at rest there
    r_crit: float          # V/m (eq. 7.1, with the hysteresis correction)
    xi: float              # eq. (7.3), R_crit taken in V per damping_position_unit
    omega_crit: float      # rad/s (eq. 7.2)
    gains: dict            # {"P"|"PI"|"PD"|"PID": PidGains}
    relay_time: float      # s of relay operation until the oscillation was sustained
    position_time: float   # s spent at this position in all (move, rest, relay)
    cycles_needed: int     # relay cycles from switch-on to the decision

    @property
    def t_crit(self) -> float:
        return self.limit_cycle.period

    @property
    def a_osc(self) -> float:
        return self.limit_cycle.amplitude



def evaluate(position: float, cycle: LimitCycle, amplitude: float, hysteresis: float,
             damping_unit: float) -> tuple[float, float, float, dict[str, PidGains]]:
    """(R_crit [V/m], xi, omega_crit [rad/s], Z-N gains) of a limit cycle (eq. 7.1-7.3, Table 2)."""
    r = critical_gain(amplitude, cycle.amplitude, hysteresis)
    xi = damping_ratio(r * damping_unit, cycle.period)
    return r, xi, critical_frequency(cycle.period, xi), ziegler_nichols(r, cycle.period)


@dataclass(frozen=True)
class SweepFits:
    """Polynomial fits over position (numpy.polyfit coefficients, highest power first)."""

    frequency: np.ndarray   # omega_crit [rad/s] vs x [m], order 2
    damping: np.ndarray     # xi vs x [m], order 3
    frequency_rms: float    # rad/s, residual
    damping_rms: float


def fit_over_positions(results: Sequence[PositionResult]) -> Optional[SweepFits]:
    """omega_crit(x) of order 2 and xi(x) of order 3 (seed 004 §7.1.2); None if too few points
    (a polynomial fit needs more points than its order)."""
    if len(results) < 4:
        return None
    x = np.array([r.position for r in results])
    w = np.array([r.omega_crit for r in results])
    xi = np.array([r.xi for r in results])
    fw = np.polyfit(x, w, 2)
    fx = np.polyfit(x, xi, 3)
    return SweepFits(fw, fx, float(np.sqrt(np.mean((np.polyval(fw, x) - w) ** 2))),
                     float(np.sqrt(np.mean((np.polyval(fx, x) - xi) ** 2))))


class RelaySweep:
    """The identification over `settings.positions`, one sample per `update`."""

    def __init__(self, settings: IdentificationSettings):
        problem = settings.check()
        if problem:
            raise ValueError(problem)
        self.s = settings
        self.state = IDLE
        self.index = 0
        self.results: list[PositionResult] = []
        self.reason = ""
        self._phase_t0 = 0.0
        self._pos_t0 = 0.0
        self._rest_since: Optional[float] = None
        self._rest_u: list[float] = []
        self._relay: Optional[RelayFeedback] = None
        self.detector: Optional[OnlineDetector] = None
        self.profile: Optional[MoveProfile] = None   # the smooth move under way
        self._x_last = math.nan   # m, the newest measured position
        self.t_start: Optional[float] = None
        self.t_last = 0.0

    # ------------------------------------------------------------------ state
    @property
    def target(self) -> Optional[float]:
        return self.s.positions[self.index] if self.index < len(self.s.positions) else None

    @property
    def active(self) -> bool:
        """Moving, resting or in the relay test (not before the first sample, not at the end)."""
        return self.state in (MOVE, REST, RELAY)

    @property
    def finished(self) -> bool:
        """Done or aborted: from now on every command is 0 V."""
        return self.state in (DONE, ABORTED)

    @property
    def rig_time(self) -> float:
        """s of rig time from the first sample to the last."""
        return 0.0 if self.t_start is None else self.t_last - self.t_start

    def progress(self) -> str:
        """The progress topic's text (hyd_msgs_util.text_topics.IdentificationProgress)."""
        n = len(self.s.positions)
        if self.state == DONE:
            p = IdentificationProgress(SWEEP_DONE, count=n, rig_time=self.rig_time)
        elif self.state == ABORTED:
            p = IdentificationProgress(SWEEP_ABORTED, self.index + 1, n, reason=self.reason)
        elif self.state == IDLE:
            p = IdentificationProgress(SWEEP_IDLE)
        else:
            cycles = self.detector.cycles if self.state == RELAY and self.detector else None
            p = IdentificationProgress(self.state, self.index + 1, n, self.target, cycles)
        return p.text()

    def abort(self, reason: str) -> None:
        if not self.finished:
            self.state, self.reason = ABORTED, reason

    # ------------------------------------------------------------------ the loop
    def update(self, t: float, x: float) -> float:
        """The pump command [V] for the sample (t [s], measured x [m])."""
        if self.t_start is None:
            self.t_start = t
            self._enter(MOVE, t, x)
            self._pos_t0 = t
        self.t_last = t
        self._x_last = x
        if not self.active:
            return 0.0
        if not (math.isfinite(t) and math.isfinite(x)):
            self.abort(f"bad sample (t={t!r}, x={x!r})")
            return 0.0
        e = self.target - x
        if self.state == MOVE:
            if self.profile is not None and t < self.profile.t0 + self.profile.duration:
                return self._follow(t, x)
            if abs(e) <= self.s.rest_band:
                self._enter(REST, t)
            elif t - self._phase_t0 > self.s.move_timeout:
                self.abort(f"did not reach {self.target * 1e3:.1f} mm within "
                           f"{self.s.move_timeout:g} s")
                return 0.0
            return self._p(e)
        if self.state == REST:
            u = self._p(e)
            if abs(e) > self.s.rest_band:
                self._enter(MOVE, t, x)
                return u
            self._rest_u.append(u)
            if t - self._phase_t0 >= self.s.rest_time:
                self._start_relay(t)
                return self._relay.update(e)
            return u
        # RELAY
        if abs(e) > self.s.band:
            self.abort(f"left the band of +-{self.s.band * 1e3:g} mm around "
                       f"{self.target * 1e3:.1f} mm during the relay test")
            return 0.0
        u = self._relay.update(e)
        state = self.detector.update(t, x, self._relay.high)
        if state == "failed":
            self.abort(f"at {self.target * 1e3:.1f} mm: {self.detector.reason}")
            return 0.0
        if state == "converged":
            self._finish_position(t)
            if not self.active:
                return 0.0
            return self._follow(t, x) if self.profile is not None else self._p(self.target - x)
        return u

    def _p(self, e: float) -> float:
        lim = self.s.u_limit
        return max(-lim, min(lim, self.s.position_gain * e))

    def _follow(self, t: float, x: float) -> float:
        """The smooth move: the profile's speed fed forward, plus P on the error to its path."""
        r, v = self.profile.at(t)
        lim = self.s.u_limit
        return max(-lim, min(lim, v / self.s.speed_per_volt + self.s.position_gain * (r - x)))

    def _enter(self, state: str, t: float, x: Optional[float] = None) -> None:
        self.state, self._phase_t0 = state, t
        if state == REST:
            self._rest_u = []
        if state == MOVE:
            # a smooth move starts from where the piston is measured now
            self.profile = None
            if self.s.move_profile == "smooth" and x is not None:
                self.profile = MoveProfile(x, self.target, t, self.s.move_speed,
                                           self.s.move_acceleration)

    def _start_relay(self, t: float) -> None:
        bias = float(np.mean(self._rest_u)) if self._rest_u else 0.0
        # keep bias +- M inside the input range: the relay amplitude wins, the bias is clipped
        room = self.s.u_limit - self.s.amplitude
        bias = max(-room, min(room, bias))
        self._relay = RelayFeedback(self.s.amplitude, self.s.hysteresis, bias, self.s.u_limit)
        self.detector = OnlineDetector(self.s.detector)
        self._enter(RELAY, t)

    def _finish_position(self, t: float) -> None:
        cycle = self.detector.result
        r, xi, w, gains = evaluate(self.target, cycle, self.s.amplitude, self.s.hysteresis,
                                   self.s.damping_position_unit)
        self.results.append(PositionResult(
            self.target, cycle, self.s.amplitude, self.s.hysteresis, self._relay.bias, r, xi, w,
            gains, t - self._phase_t0, t - self._pos_t0, cycles_needed=self.detector.cycles))
        self.index += 1
        self._pos_t0 = t
        if self.index >= len(self.s.positions):
            self.state = DONE
        else:
            self._enter(MOVE, t, self._x_last)

    def fits(self) -> Optional[SweepFits]:
        return fit_over_positions(self.results)
