"""What the reference node publishes, independent of ROS: trajectory selection, start/stop, timing.

Time comes from the measured samples' stamps, so the reference follows the rig's clock in real
time and the simulated clock in lockstep alike. For each sample (stamp t) the generator gives the
points to publish: the one for t + lead T -- `lead` periods ahead, so that it is at the controller
well before the sample it belongs to even when this node falls behind for a while -- and any
stamp from t on that was never sent (after the first sample: t .. t + lead T). A start or stop
takes effect at the first stamp not yet sent, i.e. `lead` periods after the request. Idle,
stopped or done, the reference holds a position at rest. A start is refused (with the reason) unless the piston rests
within `start_tolerance` of the trajectory's start. The rig restarted (a simulator reset) when a
stamp begins a new clock (sample_clock.clock_restarted: the rule the controller follows too --
earlier than the last one, off its grid, or the same stamp with other readings), or the
position moved by more than `max_jump` plus what the rig can travel at full speed since the last
sample: the generator then goes idle, holds where the piston is, and sends from the new stamp on.
No rclpy import.
"""
from __future__ import annotations

from typing import Optional, Sequence

from hyd_msgs_util.sample_clock import clock_restarted
from hyd_msgs_util.service_reply import Reply
# the status topic's states and form are text_topics' (Status is its ReferenceStatus)
from hyd_msgs_util.text_topics import DONE, IDLE, RUNNING, STOPPED  # noqa: F401
from hyd_msgs_util.text_topics import ReferenceStatus as Status
from hyd_msgs_util.units import S_PER_NS

from hyd_backstepping.reference.trajectories import Limits, RefPoint, Trajectory

ALREADY_RUNNING = "is already running"
NOT_RUNNING = "no trajectory is running"


class ReferenceGenerator:
    def __init__(self, trajectories: dict[str, Trajectory], limits: Limits, period_ns: int,
                 start_tolerance: float = 0.5e-3, lead: int = 20, max_jump: float = 1e-3):
        self.trajectories = trajectories
        self.limits = limits
        self.period_ns = int(period_ns)
        self.start_tolerance = start_tolerance
        self.lead = max(int(lead), 1)
        self.max_jump = max_jump
        self.restarts = 0
        self.selected: Optional[Trajectory] = None
        self.state = IDLE
        self.start_ns = 0
        self.hold: Optional[float] = None
        self.last_x: Optional[float] = None
        self._start_pending = False
        self._last_stamp: Optional[int] = None
        self._last_readings: Optional[Sequence[float]] = None
        self._last_sent: Optional[int] = None

    # ------------------------------------------------------------------ requests
    def check(self, name: str) -> str:
        """'' if trajectory `name` exists and the rig can follow it, else why not."""
        traj = self.trajectories.get(name)
        if traj is None:
            return f"no trajectory {name!r} (known: {', '.join(sorted(self.trajectories))})"
        return traj.check(self.limits, self.period_ns * S_PER_NS)

    def select(self, name: str) -> str:
        """Select trajectory `name` for the next start; '' or the reason it is refused."""
        problem = self.check(name)
        if problem:
            return problem
        if self.state == RUNNING:
            return "a trajectory is running: stop it first"
        self.selected = self.trajectories[name]
        return ""

    def request_start(self) -> Reply:
        """Start the selected trajectory at the next sample. Idempotent: while it runs (or its
        start is pending) a start is done already, not refused."""
        traj = self.selected
        if traj is None:
            return Reply.refused("no trajectory selected")
        if self.state == RUNNING or self._start_pending:
            return Reply.already(f"{traj.name} {ALREADY_RUNNING}")
        if self.last_x is None:
            return Reply.refused("no sample seen yet: is the rig publishing?")
        off = self.last_x - traj.start
        if abs(off) > self.start_tolerance:
            return Reply.refused(
                f"the piston is at {self.last_x * 1e3:.3f} mm, {traj.name} starts at "
                f"{traj.start * 1e3:.3f} mm ({off * 1e3:+.3f} mm, tolerance "
                f"{self.start_tolerance * 1e3:g} mm): move it there first")
        self._start_pending = True
        return Reply.ok(f"{traj.name} starts at the next sample")

    def request_stop(self) -> Reply:
        """Stop and hold the present reference position. Idempotent: with nothing running the
        stop is done already."""
        if self.state != RUNNING and not self._start_pending:
            return Reply.already(NOT_RUNNING)
        self._start_pending = False
        if self.state == RUNNING and self._last_sent is not None:
            # points up to _last_sent are out already: hold where the last of them is
            self.hold = self.point(self._last_sent)[0]
        self.state = STOPPED
        return Reply.ok("stopped; holding the present reference position")

    # ------------------------------------------------------------------ timing
    def status(self) -> Status:
        return Status(self.selected.name if self.selected else "", self.state, self.start_ns)

    def point(self, stamp_ns: int) -> RefPoint:
        """The reference that applies at `stamp_ns`."""
        if self.state == RUNNING and self.selected is not None:
            return self.selected.at((stamp_ns - self.start_ns) * S_PER_NS)
        return (self.hold if self.hold is not None else 0.0, 0.0, 0.0, 0.0)

    def on_sample(self, stamp_ns: int, x: float,
                  readings: Optional[Sequence[float]] = None) -> list[tuple[int, RefPoint]]:
        """Points (stamp, reference) to publish after the sample stamped `stamp_ns` at position x
        (`readings`: all its channel values, to tell a re-sent sample from a restarted rig's)."""
        if self._last_stamp is not None and (
                clock_restarted(self._last_stamp, self._last_readings, stamp_ns, readings,
                                self.period_ns)
                or (self.last_x is not None and abs(x - self.last_x) > self.max_jump
                    + self.limits.max_speed * (stamp_ns - self._last_stamp) * S_PER_NS)):
            # the rig restarted: forget the run, hold where the piston is, send from here on
            self.state, self._start_pending, self._last_sent, self.hold = IDLE, False, None, x
            self.restarts += 1
        if self.hold is None:
            self.hold = x
        self.last_x = x
        self._last_stamp = stamp_ns
        self._last_readings = readings
        first = stamp_ns if self._last_sent is None else max(self._last_sent + self.period_ns,
                                                            stamp_ns)
        if self._start_pending and self.selected is not None:
            self._start_pending = False
            self.state, self.start_ns = RUNNING, first
        out = []
        for stamp in range(first, stamp_ns + self.lead * self.period_ns + 1, self.period_ns):
            out.append((stamp, self.point(stamp)))
        if out:
            self._last_sent = out[-1][0]
        if self.state == RUNNING and self.selected is not None and \
                (stamp_ns - self.start_ns) * S_PER_NS >= self.selected.duration:
            self.state, self.hold = DONE, self.selected.end
        return out
