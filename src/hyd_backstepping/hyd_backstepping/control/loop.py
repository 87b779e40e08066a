"""The pump-command loop: what a node that answers every measured sample with a pump voltage
decides, without ROS. No rclpy import.

Every node that drives the pump -- the backstepping controller, the PID baseline, the relay
identification -- answers each sample with one command stamped like it (lockstep advances on it,
the selector's watchdog counts on it). `PumpCommandLoop` decides that answer from the sample, the
reference held for its stamp (if the law follows one) and the node's clocks, and keeps the
counts the node's diagnostics report:

- a sample older than `stale_after_ns` by the node clock, or none for that long (`on_timer`):
  0 V and a fault -- the silence answer is stamped with the last sample, so that it can never
  count as the answer to a new one;
- a sample without its reference: it waits (`on_reference` resolves it), at most
  `reference_timeout_ns` of the node clock or REFERENCE_WAIT_WALL_NS of wall time, then the
  nearest point carried forward by its derivatives if it is at most `reference_max_age_ns` away,
  else 0 V and a fault; a sample for which later points are already there does not wait;
- a re-sent sample (same stamp, same readings; lockstep re-sends an unanswered sample, its answer
  may have been lost) is answered again the same way, without running the law twice;
- a restart of the rig's clock (sample_clock.clock_restarted: a simulator reset) resets the law
  and the reference buffer (tracking.ReferenceBuffer.restart_clock);
- the law's own fault (non-finite input or output) gives 0 V and a fault.

Whenever the loop answers 0 V in the law's stead it sets the law's `u` to 0: the law's observers
must know what the pump was given. Times are integer nanoseconds: `now_ns` on the node clock (the
ROS clock, simulated under use_sim_time, so nothing goes stale while a lockstep graph waits),
`wall_ns` on a steady clock.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Optional, Protocol, Sequence

from hyd_msgs_util.sample import MeasuredSample
from hyd_msgs_util.sample_clock import clock_restarted
from hyd_msgs_util.units import NS_PER_S

from hyd_backstepping.control.backstepping import ControlOutput
from hyd_backstepping.control.tracking import ReferenceBuffer, TrackingStats
from hyd_backstepping.reference.generator import DONE, RUNNING, Status
from hyd_backstepping.reference.trajectories import RefPoint

REFERENCE_WAIT_WALL_NS = 300_000_000
"""A sample waits at most this long (wall time) for its reference, also in lockstep; shorter than
the selector's wall watchdog, so a missing reference ends in this loop's 0 V, not in an all-stop."""
RESTART_HORIZON_NS = NS_PER_S
"""After a clock restart, references up to this far ahead of the new clock are kept."""
AWAIT_STREAM_NS = 500_000_000
"""After a clock restart, the reference node's new stream is awaited this long (of the new
clock, or of wall time) at most; then its points count again whatever stream they continue
(ReferenceBuffer)."""


class PumpLaw(Protocol):
    """What the loop needs of a control law: BacksteppingController, PidController and the relay
    sweep (loop_sweep.SweepLaw) have it. A law that follows no reference gets `ref` None."""

    u: float
    """The command the pump holds [V]; the loop writes 0 when it answers 0 V in the law's stead."""

    def update(self, sample: MeasuredSample, ref: Optional[RefPoint]) -> ControlOutput:
        """The command for `sample` (`fault` non-empty: the loop answers 0 V instead)."""

    def reset(self) -> None:
        """Start again (observers, filters, integrators): the rig's clock restarted."""


@dataclass(frozen=True)
class LoopSettings:
    """The safe-state limits [ns] (the node's live parameters `stale_after_s` & co.)."""

    stale_after_ns: int
    reference_timeout_ns: int = 0
    reference_max_age_ns: int = 0
    answer_silence: bool = True
    """Answer 0 V when samples stop for `stale_after_ns` (the tracking controllers do)."""
    simulated_clock: bool = False
    """The node clock is the simulator's /clock (use_sim_time): after a lockstep reset it is the
    old clock until the new /clock arrives, and that may come after the first sample."""


class Answer(NamedTuple):
    """One pump command to publish: `u` [V] stamped `stamp_ns`; `fault` is why it is 0 V in the
    law's stead ('' for the law's own command); `resend` marks the repetition of an answer already
    given (published again, not a new command of the series)."""

    stamp_ns: int
    u: float
    fault: str = ""
    resend: bool = False


class LoopEvents:
    """What the loop tells its node besides the answers (the node logs them); these do nothing."""

    def fault(self, reason: str) -> None:
        """A fault of another kind than the last one (the text before any bracket differs)."""

    def clock_restarted(self) -> None:
        """The rig's clock restarted: the law and the references start again."""

    def resent_unanswered(self, stamp_ns: int, pending: bool) -> None:
        """A re-sent sample whose first arrival has no answer yet (`pending`: it waits)."""

    def stream_not_begun(self, ignored: int) -> None:
        """The reference node began no new stream AWAIT_STREAM_NS after a clock restart."""


class PumpCommandLoop:
    """The answer to every sample (module docstring); `refs` None for a law without reference."""

    def __init__(self, law: PumpLaw, period_ns: int, settings: LoopSettings,
                 follows_reference: bool = True, events: Optional[LoopEvents] = None):
        self.law = law
        self.period_ns = int(period_ns)
        self.settings = settings
        self.events = events or LoopEvents()
        self.refs = ReferenceBuffer(self.period_ns) if follows_reference else None
        self.stats = TrackingStats()
        self.fault = "no sample yet"
        self.faults = 0
        self.run_faults = 0        # faults since the last trajectory start
        self.samples = 0           # well-formed samples received, re-sent ones included
        self.commands = 0          # answers given (re-sends not counted)
        self.extrapolated = 0
        self.saturated = 0
        self.bad_inputs = 0
        self.trajectory = ""       # the reference's trajectory while running or done
        self.run: tuple[str, int] = ("", -1)   # (trajectory, start stamp) of the present run
        self._pending: Optional[tuple[MeasuredSample, int]] = None  # (sample, wall_ns it came)
        self._restarted_wall_ns = 0
        self._refs_seq = 0          # refs.seq when the last sample came (ReferenceBuffer.restart_clock)
        self._last_sample: Optional[MeasuredSample] = None
        self._last_arrival: Optional[int] = None   # node clock when the last sample came [ns]
        self._last_sent: Optional[tuple[int, float]] = None  # (stamp, u) of the last answer

    @property
    def pending(self) -> bool:
        """A sample waits for its reference."""
        return self._pending is not None

    # ------------------------------------------------------------------ inputs
    def on_sample(self, s: MeasuredSample, now_ns: int, wall_ns: int) -> list[Answer]:
        """The answers due on the arrival of `s` (a waiting sample's first, then this one's)."""
        self.samples += 1
        self._last_arrival = now_ns
        last = self._last_sample
        restarted = False
        if last is not None:
            if s.stamp_ns == last.stamp_ns and s == last:
                return self._answer_again(s)
            restarted = clock_restarted(last.stamp_ns, last.values(), s.stamp_ns, s.values(),
                                        self.period_ns)
            if restarted:
                self._restart_clock(s.stamp_ns, wall_ns)
        self._last_sample = s
        refs = self.refs
        if refs is not None:
            self._refs_seq = refs.seq
            if refs.give_up_waiting(s.stamp_ns, AWAIT_STREAM_NS, wall_ns - self._restarted_wall_ns):
                self.events.stream_not_begun(refs.ignored)
        age = now_ns - s.stamp_ns
        # (on a simulated clock, not the sample that restarts it: the node clock is the old one
        # until the new /clock arrives, which may come after the sample -- a 5.6 s "stale" first
        # sample after a reset, 0 V for it or not as the race went, was seen. In real time a
        # sample stamped back in time is judged like any other: old is old.)
        if age > self.settings.stale_after_ns and not (restarted and self.settings.simulated_clock):
            return [self._safe(s.stamp_ns, f"stale sample ({age * 1e-6:.1f} ms old)")]
        if refs is None:
            return [self._control(s, None)]
        out = self._resolve_pending() if self._pending is not None else []  # never drop a sample
        point = refs.exact(s.stamp_ns)
        newest = refs.newest()
        if point is None and newest is not None and newest > s.stamp_ns:
            # points for later stamps are here, the one for this stamp is not: it will not come
            out.append(self._nearest(s))
        elif point is None:
            self._pending = (s, wall_ns)  # the reference node is behind: wait a little
        else:
            out.append(self._control(s, point))
        return out

    def on_reference(self, points: Sequence[tuple[int, RefPoint]]) -> list[Answer]:
        """Add reference points (stamp [ns], point); the waiting sample's answer if its came."""
        for stamp, point in points:
            self.refs.add(stamp, point)
        if self._pending is not None:
            point = self.refs.exact(self._pending[0].stamp_ns)
            if point is not None:
                s, _ = self._pending
                self._pending = None
                return [self._control(s, point)]
        return []

    def on_timer(self, now_ns: int, wall_ns: int) -> list[Answer]:
        """The watchdog (called often, 100 Hz): ends a wait for a reference that does not come,
        and answers 0 V when samples stopped. Ages on the node clock (in lockstep no rig time
        passes while the graph waits): only a reference that stays away for
        REFERENCE_WAIT_WALL_NS of wall time (its node is gone) ends the wait there."""
        out: list[Answer] = []
        if self._pending is not None:
            s, wall = self._pending
            if (now_ns - s.stamp_ns > self.settings.reference_timeout_ns
                    or wall_ns - wall > REFERENCE_WAIT_WALL_NS):
                out = self._resolve_pending()
        if (self.settings.answer_silence and self._last_arrival is not None
                and not self.fault.startswith("no sample")
                and now_ns - self._last_arrival > self.settings.stale_after_ns):
            gap = (now_ns - self._last_arrival) * 1e-6
            out.append(self._safe(self._last_sample.stamp_ns, f"no sample for {gap:.0f} ms"))
        return out

    def on_status(self, st: Status) -> None:
        """The reference node's status: a new run restarts the tracking statistics."""
        if st.state == RUNNING and (st.trajectory, st.start_ns) != self.run:
            self.run = (st.trajectory, st.start_ns)
            self.stats.reset()  # the statistics cover one trajectory run (and the hold after it)
            self.run_faults = 0
        self.trajectory = st.trajectory if st.state in (RUNNING, DONE) else ""

    def bad_input(self) -> None:
        """A malformed sample or reference chunk came (and was ignored)."""
        self.bad_inputs += 1

    # ------------------------------------------------------------------ decisions
    def _answer_again(self, s: MeasuredSample) -> list[Answer]:
        if self._last_sent is not None and self._last_sent[0] == s.stamp_ns:
            return [Answer(s.stamp_ns, self._last_sent[1], "", True)]
        self.events.resent_unanswered(s.stamp_ns, self._pending is not None)
        return []

    def _restart_clock(self, stamp_ns: int, wall_ns: int) -> None:
        # the references held for the old clock are worthless, the law starts again
        self.events.clock_restarted()
        self.law.reset()
        if self.refs is not None:
            # the points held are the old clock's, unless the reference node saw the new clock
            # first and began a new stream of points since the last sample
            self.refs.restart_clock(stamp_ns, RESTART_HORIZON_NS, self._refs_seq)
        self._restarted_wall_ns = wall_ns
        self._pending = None

    def _nearest(self, s: MeasuredSample) -> Answer:
        """The answer with the nearest reference carried to the sample's stamp, else 0 V."""
        refs = self.refs
        point = refs.extrapolated(s.stamp_ns, self.settings.reference_max_age_ns)
        if point is not None:
            self.extrapolated += 1
            return self._control(s, point)
        newest = refs.newest()
        why = ("awaiting the reference node's points for the restarted clock"
               if refs.awaiting_stream else
               "no points" if newest is None else
               f"newest point {(newest - s.stamp_ns) * 1e-6:+.0f} ms from it")
        return self._safe(s.stamp_ns, f"no reference for the sample ({why})")

    def _resolve_pending(self) -> list[Answer]:
        s, _ = self._pending
        self._pending = None
        return [self._nearest(s)]

    def _control(self, s: MeasuredSample, point: Optional[RefPoint]) -> Answer:
        out = self.law.update(s, point)
        if out.fault:
            return self._safe(s.stamp_ns, out.fault)
        self.fault = ""
        self.saturated += out.saturated
        if point is not None:
            self.stats.add(s.x - point[0], out.u)
        return self._sent(s.stamp_ns, out.u, "")

    def _safe(self, stamp_ns: int, reason: str) -> Answer:
        # told when the kind of fault changes (what precedes the details in brackets): a log
        # call costs the loop tens of microseconds even when throttled
        if reason.split(" (")[0] != self.fault.split(" (")[0]:
            self.events.fault(reason)
        self.fault = reason
        self.faults += 1
        self.run_faults += 1
        self.law.u = 0.0
        return self._sent(stamp_ns, 0.0, reason)

    def _sent(self, stamp_ns: int, u: float, fault: str) -> Answer:
        self.commands += 1
        self._last_sent = (stamp_ns, u)
        return Answer(stamp_ns, u, fault)
