"""Small pieces of the control loop that need no ROS: pairing samples with references, and
running tracking statistics. No rclpy import."""
from __future__ import annotations

import math
from collections import OrderedDict
from typing import Optional

from hyd_msgs_util.units import S_PER_NS

from hyd_backstepping.reference.trajectories import RefPoint


class ReferenceBuffer:
    """The latest reference points by stamp, and which of them belong to the reference node's
    present clock.

    The reference node sends points in stamp order on the rig's period grid; a point at or before
    the previous one, or off its grid, means the node restarted its clock (it saw the rig reset)
    and begins a new *stream* -- the points of older streams are worthless from then on and are
    dropped. Stamps alone cannot tell the streams apart: an old run that was still short (a reset
    early in a graph's life, or after the rig process restarted) left its points at the very
    stamps the new run starts with; and the points the reference node sent for the old clock
    just before it saw the restart may still arrive after this node saw it (they are sent 0.2 s
    ahead: seen in real time, the old run's hold taken -- extrapolated -- for the new run's
    samples, 10 V and 0.6 mm). So after a clock restart without a new stream (`restart_clock`),
    points that continue the old stream are ignored until the new stream begins. (The new
    stream's first points cannot come before the new clock's first sample: the reference node
    makes them from that sample's batch, which the rig sends after the sample itself.) The wait
    is bounded (`give_up_waiting`): a reference node that saw no restart -- whatever the cause --
    must not leave the loop without references for good."""

    def __init__(self, period_ns: int, keep: int = 1024):
        # keep: the reference node sends its chunks 0.2 s (200 points) ahead; a second of points
        # holds those and the recent past the extrapolation may fall back on
        self.period_ns = period_ns
        self.keep = keep
        self._points: "OrderedDict[int, RefPoint]" = OrderedDict()
        self._arrived: dict[int, int] = {}   # stamp -> arrival number (see `seq`)
        self._last_added: Optional[int] = None
        self.seq = 0
        """Arrival number of the newest point (counts every add)."""
        self.stream_start = 0
        """Arrival number of the first point of the present stream."""
        self.awaiting_stream = False
        """After a clock restart: points continuing the old stream are ignored (see class doc)."""
        self.ignored = 0
        """Points ignored so far as the old clock's."""
        self._restart_stamp: Optional[int] = None

    def add(self, stamp_ns: int, point: RefPoint) -> None:
        last = self._last_added
        # the very first point begins a stream too: a reference node that starts after the
        # controller saw a clock restart sends no old stream to wait out (seen: a PID run whose
        # reference node came up after the reset waited 0.3 s of wall time per sample)
        new_stream = last is None or stamp_ns <= last or (stamp_ns - last) % self.period_ns
        self._last_added = stamp_ns
        if new_stream:
            self._points.clear()
            self._arrived.clear()
            self.awaiting_stream = False
        elif self.awaiting_stream:
            self.ignored += 1
            return
        self.seq += 1
        if new_stream:
            self.stream_start = self.seq
        self._points[stamp_ns] = point
        self._arrived[stamp_ns] = self.seq
        self._points.move_to_end(stamp_ns)
        while len(self._points) > self.keep:
            old, _ = self._points.popitem(last=False)
            self._arrived.pop(old, None)

    def restart_clock(self, stamp_ns: int, horizon_ns: int, seq_at_last_sample: int) -> None:
        """The rig's clock restarted at `stamp_ns`; `seq_at_last_sample` is `seq` as it was when
        the old clock's last sample came. Kept: the points of a stream that began since then (the
        reference node saw the new clock first), on the new grid and at most `horizon_ns` ahead.
        Any other point is the old clock's, taken or extrapolated it would kick the first
        commands of the restarted loop (seen: 10 V, 160 um), so without such a stream nothing
        is kept and the new clock's first sample waits for its own point."""
        fresh = self.stream_start > seq_at_last_sample
        first = self.stream_start if fresh else self.seq + 1
        self.awaiting_stream = not fresh
        self._restart_stamp = stamp_ns
        for s in list(self._points):
            if ((s - stamp_ns) % self.period_ns or not stamp_ns <= s <= stamp_ns + horizon_ns
                    or self._arrived.get(s, -1) < first):
                del self._points[s]
                self._arrived.pop(s, None)

    def give_up_waiting(self, stamp_ns: int, limit_ns: int, waited_wall_ns: int = 0) -> bool:
        """True (once) if a new stream was awaited for more than `limit_ns` -- of the restarted
        clock up to the sample stamped `stamp_ns`, or of wall time (`waited_wall_ns` since the
        restart: in lockstep the clock crawls while samples wait for their points): points
        continuing the present stream count again from now on."""
        if not self.awaiting_stream or self._restart_stamp is None:
            return False
        if stamp_ns - self._restart_stamp <= limit_ns and waited_wall_ns <= limit_ns:
            return False
        self.awaiting_stream = False
        return True

    def newest(self) -> Optional[int]:
        """Stamp of the newest point, or None."""
        return next(reversed(self._points), None)

    def exact(self, stamp_ns: int) -> Optional[RefPoint]:
        return self._points.get(stamp_ns)

    def extrapolated(self, stamp_ns: int, max_age_ns: int) -> Optional[RefPoint]:
        """The point nearest to `stamp_ns` (before or after it) carried to it by its derivatives
        (Taylor to third order), if it is at most `max_age_ns` away; else None."""
        best = min(self._points, key=lambda s: abs(s - stamp_ns), default=None)
        if best is None or abs(stamp_ns - best) > max_age_ns:
            return None
        x, v, a, j = self._points[best]
        dt = (stamp_ns - best) * S_PER_NS
        return (x + v * dt + a * dt * dt / 2 + j * dt ** 3 / 6, v + a * dt + j * dt * dt / 2,
                a + j * dt, j)


class TrackingStats:
    """Running max |e| and RMS of e (m) since the last reset, and max |u| (V)."""

    def __init__(self):
        self.reset()

    def reset(self) -> None:
        self.n = 0
        self._sum_sq = 0.0
        self.max_abs = 0.0
        self.max_u = 0.0

    def add(self, error: float, u: float) -> None:
        if not math.isfinite(error):
            return
        self.n += 1
        self._sum_sq += error * error
        self.max_abs = max(self.max_abs, abs(error))
        self.max_u = max(self.max_u, abs(u))

    @property
    def rms(self) -> float:
        return math.sqrt(self._sum_sq / self.n) if self.n else 0.0
