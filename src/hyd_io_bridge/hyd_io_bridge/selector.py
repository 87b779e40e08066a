"""The working-mode selector: the only path from any command source to the actuators (rig.md §2, §4).

A state machine without ROS. Inputs: the automatic controller's pump command, the manual command
and its enable, mode requests, all-stop requests, reset requests, measured samples and the clock.
Output: `Actuation`s -- pump valve voltage, valve pattern V0..V6, load pressure setpoint -- each
stamped with the sample it answers, to be sent as they are produced.

Rules:
- Start-up: idle in mode 2 at 0 V, not latched (issue 12 rule 4). Nothing moves until a mode is
  requested -- the deliberate start of IEC 60204-1 §7.5 -- and an idle graph does not trip by
  itself: the controller watchdog arms only when a forwarding mode is entered, the sample
  timeout when the selector leaves idle (mode 2, no manual override, no return). Instead, a
  request for another mode is refused while the samples are missing or stale.
- Modes 1..5 apply the mode table's patterns; an unknown mode is refused with the reason. While
  an all-stop is latched only mode 2 may be requested. Only modes 1 and 4 (the pump drives the
  working cylinder) forward the controller's command; in modes 2, 3 and 5 the selector answers
  every sample itself with 0 V.
- Nothing old gets through (rule 5): entering a mode (also after a reset) sets a fence at the
  newest sample; only a controller command stamped for a sample after it reaches the pump.
- Manual override: while enabled, the manual command drives the pump and the controller's is
  ignored; it also ends a return to start. Switching back to automatic is refused while the two
  differ by more than `manual_switch_limit` (bumpless or not at all). Dead-man (rule 6): a manual
  command not repeated within `manual_timeout_s` of wall time falls to 0 V (and, if the piston
  was being driven, the valves to mode 2), reported.
- All-stop: one request from any source (service, topic, a fault below) gives 0 V and mode 2 at
  once (the Actuation is returned immediately, not at the next sample) and latches. Reset only by
  an explicit request, refused while the manual command is nonzero or the cause persists.
- Automatic all-stop on: a stale controller command (watchdog, in a forwarding mode), a stale or
  missing sample, a non-finite value anywhere, an end switch in the direction of motion, a
  pressure above the system limit.
- Return to start: mode 3 (the load cylinder pushes the working cylinder back) until the piston
  is at `start_position`, then mode 2.
In a forwarding mode the controller's command is forwarded as soon as it arrives (it carries
the stamp of the sample it answers); otherwise -- stopped, manual, returning, modes 2, 3, 5 --
the selector answers each sample itself. Every all-stop carries a `StopCause` code beside its
text. Time is the caller's clock in nanoseconds (simulated time in lockstep) plus a wall
clock for the watchdogs that must fire even when simulated time stands still.

Long because it is one state machine: every rule above acts on the same state (mode, latch,
fence, manual, return), and a reviewer checks the rules against the code in one file.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

from hyd_msgs_util import rig_limits
from hyd_msgs_util.sample import MeasuredSample
from hyd_msgs_util.service_reply import Reply
from hyd_msgs_util.stop_causes import StopCause
from hyd_msgs_util.units import NS_PER_S, S_PER_NS
from hyd_msgs_util.valve_modes import ALL_STOP_MODE, Pattern, ValveModeError, ValveModeTable

# the direction a mode moves the working piston for a positive pump voltage (+1 = extending);
# modes 3 and 5 move it by the load cylinder whatever the voltage (rig.md §2)
_DIRECTION_PER_VOLT = {1: 1, 4: -1}
_DIRECTION_FIXED = {3: -1, 5: 1, 2: 0}
FORWARDING_MODES = tuple(_DIRECTION_PER_VOLT)
"""The modes in which the pump drives the working cylinder: only these forward the controller's
command, and only in these does the controller watchdog run."""


ALSO_KEPT = 3
"""Causes kept beside the first while an all-stop is latched (Selector.also)."""


# Refusals an operator-side session acts on (experiment.RigSession): one text each, imported there.
NOT_LATCHED = "no all-stop is latched"
LATCHED = "all-stop latched"
STALE_SAMPLES = "samples are stale"
NEVER_SAMPLED = "no sample has been received"
# How the causes of the timing trips read (the codes are StopCause.WATCHDOG / NO_SAMPLE)
WATCHDOG = "watchdog"
NO_SAMPLE = "no sample for"


@dataclass(frozen=True)
class SafetyLimits:
    """Read-only safety limits (config/selector.yaml `safety.*`), SI. Bounded by the rig's hard
    limits (rig_limits): `problem()` says what lies outside them."""

    u_max: float = rig_limits.VALVE_VOLTAGE_MAX_V          # V, pump valve range
    watchdog_s: float = 0.05            # s, controller command older than this: all-stop
    sample_timeout_s: float = 0.05      # s, no sample for this long: all-stop
    wall_watchdog_s: float = 0.5        # s of wall time, for when simulated time stands still
    pressure_limit: float = rig_limits.SYSTEM_PRESSURE_LIMIT_PA  # Pa, system limit (§1)
    manual_switch_limit: float = 0.5    # V, manual -> automatic only if the commands agree this well
    manual_timeout_s: float = 0.3       # s of wall time, manual command not repeated: 0 V

    def problem(self) -> str:
        """'' if every limit lies within what the rig allows, else the first that does not."""
        bounds = (("u_max", 0.1, rig_limits.VALVE_VOLTAGE_MAX_V, "V"),
                  ("watchdog_s", 1e-3, rig_limits.WATCHDOG_MAX_S, "s"),
                  ("sample_timeout_s", 1e-3, rig_limits.WATCHDOG_MAX_S, "s"),
                  ("wall_watchdog_s", 0.01, rig_limits.WALL_WATCHDOG_MAX_S, "s"),
                  ("pressure_limit", 1e5, rig_limits.SYSTEM_PRESSURE_LIMIT_PA, "Pa"),
                  ("manual_switch_limit", 0.0, rig_limits.MANUAL_SWITCH_LIMIT_MAX_V, "V"),
                  ("manual_timeout_s", 0.05, rig_limits.MANUAL_TIMEOUT_MAX_S, "s"))
        for name, low, high, unit in bounds:
            value = getattr(self, name)
            if not (math.isfinite(value) and low <= value <= high):
                return f"safety.{name} = {value:g} {unit} is outside what the rig allows [{low:g}, {high:g}] {unit}"
        return ""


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
    ctrl_stamp: Optional[int] = None      # stamp of the sample the last controller command answers [ns]
    ctrl_sent: bool = False               # that command went to the pump
    ctrl_time: Optional[int] = None       # clock time the last fresh controller command arrived [ns]
    ctrl_wall: Optional[float] = None
    manual_wall: Optional[float] = None   # wall time the last manual command arrived [s]
    idle_time: Optional[int] = None       # clock time the selector was last seen idle [ns]
    idle_wall: Optional[float] = None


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
    cause_code: StopCause = StopCause.NONE
    also: tuple[str, ...] = ()
    """Further causes of all-stop that came while latched (the newest ALSO_KEPT), cleared by reset."""
    returning: bool = False
    fence: Optional[int] = None
    """Stamp [ns] of the newest sample when the present mode was entered: only a controller
    command for a later sample reaches the pump (None: no sample yet, any stamp is later)."""
    fenced: int = 0
    """Controller commands that came for a sample at or before the fence (counted, not sent)."""
    events: list[Event] = field(default_factory=list)
    last: _Last = field(default_factory=_Last)

    # ------------------------------------------------------------------ outputs
    @property
    def pattern(self) -> Pattern:
        return self.table.mode(ALL_STOP_MODE if self.stopped else self.mode).pattern

    def _u_now(self) -> float:
        if self.stopped or self.returning:
            return 0.0
        if self.manual:
            return self.u_manual
        return self.last.ctrl_u if self.forwarding and self._fresh(self.last.ctrl_stamp) else 0.0

    def _fresh(self, stamp_ns: Optional[int]) -> bool:
        """A controller command for this stamp answers a sample after the fence."""
        return stamp_ns is not None and (self.fence is None or stamp_ns > self.fence)

    def _set_fence(self) -> None:
        self.fence = self.last.sample.stamp_ns if self.last.sample else None
        # a fresh watchdog: the controller's old command must not count against it (nor for it)
        self.last.ctrl_time, self.last.ctrl_wall = None, None

    def _act(self, u: float, stamp_ns: int) -> Actuation:
        return Actuation(u, self.pattern, self.load_pressure, stamp_ns)

    def _event(self, kind: str, text: str) -> None:
        self.events.append(Event(kind, text))

    def take_events(self) -> list[Event]:
        out, self.events = self.events, []
        return out

    @property
    def automatic(self) -> bool:
        """No stop, manual override or return to start: the requested mode rules."""
        return not (self.stopped or self.manual or self.returning)

    @property
    def idle(self) -> bool:
        """Mode 2 at 0 V by request, nothing else going on: nothing can move the rig."""
        return self.automatic and self.mode == ALL_STOP_MODE

    def samples_problem(self, now_ns: int, wall: float) -> str:
        """'' if a sample came within the sample timeout (in rig and in wall time), else why not."""
        last, lim = self.last, self.limits
        if last.sample_time is None:
            return NEVER_SAMPLED
        age, age_wall = (now_ns - last.sample_time) * S_PER_NS, wall - last.sample_wall
        if age > lim.sample_timeout_s or age_wall > max(lim.wall_watchdog_s, lim.sample_timeout_s):
            return f"{STALE_SAMPLES} (none for {age * 1e3:.0f} ms, {age_wall:.1f} s of wall time)"
        return ""

    @property
    def forwarding(self) -> bool:
        """The controller's command goes to the pump (automatic operation in mode 1 or 4)."""
        return self.automatic and self.mode in FORWARDING_MODES

    # ------------------------------------------------------------------ all-stop and reset
    def all_stop(self, cause: str, code: StopCause = StopCause.REQUEST) -> Actuation:
        """0 V and mode 2 now, latched. A second request keeps the first cause; a different
        cause while latched goes into `also` (the newest ALSO_KEPT): two sources that see one
        fault -- the I/O bridge's over-range request and the NaN in its sample -- reach the
        selector in either order, and the operator sees both."""
        if not self.stopped:
            self.stopped, self.cause, self.cause_code, self.returning = True, cause, code, False
            self._event("stop", f"ALL STOP [{code.value}]: {cause}")
        elif cause != self.cause and cause not in self.also:
            self.also = (self.also + (cause,))[-ALSO_KEPT:]
            self._event("also", f"while latched [{self.cause_code.value}], also: {cause}")
        stamp = self.last.sample.stamp_ns if self.last.sample else 0
        return self._act(0.0, stamp)

    def persisting_cause(self, now_ns: int) -> str:
        """Why a reset must be refused now ('' if none): a fault condition that still holds."""
        if self.manual and self.u_manual != 0.0:
            return f"the manual command is {self.u_manual:+.2f} V, not 0"
        s = self.last.sample
        if s is None or self.last.sample_time is None:
            return NEVER_SAMPLED
        if now_ns - self.last.sample_time > self.limits.sample_timeout_s * NS_PER_S:
            return STALE_SAMPLES
        over = self._pressure_over(s)
        if over:
            return over
        return ""

    def request_reset(self, now_ns: int, reason: str = "operator reset") -> Reply:
        """The reset an operator asks for, idempotent: with no all-stop latched it is done
        already (a request repeated because its reply was lost succeeds the same way)."""
        if not self.stopped:
            return Reply.already(NOT_LATCHED)
        problem = self.reset(now_ns, reason)
        if problem:
            return Reply.refused(problem)
        return Reply.ok("all-stop reset; valves in mode 2 until a mode is requested")

    def reset(self, now_ns: int, reason: str = "operator reset") -> str:
        """Clear a latched all-stop; '' or why it is refused. The valves stay in mode 2 until a
        mode is requested."""
        if not self.stopped:
            return NOT_LATCHED
        problem = self.persisting_cause(now_ns)
        if problem:
            self._event("refused", f"reset refused: {problem}")
            return problem
        self._event("reset", f"all-stop reset ({reason}); it was [{self.cause_code.value}]: {self.cause}")
        self.stopped, self.cause, self.cause_code, self.mode = False, "", StopCause.NONE, ALL_STOP_MODE
        self.also = ()
        self._set_fence()  # the controller's command from before the stop never reaches the pump
        return ""

    # ------------------------------------------------------------------ requests
    def request_mode(self, number: int, now_ns: int, wall: float) -> tuple[str, Optional[Actuation]]:
        """Select mode `number` at clock time `now_ns` / wall time `wall`; ('' or the reason it
        is refused, the Actuation to send). Any mode but 2 needs fresh samples."""
        try:
            self.table.mode(number)
        except ValveModeError as exc:
            self._event("refused", f"mode request refused: {exc}")
            return str(exc), None
        if self.stopped and number != ALL_STOP_MODE:
            reason = f"{LATCHED} ({self.cause}): reset first"
            self._event("refused", f"mode {number} refused: {reason}")
            return reason, None
        stale = self.samples_problem(now_ns, wall) if number != ALL_STOP_MODE else ""
        if stale:
            self._event("refused", f"mode {number} refused: {stale}")
            return stale, None
        self.mode, self.returning = number, False
        self._set_fence()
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
            if self.returning:  # manual takes precedence over the return as well
                self.returning, self.mode = False, ALL_STOP_MODE
                self._event("mode", "return to start ended by the manual override: mode 2")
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

    def on_manual(self, u: float, wall: float) -> tuple[str, Optional[Actuation]]:
        """A manual pump command [V] at wall time `wall` [s]: it holds for `manual_timeout_s`
        and must be repeated (the dead-man); ('' or why it is refused, Actuation if it applies
        now)."""
        if not math.isfinite(u):
            return "manual command not finite", self.all_stop(f"non-finite manual command ({u})",
                                                              StopCause.BAD_INPUT)
        if abs(u) > self.limits.u_max:
            reason = f"manual command {u:+.2f} V outside +-{self.limits.u_max:g} V"
            self._event("refused", f"refused: {reason}")
            return reason, None
        self.u_manual, self.last.manual_wall = u, wall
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
    def _samples_stopped(self, ctrl_time: int, now_ns: int) -> bool:
        """At a watchdog trip: the samples stopped, not the controller -- it answered the newest
        one, or none came for half the watchdog (tens of periods: a simulator SIGKILLed between
        the deliveries of its last sample, which reached the selector and not the controller)."""
        gone = now_ns - self.last.sample_time
        return self.last.sample_time <= ctrl_time or gone > self.limits.watchdog_s * NS_PER_S / 2

    def on_controller(self, stamp_ns: int, u: float, now_ns: int, wall: float) -> Optional[Actuation]:
        """The automatic controller's command for the sample of `stamp_ns`; forwarded at once in
        a forwarding mode if that sample is after the fence."""
        if not math.isfinite(u):
            return self.all_stop(f"non-finite controller command ({u})", StopCause.BAD_INPUT)
        if abs(u) > self.limits.u_max:
            return self.all_stop(f"controller command {u:+.2f} V outside +-{self.limits.u_max:g} V",
                                 StopCause.COMMAND_RANGE)
        last = self.last
        last.ctrl_u, last.ctrl_stamp, last.ctrl_sent = u, stamp_ns, False
        if not self._fresh(stamp_ns):
            self.fenced += 1
            return None  # it answers a sample from before the fence: it counts for nothing
        last.ctrl_time, last.ctrl_wall = now_ns, wall
        if self.forwarding:
            last.ctrl_sent = True
            return self._act(u, stamp_ns)
        return None

    def on_sample(self, s: MeasuredSample, now_ns: int, wall: float) -> Optional[Actuation]:
        """A measured sample: fault checks; answered here unless the controller answers it."""
        last = self.last
        if last.sample is not None and s.stamp_ns < last.sample.stamp_ns and self.fence is not None:
            # the rig's clock restarted (a lockstep reset): commands for its samples are new
            self.fence = s.stamp_ns - 1
        last.sample, last.sample_time, last.sample_wall = s, now_ns, wall
        was_returning = self.returning
        if not self.stopped:
            over = self._pressure_over(s)
            if over:
                return self.all_stop(over, StopCause.OVERPRESSURE)
            ahead = self._end_switch_ahead(s)
            if ahead:
                return self.all_stop(ahead, StopCause.END_SWITCH)
        if self.returning and s.x <= self.start_position + self.start_tolerance:
            self.returning, self.mode = False, ALL_STOP_MODE
            self._event("mode", f"back at the start ({s.x * 1e3:.2f} mm): mode 2")
        if self.forwarding and not was_returning:
            if last.ctrl_stamp == s.stamp_ns and not last.ctrl_sent and self._fresh(s.stamp_ns):
                # its answer came before the sample did (across a mode change): send it now
                last.ctrl_sent = True
                return self._act(last.ctrl_u, s.stamp_ns)
            return None  # the controller answers this sample
        return self._act(self._u_now(), s.stamp_ns)  # incl. the switch to mode 2 ending a return

    def on_bad_input(self, what: str) -> Actuation:
        """A malformed or non-finite message on an input: all-stop."""
        return self.all_stop(what, StopCause.BAD_INPUT)

    def tick(self, now_ns: int, wall: float) -> Optional[Actuation]:
        """Watchdogs and the manual dead-man, called often (a few times per period)."""
        stale_manual = self._manual_dead_man(wall)
        if self.stopped:
            return None
        last = self.last
        if any(t is not None and now_ns < t for t in (last.sample_time, last.ctrl_time,
                                                       last.idle_time)):
            # the clock went back (a lockstep simulator reset): measure from now on
            last.sample_time = now_ns if last.sample_time is not None else None
            last.ctrl_time = now_ns if last.ctrl_time is not None else None
            last.idle_time = now_ns if last.idle_time is not None else None
        lim = self.limits
        if self.idle:
            # nothing can move: the samples are judged when a mode is requested, and from the
            # moment the selector leaves idle (manual override or a mode) on
            last.idle_time, last.idle_wall = now_ns, wall
            return stale_manual
        t_ref = max(t for t in (last.sample_time, last.idle_time, -1) if t is not None)
        w_ref = max(w for w in (last.sample_wall, last.idle_wall, -math.inf) if w is not None)
        if t_ref < 0:   # never idle, never a sample: from now on
            last.idle_time, last.idle_wall = t_ref, w_ref = now_ns, wall
        if (now_ns - t_ref > lim.sample_timeout_s * NS_PER_S
                or wall - w_ref > max(lim.wall_watchdog_s, lim.sample_timeout_s)):
            if last.sample_time is None:
                return self.all_stop(f"{NO_SAMPLE} {(now_ns - t_ref) * 1e-6:.0f} ms: none has been "
                                     f"received", StopCause.NO_SAMPLE)
            return self.all_stop(f"{NO_SAMPLE} {(now_ns - last.sample_time) * 1e-6:.0f} ms "
                                 f"({wall - last.sample_wall:.1f} s of wall time)",
                                 StopCause.NO_SAMPLE)
        if self.forwarding:
            # the controller must answer: judged from the later of its last command and the
            # moment automatic operation could start expecting one
            ref_t = self.last.ctrl_time
            ref_w = self.last.ctrl_wall
            if ref_t is None:
                self.last.ctrl_time, self.last.ctrl_wall = now_ns, wall  # start the watchdog
                return None
            if now_ns - ref_t > lim.watchdog_s * NS_PER_S:
                if self._samples_stopped(ref_t, now_ns):
                    # (same trip, same time; the cause an operator needs is the missing samples)
                    return self.all_stop(
                        f"{NO_SAMPLE} {(now_ns - self.last.sample_time) * 1e-6:.0f} ms, so no "
                        f"controller command either: {WATCHDOG}", StopCause.NO_SAMPLE)
                return self.all_stop(f"controller command stale (none for "
                                     f"{(now_ns - ref_t) * 1e-6:.0f} ms): {WATCHDOG}",
                                     StopCause.WATCHDOG)
            if wall - ref_w > lim.wall_watchdog_s:
                gone = wall - self.last.sample_wall
                if gone > lim.wall_watchdog_s / 2:
                    # nothing came for most of the wait either (an unanswered sample is sent
                    # again every few 100 ms; its last one may not have reached the controller):
                    # it is the samples that stopped
                    return self.all_stop(f"{NO_SAMPLE} {gone:.1f} s of wall time, so no "
                                         f"controller command either: wall-clock {WATCHDOG}",
                                         StopCause.NO_SAMPLE)
                # the stamps and the fenced answers tell a dead controller from uncounted answers
                ctrl = "none" if last.ctrl_stamp is None else f"{last.ctrl_stamp * 1e-6:.0f} ms"
                return self.all_stop(
                    f"controller command stale (none for {wall - ref_w:.1f} s of wall time; "
                    f"last answer for the sample of {ctrl}, newest sample "
                    f"{last.sample.stamp_ns * 1e-6:.0f} ms, {self.fenced} answers fenced): "
                    f"wall-clock {WATCHDOG}", StopCause.WATCHDOG)
        return stale_manual

    def _manual_dead_man(self, wall: float) -> Optional[Actuation]:
        """A manual command not repeated within `manual_timeout_s`: 0 V (also while stopped, so
        that a dead panel does not block the reset), and mode 2 if it was driving the piston."""
        last = self.last
        if self.u_manual == 0.0 or last.manual_wall is None:
            return None
        age = wall - last.manual_wall
        if age <= self.limits.manual_timeout_s:
            return None
        driving = self.manual and not self.stopped and self.direction() != 0
        self.u_manual = 0.0
        text = (f"manual command not repeated for {age:.2f} s (dead-man {self.limits.manual_timeout_s:g} s): "
                f"0 V")
        if driving:
            self.mode = ALL_STOP_MODE
            self._set_fence()
            text += ", mode 2"
        self._event("manual_stale", text)
        if self.manual and not self.stopped:
            stamp = last.sample.stamp_ns if last.sample else 0
            return self._act(0.0, stamp)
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
