"""Small pieces of the control loop that need no ROS: pairing samples with references, and
running tracking statistics. No rclpy import."""
from __future__ import annotations

import math
from collections import OrderedDict
from typing import Optional

from .trajectories import RefPoint


class ReferenceBuffer:
    """The latest reference points by stamp (a few periods' worth)."""

    def __init__(self, keep: int = 256):
        self.keep = keep
        self._points: "OrderedDict[int, RefPoint]" = OrderedDict()
        self._arrived: dict[int, int] = {}   # stamp -> arrival number (see `seq`)
        self.seq = 0
        """Arrival number of the newest point (counts every add)."""

    def clear(self) -> None:
        self._points.clear()
        self._arrived.clear()

    def add(self, stamp_ns: int, point: RefPoint) -> None:
        self.seq += 1
        self._points[stamp_ns] = point
        self._arrived[stamp_ns] = self.seq
        self._points.move_to_end(stamp_ns)
        while len(self._points) > self.keep:
            old, _ = self._points.popitem(last=False)
            self._arrived.pop(old, None)

    def keep_clock(self, stamp_ns: int, period_ns: int, horizon_ns: int,
                   arrived_after: int = -1) -> None:
        """After the rig's clock restarted at `stamp_ns`: keep only points that can belong to the
        new clock -- on its grid, at most `horizon_ns` ahead, and arrived after `arrived_after`
        (a `seq`). On the stamps alone an old run that was still short -- a reset early in a
        graph's life, or after the rig process restarted -- passes for the new clock: its points
        sit at the very stamps the new run starts with (the controller passes the present `seq`:
        only points from now on)."""
        for s in list(self._points):
            if ((s - stamp_ns) % period_ns or not stamp_ns <= s <= stamp_ns + horizon_ns
                    or self._arrived.get(s, -1) <= arrived_after):
                del self._points[s]
                self._arrived.pop(s, None)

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
        dt = (stamp_ns - best) * 1e-9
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
