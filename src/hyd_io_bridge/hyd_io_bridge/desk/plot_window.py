"""The control desk's live plot data: fixed-size ring buffers of the loop's streams and the
decimated window a browser draws. No rclpy import.

Three streams arrive in 50 Hz batches, each on its own stamps (the sample clock, ns): the samples
(x, p_A, p_B, p_L, alpha), the reference (x_d) and the pump command actually sent (u). Each is kept
for at most WINDOW_MAX_S at the loop rate in preallocated arrays -- an hour of running allocates
nothing more. The error e = x - x_d is formed where both have the same stamp (the reference is
sent ahead of the samples it is for). A frame is each trace reduced to at most `buckets` min/max
pairs over the selected window, which keeps every peak a 1 kHz signal has while a browser draws a
few hundred points per trace at 20+ frames/s.

The buckets lie on a grid of the sample clock (bucket k holds stamps k*dt .. (k+1)*dt), so a
bucket older than FINAL_AFTER_NS is the same in every frame: it is reduced once and kept, and a
frame reduces only the last half second. Reducing the whole window every frame cost 7-9 ms of
the desk's web thread for 10 s and 35 ms for 60 s (60 % of a core at 20 frames/s, on the two
cores the 1 kHz loop shares).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Optional, Sequence

import numpy as np

from .buckets import bucket_min_max, bucket_times

WINDOW_MIN_S = 5.0
WINDOW_MAX_S = 60.0
NS_PER_S = 1_000_000_000

SAMPLE_TRACES = ("x", "p_a", "p_b", "p_l", "alpha")
"""The sample stream's plotted traces, SI units: m, Pa, Pa, Pa, m (p_b NaN where not measured)."""
SAMPLE_FIELDS = SAMPLE_TRACES + ("end_left", "end_right")
"""Everything kept of a sample: the traces and the end switches (1 = active)."""


class Stream:
    """One stream's rows (stamp [ns], values) in a ring of `capacity` rows."""

    def __init__(self, names: Sequence[str], capacity: int):
        self.names = tuple(names)
        self.capacity = int(capacity)
        self.t = np.zeros(self.capacity, dtype=np.int64)
        self.v = np.full((self.capacity, len(self.names)), np.nan)
        self.count = 0          # rows ever added (the ring holds the last `capacity`)

    def clear(self) -> None:
        self.count = 0

    def add(self, stamps: Sequence[int], values: np.ndarray) -> None:
        """Append rows; stamps must not go back (a clock restart clears the stream first)."""
        n = len(stamps)
        if n == 0:
            return
        values = np.asarray(values, dtype=float).reshape(n, len(self.names))
        if n > self.capacity:
            stamps, values, n = stamps[-self.capacity:], values[-self.capacity:], self.capacity
        i = self.count % self.capacity
        first = min(n, self.capacity - i)
        self.t[i:i + first] = stamps[:first]
        self.v[i:i + first] = values[:first]
        if first < n:
            self.t[:n - first] = stamps[first:]
            self.v[:n - first] = values[first:]
        self.count += n

    @property
    def newest(self) -> Optional[int]:
        return int(self.t[(self.count - 1) % self.capacity]) if self.count else None

    def newest_row(self) -> Optional[np.ndarray]:
        """The values of the newest row (a view), None if there is none."""
        return self.v[(self.count - 1) % self.capacity] if self.count else None

    def since(self, t0_ns: int) -> tuple[np.ndarray, np.ndarray]:
        """(stamps, values) in time order of the rows at or after t0_ns -- copies of those rows
        only (a frame asks for its window 25 times a second, not for the whole ring)."""
        n = min(self.count, self.capacity)
        if n == 0:
            return self.t[:0], self.v[:0]
        end = self.count % self.capacity            # one past the newest row
        if n < self.capacity or end == 0:
            k = int(np.searchsorted(self.t[:n], t0_ns, side="left"))   # not wrapped yet
            return self.t[k:n].copy(), self.v[k:n].copy()
        # full ring, wrapped: rows end..capacity-1 are older than rows 0..end-1
        if t0_ns <= self.t[self.capacity - 1]:
            k = end + int(np.searchsorted(self.t[end:], t0_ns, side="left"))
            return (np.concatenate([self.t[k:], self.t[:end]]),
                    np.concatenate([self.v[k:], self.v[:end]]))
        k = int(np.searchsorted(self.t[:end], t0_ns, side="left"))
        return self.t[k:end].copy(), self.v[k:end].copy()


JSON_DECIMALS = {"x": 7, "x_d": 7, "e": 8, "alpha": 7, "u": 4, "p_a": 0, "p_b": 0, "p_l": 0}
"""Decimals of its SI unit each trace keeps on its way to the page: 0.1 um of a position (the
encoder's step is 1 um), 10 nm of the error, 0.1 mV of u, 1 Pa of a pressure (the ADC's step
is ~1 kPa). Finer is noise the page cannot show, and it costs 20 times a second: the desk
encodes every frame, the page parses it (a pressure at 1e-9 Pa took 17 characters, at 1 Pa 9)."""


FRAME_TRACES = SAMPLE_TRACES + ("x_d", "e", "u")
"""A frame's traces, in the order of the reduced columns."""
FINAL_AFTER_NS = 500_000_000
"""A bucket that ended this long before the newest sample is final (reduced once, kept): the
reference comes ahead of the samples and the commands within a batch of them [ns]."""
CACHED_WINDOWS = 3
"""Bucket widths whose final buckets are kept (pages showing different windows)."""


@dataclass
class RunError:
    """max |e| of the present trajectory run [m], from the samples that met their reference."""

    trajectory: str = ""
    max_abs: float = 0.0
    samples: int = 0

    def reset(self, trajectory: str) -> None:
        self.trajectory, self.max_abs, self.samples = trajectory, 0.0, 0


class PlotWindow:
    """The three streams, the run's error and the frames of the module docstring."""

    def __init__(self, rate_hz: float = 1000.0, buckets: int = 400):
        cap = int(math.ceil(WINDOW_MAX_S * rate_hz)) + int(rate_hz)  # a second of margin
        self.samples = Stream(SAMPLE_FIELDS, cap)
        self.reference = Stream(("x_d",), cap)
        self.command = Stream(("u",), cap)
        self.buckets = int(buckets)
        self.window_s = 10.0
        self.run = RunError()
        self.tracking = False       # a trajectory runs: its samples count into `run`
        self.origin_ns: Optional[int] = None   # the plots' t = 0: the first stamp since a clear
        # bucket width [ns] -> {bucket index: its (2, len(FRAME_TRACES)) min/max, rounded}
        self._final: dict[int, dict[int, np.ndarray]] = {}

    def set_window(self, seconds: float) -> float:
        """The window shown [s], clamped to WINDOW_MIN_S..WINDOW_MAX_S; ValueError if not finite."""
        if not math.isfinite(seconds):
            raise ValueError(f"window must be a finite number of seconds, got {seconds}")
        self.window_s = min(WINDOW_MAX_S, max(WINDOW_MIN_S, float(seconds)))
        return self.window_s

    def clear(self) -> None:
        """The rig's clock restarted (a simulator reset): the old stamps mean nothing now."""
        for s in (self.samples, self.reference, self.command):
            s.clear()
        self.origin_ns = None
        self._final.clear()

    def _restarted(self, stream: Stream, first: int) -> bool:
        newest = stream.newest
        return newest is not None and first < newest

    def add_samples(self, stamps: Sequence[int], rows: Iterable[Sequence[float]]) -> None:
        stamps = list(stamps)
        if stamps and self._restarted(self.samples, stamps[0]):
            self.clear()
        values = np.array(list(rows), dtype=float).reshape(len(stamps), len(SAMPLE_FIELDS))
        if stamps and self.origin_ns is None:
            self.origin_ns = int(stamps[0])
        self.samples.add(stamps, values)
        if self.tracking:
            self._count_error(np.asarray(stamps, dtype=np.int64), values[:, 0])

    def add_reference(self, stamps: Sequence[int], x_d: Sequence[float]) -> None:
        stamps = list(stamps)
        if not stamps:
            return
        newest = self.reference.newest
        if newest is not None and stamps[0] <= newest:
            # a chunk that overlaps what is held: the reference node restarted its stream (a new
            # trajectory or a clock restart); keep the points before it
            t, v = self.reference.since(0)
            keep = t < stamps[0]
            self.reference.clear()
            self._final.clear()          # the error of buckets already final changes
            self.reference.add(list(t[keep]), v[keep])
        self.reference.add(stamps, np.asarray(x_d, dtype=float).reshape(-1, 1))

    def add_command(self, stamps: Sequence[int], u: Sequence[float]) -> None:
        stamps = list(stamps)
        if stamps and self._restarted(self.command, stamps[0]):
            self.command.clear()
            self._final.clear()
        self.command.add(stamps, np.asarray(u, dtype=float).reshape(-1, 1))

    def _count_error(self, stamps: np.ndarray, x: np.ndarray) -> None:
        t_ref, x_d = self.reference.since(int(stamps[0]) if len(stamps) else 0)
        if len(t_ref) == 0:
            return
        k = np.searchsorted(t_ref, stamps)
        k = np.clip(k, 0, len(t_ref) - 1)
        hit = t_ref[k] == stamps
        if hit.any():
            e = np.abs(x[hit] - x_d[k[hit], 0])
            self.run.max_abs = max(self.run.max_abs, float(e.max()))
            self.run.samples += int(hit.sum())

    def error(self, t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(stamps, x - x_d [m]) where a sample met a reference point of the same stamp."""
        if len(t) == 0:
            return t, x
        t_ref, x_d = self.reference.since(int(t[0]))
        if len(t_ref) == 0:
            return t[:0], x[:0]
        k = np.clip(np.searchsorted(t_ref, t), 0, len(t_ref) - 1)
        hit = t_ref[k] == t
        return t[hit], x[hit] - x_d[k[hit], 0]

    def _reduce(self, t0: int, dt: int, n: int) -> np.ndarray:
        """Buckets t0 + i*dt (i < n) of every trace: (n, 2, len(FRAME_TRACES)), each column
        rounded to its JSON_DECIMALS, NaN where a bucket is empty."""
        ts, vs = self.samples.since(t0)
        out = np.empty((2 * n, len(FRAME_TRACES)))
        k = len(SAMPLE_TRACES)
        out[:, :k] = bucket_min_max(ts, vs[:, :k], t0, dt, n)
        tr, xr = self.reference.since(t0)
        out[:, k] = bucket_min_max(tr, xr[:, 0], t0, dt, n)
        te, e = self.error(ts, vs[:, 0])
        out[:, k + 1] = bucket_min_max(te, e, t0, dt, n)
        tu, u = self.command.since(t0)
        out[:, k + 2] = bucket_min_max(tu, u[:, 0], t0, dt, n)
        for j, name in enumerate(FRAME_TRACES):
            out[:, j] = np.round(out[:, j], JSON_DECIMALS[name])
        return out.reshape(n, 2, len(FRAME_TRACES))

    def _final_buckets(self, dt: int) -> dict[int, np.ndarray]:
        if dt not in self._final and len(self._final) >= CACHED_WINDOWS:
            del self._final[next(iter(self._final))]       # the width kept longest
        return self._final.setdefault(dt, {})

    def frame(self) -> dict:
        """The window decimated onto `buckets` time buckets (bucket_min_max) of the grid in the
        module docstring, the last one holding the newest sample: one time axis `t` [s since
        origin_ns] shared by every trace (SI units, None where a bucket is empty), the newest
        sample's values, the window's end and the run's max |e|."""
        end = self.samples.newest
        if end is None:
            end = max((s.newest for s in (self.reference, self.command) if s.newest is not None),
                      default=0)
        dt = max(1, int(self.window_s * NS_PER_S) // self.buckets)
        k_last = end // dt
        k_first = k_last - self.buckets + 1
        final = self._final_buckets(dt)
        k_final = (end - FINAL_AFTER_NS) // dt       # buckets before this one are final
        k_new = k_first                              # the first bucket to reduce now
        while k_new < k_final and k_new in final:
            k_new += 1
        fresh = self._reduce(k_new * dt, dt, k_last - k_new + 1)
        for k in range(k_new, min(k_final, k_last + 1)):
            final[k] = fresh[k - k_new]
        for k in [k for k in final if k < k_first]:
            del final[k]
        rows = np.concatenate([np.array([final[k] for k in range(k_first, k_new)]).reshape(
            -1, 2, len(FRAME_TRACES)), fresh]).reshape(2 * self.buckets, len(FRAME_TRACES))
        traces = {name: [None if x != x else x for x in rows[:, j].tolist()]   # x != x: NaN
                  for j, name in enumerate(FRAME_TRACES)}
        origin = self.origin_ns if self.origin_ns is not None else 0
        newest, last = self.samples.newest_row(), None
        if newest is not None:
            last = dict(zip(SAMPLE_FIELDS, (float(v) if np.isfinite(v) else None for v in newest)))
        t_axis = np.round((bucket_times(k_first * dt, dt, self.buckets) - origin) * 1e-9,
                          5).tolist()
        return {"t_end": (end - origin) * 1e-9, "window_s": self.window_s, "t": t_axis,
                "traces": traces, "last": last,
                "run": {"trajectory": self.run.trajectory, "max_abs_e": self.run.max_abs,
                        "samples": self.run.samples}}


CSV_COLUMNS = ("stamp_ns", "t_s", "x_m", "x_d_m", "e_m", "u_V", "p_A_Pa", "p_B_Pa", "p_L_Pa", "alpha_m",
               "end_left", "end_right")


def window_csv(window: PlotWindow, seconds: float) -> str:
    """The last `seconds` of samples at full rate with x_d, e and u of the same stamps (empty
    where none came), as CSV with units in the column names; stamp_ns is the sample's own stamp,
    t_s the plots' time."""
    seconds = min(WINDOW_MAX_S, max(0.0, seconds)) if math.isfinite(seconds) else WINDOW_MAX_S
    end = window.samples.newest or 0
    t, v = window.samples.since(end - int(seconds * NS_PER_S))
    lines = [",".join(CSV_COLUMNS)]
    if len(t) == 0:
        return lines[0] + "\n"

    def at(stream: Stream) -> np.ndarray:
        ts, vs = stream.since(int(t[0]))
        out = np.full(len(t), np.nan)
        if len(ts):
            k = np.clip(np.searchsorted(ts, t), 0, len(ts) - 1)
            hit = ts[k] == t
            out[hit] = vs[k[hit], 0]
        return out

    x_d, u = at(window.reference), at(window.command)
    origin = window.origin_ns or 0
    cols = [(t - origin) * 1e-9, v[:, 0], x_d, v[:, 0] - x_d, u, v[:, 1], v[:, 2], v[:, 3], v[:, 4],
            v[:, 5], v[:, 6]]
    for stamp, row in zip(t, zip(*cols)):
        lines.append(f"{stamp}," + ",".join("" if not np.isfinite(c) else f"{c:.9g}" for c in row))
    return "\n".join(lines) + "\n"
