"""The working-mode selector: the only path from any command source to the actuators (rig.md §2, §4).

A state machine without ROS. Inputs: the automatic controller's pump command, the manual command
and its enable, mode requests, all-stop requests, reset requests, measured samples and the clock.
Output: `Actuation`s -- pump valve voltage, valve pattern V0..V6, load pressure setpoint -- each
stamped with the sample it answers, to be sent as they are produced.

Rules:
- Modes 1..5 apply the mode table's patterns; an unknown mode is refused with the reason. While
  an all-stop is latched only mode 2 may be requested.
- Manual override: while enabled, the manual command drives the pump and the controller's is
  ignored. Switching back to automatic is refused while the two differ by more than
  `manual_switch_limit` (bumpless or not at all).
- All-stop: one request from any source (service, topic, a fault below) gives 0 V and mode 2 at
  once (the Actuation is returned immediately, not at the next sample) and latches. Reset only by
  an explicit request, refused while the manual command is nonzero or the cause persists.
- Automatic all-stop on: a stale controller command (watchdog, in automatic operation), a stale or
  missing sample, a non-finite value anywhere, an end switch in the direction of motion, a
  pressure above the system limit.
- Return to start: mode 3 (the load cylinder pushes the working cylinder back) until the piston
  is at `start_position`, then mode 2.
In automatic operation the controller's command is forwarded as soon as it arrives (it carries
the stamp of the sample it answers); when stopped, manual or returning, the selector answers each
sample itself. Time is the caller's clock in nanoseconds (simulated time in lockstep) plus a wall
clock for the watchdogs that must fire even when simulated time stands still.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

from hyd_msgs_util.sample import MeasuredSample
from hyd_msgs_util.valve_modes import ALL_STOP_MODE, Pattern, ValveModeError, ValveModeTable

# the direction a mode moves the working piston for a positive pump voltage (+1 = extending);
# modes 3 and 5 move it by the load cylinder whatever the voltage (rig.md §2)
_DIRECTION_PER_VOLT = {1: 1, 4: -1}
_DIRECTION_FIXED = {3: -1, 5: 1, 2: 0}


# Refusals an operator-side session acts on (experiment.RigSession): one text each, imported there.
NOT_LATCHED = "no all-stop is latched"
LATCHED = "all-stop latched"
# How the causes of the timing trips read (a watchdog; the sample timeout): what a stall of the
# machine trips, which an operator repeats a run after (see is_timing_cause).
WATCHDOG = "watchdog"
NO_SAMPLE = "no sample for"


def is_timing_cause(cause: str) -> bool:
    """True for an all-stop by a watchdog or the sample timeout -- not by a pressure, an end
    switch, a bad value or a request."""
    return WATCHDOG in cause or cause.startswith(NO_SAMPLE)


@dataclass(frozen=True)
class SafetyLimits:
    """Read-only safety limits (config/selector.yaml `safety.*`), SI."""

    u_max: float = 10.0                 # V, pump valve range
    watchdog_s: float = 0.05            # s, controller command older than this: all-stop
    sample_timeout_s: float = 0.05      # s, no sample for this long: all-stop
    wall_watchdog_s: float = 0.5        # s of wall time, for when simulated time stands still
    pressure_limit: float = 250e5       # Pa, system pressure limit (§1)
    manual_switch_limit: float = 0.5    # V, manual -> automatic only if the commands agree this well


@dataclass(frozen=True)
class Actuation:
    """What the actuators get: pump voltage [V], valve pattern, load setpoint [Pa], stamp [ns]."""

    u: float
    pattern: Pattern
    load_pressure: float
    stamp_ns: int


@dataclass
class Event:
    """Something the node must log and report (kind: 'stop', 'reset', 'mode', 'refused', ...)."""

    kind: str
    text: str


@dataclass
class _Last:
    sample: Optional[MeasuredSample] = None
    sample_time: Optional[int] = None     # clock time it arrived [ns]
    sample_wall: Optional[float] = None
    ctrl_u: float = 0.0
    ctrl_time: Optional[int] = None       # clock time the last controller command arrived [ns]
    ctrl_wall: Optional[float] = None


@dataclass
class Selector:
    table: ValveModeTable
    limits: SafetyLimits
    load_pressure: float
    start_position: float = 0.01
    start_tolerance: float = 0.5e-3
    mode: int = ALL_STOP_MODE
    manual: bool = False
    u_manual: float = 0.0
    stopped: bool = False
    cause: str = ""
    returning: bool = False
    events: list[Event] = field(default_factory=list)
    last: _Last = field(default_factory=_Last)

    # ------------------------------------------------------------------ outputs
    @property
    def pattern(self) -> Pattern:
        return self.table.mode(ALL_STOP_MODE if self.stopped else self.mode).pattern

    def _u_now(self) -> float:
        if self.stopped or self.returning:
            return 0.0
        return self.u_manual if self.manual else self.last.ctrl_u

    def _act(self, u: float, stamp_ns: int) -> Actuation:
        return Actuation(u, self.pattern, self.load_pressure, stamp_ns)

    def _event(self, kind: str, text: str) -> None:
        self.events.append(Event(kind, text))

    def take_events(self) -> list[Event]:
        out, self.events = self.events, []
        return out

    @property
    def automatic(self) -> bool:
        """The controller's command goes to the pump."""
        return not (self.stopped or self.manual or self.returning)

    # ------------------------------------------------------------------ all-stop and reset
    def all_stop(self, cause: str) -> Actuation:
        """0 V and mode 2 now, latched. A second request keeps the first cause."""
        if not self.stopped:
            self.stopped, self.cause, self.returning = True, cause, False
            self._event("stop", f"ALL STOP: {cause}")
        stamp = self.last.sample.stamp_ns if self.last.sample else 0
        return self._act(0.0, stamp)

    def persisting_cause(self, now_ns: int) -> str:
        """Why a reset must be refused now ('' if none): a fault condition that still holds."""
        if self.manual and self.u_manual != 0.0:
            return f"the manual command is {self.u_manual:+.2f} V, not 0"
        s = self.last.sample
        if s is None or self.last.sample_time is None:
            return "no sample has been received"
        if now_ns - self.last.sample_time > self.limits.sample_timeout_s * 1e9:
            return "samples are stale"
        over = self._pressure_over(s)
        if over:
            return over
        return ""

    def reset(self, now_ns: int, reason: str = "operator reset") -> str:
        """Clear a latched all-stop; '' or why it is refused. The valves stay in mode 2 until a
        mode is requested."""
        if not self.stopped:
            return NOT_LATCHED
        problem = self.persisting_cause(now_ns)
        if problem:
            self._event("refused", f"reset refused: {problem}")
            return problem
        self._event("reset", f"all-stop reset ({reason}); it was: {self.cause}")
        self.stopped, self.cause, self.mode = False, "", ALL_STOP_MODE
        # a fresh watchdog: the controller's old command must not count against it
        self.last.ctrl_time, self.last.ctrl_wall = None, None
        return ""

    # ------------------------------------------------------------------ requests
    def request_mode(self, number: int) -> tuple[str, Optional[Actuation]]:
        """Select mode `number`; ('' or the reason it is refused, the Actuation to send)."""
        try:
            self.table.mode(number)
        except ValveModeError as exc:
            self._event("refused", f"mode request refused: {exc}")
            return str(exc), None
        if self.stopped and number != ALL_STOP_MODE:
            reason = f"{LATCHED} ({self.cause}): reset first"
            self._event("refused", f"mode {number} refused: {reason}")
            return reason, None
        self.mode, self.returning = number, False
        self._event("mode", f"mode {number} ({self.table.mode(number).name})")
        stamp = self.last.sample.stamp_ns if self.last.sample else 0
        return "", self._act(self._u_now(), stamp)

    def set_manual(self, enable: bool) -> str:
        """Manual override on/off; '' or why switching is refused."""
        if enable == self.manual:
            return ""
        if enable:
            self.manual = True
            self._event("manual", "manual override on: the controller's command is ignored")
            return ""
        diff = abs(self.last.ctrl_u - self.u_manual)
        if not self.stopped and diff > self.limits.manual_switch_limit:
            reason = (f"manual {self.u_manual:+.2f} V and controller {self.last.ctrl_u:+.2f} V differ by "
                      f"{diff:.2f} V > {self.limits.manual_switch_limit:g} V: not bumpless")
            self._event("refused", f"back to automatic refused: {reason}")
            return reason
        self.manual = False
        self._event("manual", "manual override off: the controller drives the pump")
        return ""

    def on_manual(self, u: float) -> tuple[str, Optional[Actuation]]:
        """A manual pump command [V]; ('' or why it is refused, Actuation if it applies now)."""
        if not math.isfinite(u):
            return "manual command not finite", self.all_stop(f"non-finite manual command ({u})")
        if abs(u) > self.limits.u_max:
            reason = f"manual command {u:+.2f} V outside +-{self.limits.u_max:g} V"
            self._event("refused", f"refused: {reason}")
            return reason, None
        self.u_manual = u
        if self.manual and not (self.stopped or self.returning):
            stamp = self.last.sample.stamp_ns if self.last.sample else 0
            return "", self._act(u, stamp)
        return "", None

    def return_to_start(self) -> str:
        """Run the cylinder back with mode 3 until `start_position`; '' or why not."""
        if self.stopped:
            return f"{LATCHED} ({self.cause}): reset first"
        if self.manual:
            return "manual override is on"
        s = self.last.sample
        if s is None:
            return "no sample yet"
        if s.x <= self.start_position + self.start_tolerance:
            return f"already at the start ({s.x * 1e3:.2f} mm)"
        self.returning, self.mode = True, 3
        self._event("mode", f"return to start: mode 3 until {self.start_position * 1e3:.1f} mm")
        return ""

    # ------------------------------------------------------------------ inputs
    def on_controller(self, stamp_ns: int, u: float, now_ns: int, wall: float) -> Optional[Actuation]:
        """The automatic controller's command; forwarded at once in automatic operation."""
        if not math.isfinite(u):
            return self.all_stop(f"non-finite controller command ({u})")
        if abs(u) > self.limits.u_max:
            return self.all_stop(f"controller command {u:+.2f} V outside +-{self.limits.u_max:g} V")
        self.last.ctrl_u, self.last.ctrl_time, self.last.ctrl_wall = u, now_ns, wall
        if self.automatic:
            return self._act(u, stamp_ns)
        return None

    def on_sample(self, s: MeasuredSample, now_ns: int, wall: float) -> Optional[Actuation]:
        """A measured sample: fault checks; answered here unless the controller answers it."""
        self.last.sample, self.last.sample_time, self.last.sample_wall = s, now_ns, wall
        was_returning = self.returning
        if not self.stopped:
            fault = self._pressure_over(s) or self._end_switch_ahead(s)
            if fault:
                return self.all_stop(fault)
        if self.returning and s.x <= self.start_position + self.start_tolerance:
            self.returning, self.mode = False, ALL_STOP_MODE
            self._event("mode", f"back at the start ({s.x * 1e3:.2f} mm): mode 2")
        if self.automatic and not was_returning:
            return None  # the controller answers this sample
        return self._act(self._u_now(), s.stamp_ns)  # incl. the switch to mode 2 ending a return

    def on_bad_input(self, what: str) -> Actuation:
        """A malformed or non-finite message on an input: all-stop."""
        return self.all_stop(what)

    def tick(self, now_ns: int, wall: float) -> Optional[Actuation]:
        """Watchdogs, called often (a few times per period)."""
        if self.stopped:
            return None
        last = self.last
        if (last.sample_time is not None and now_ns < last.sample_time) or (
                last.ctrl_time is not None and now_ns < last.ctrl_time):
            # the clock went back (a lockstep simulator reset): measure from now on
            last.sample_time = now_ns if last.sample_time is not None else None
            last.ctrl_time = now_ns if last.ctrl_time is not None else None
        lim = self.limits
        if self.last.sample_time is not None and (
                now_ns - self.last.sample_time > lim.sample_timeout_s * 1e9
                or wall - self.last.sample_wall > max(lim.wall_watchdog_s, lim.sample_timeout_s)):
            return self.all_stop(f"{NO_SAMPLE} {(now_ns - self.last.sample_time) * 1e-6:.0f} ms "
                                 f"({wall - self.last.sample_wall:.1f} s of wall time)")
        if self.automatic and self.last.sample_time is not None:
            # the controller must answer: judged from the later of its last command and the
            # moment automatic operation could start expecting one
            ref_t = self.last.ctrl_time
            ref_w = self.last.ctrl_wall
            if ref_t is None:
                self.last.ctrl_time, self.last.ctrl_wall = now_ns, wall  # start the watchdog
                return None
            if now_ns - ref_t > lim.watchdog_s * 1e9:
                if self.last.sample_time <= ref_t:
                    # the controller answered the newest sample: it is the samples that stopped
                    # (same trip, same time; the cause an operator needs is the missing samples)
                    return self.all_stop(
                        f"{NO_SAMPLE} {(now_ns - self.last.sample_time) * 1e-6:.0f} ms, so no "
                        f"controller command either: {WATCHDOG}")
                return self.all_stop(f"controller command stale (none for "
                                     f"{(now_ns - ref_t) * 1e-6:.0f} ms): {WATCHDOG}")
            if wall - ref_w > lim.wall_watchdog_s:
                gone = wall - self.last.sample_wall
                if gone > lim.wall_watchdog_s / 2:
                    # nothing came for most of the wait either (an unanswered sample is sent
                    # again every few 100 ms; its last one may not have reached the controller):
                    # it is the samples that stopped
                    return self.all_stop(f"{NO_SAMPLE} {gone:.1f} s of wall time, so no "
                                         f"controller command either: wall-clock {WATCHDOG}")
                return self.all_stop(f"controller command stale (none for {wall - ref_w:.1f} s "
                                     f"of wall time): wall-clock {WATCHDOG}")
        return None

    # ------------------------------------------------------------------ checks
    def _pressure_over(self, s: MeasuredSample) -> str:
        for name, p in (("p_A", s.p_a), ("p_B", s.p_b), ("p_L", s.p_l)):
            if p is not None and p > self.limits.pressure_limit:
                return (f"{name} = {p / 1e5:.1f} bar above the {self.limits.pressure_limit / 1e5:g} bar "
                        f"system limit")
        return ""

    def direction(self) -> int:
        """Where the working piston is being driven: +1 extending, -1 retracting, 0 not."""
        mode = ALL_STOP_MODE if self.stopped else self.mode
        if mode in _DIRECTION_FIXED:
            return _DIRECTION_FIXED[mode]
        u = self._u_now()
        return _DIRECTION_PER_VOLT[mode] * (1 if u > 0 else -1 if u < 0 else 0)

    def _end_switch_ahead(self, s: MeasuredSample) -> str:
        d = self.direction()
        if d > 0 and s.end_right:
            return "right end switch active while extending"
        if d < 0 and s.end_left and not self.returning:
            return "left end switch active while retracting"
        if d < 0 and s.end_left and self.returning:
            self.returning, self.mode = False, ALL_STOP_MODE  # the start is behind the switch
            self._event("mode", "return to start reached the left end switch: mode 2")
        return ""
