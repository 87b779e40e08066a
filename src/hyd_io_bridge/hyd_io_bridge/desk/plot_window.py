"""The control desk's live plot data: fixed-size ring buffers of the loop's streams and the
decimated window a browser draws. No rclpy import.

Three streams arrive in 50 Hz batches, each on its own stamps (the sample clock, ns): the samples
(x, p_A, p_B, p_L, alpha), the reference (x_d) and the pump command actually sent (u). Each is kept
for at most WINDOW_MAX_S at the loop rate in preallocated arrays -- an hour of running allocates
nothing more. The error e = x - x_d is formed where both have the same stamp (the reference is
sent ahead of the samples it is for). A frame is each trace reduced to at most `buckets` min/max
pairs over the selected window, which keeps every peak a 1 kHz signal has while a browser draws a
few hundred points per trace at 20+ frames/s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Optional, Sequence

import numpy as np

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


def bucket_min_max(t: np.ndarray, y: np.ndarray, t0: int, dt: float, buckets: int) -> np.ndarray:
    """Each of `buckets` time buckets of width `dt` [ns] from `t0`: its minimum and maximum in
    time order, as 2 * `buckets` values (NaN for a bucket without a finite value); `y` one trace
    (n,) or several on the same stamps (n, m) -> (2 * buckets, m). Every trace of a frame is
    reduced onto the same buckets, so all share one time axis (bucket_times) and no peak of a
    1 kHz signal is lost however few points the browser draws."""
    y = np.asarray(y, dtype=float)
    one = y.ndim == 1
    y = y.reshape(len(y), -1)
    out = np.full((2 * buckets, y.shape[1]), np.nan)
    if len(y):
        k = np.clip(((t - t0) // dt).astype(np.int64), 0, buckets - 1)
        starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
        lengths = np.diff(np.r_[starts, len(y)])
        # fmin/fmax: a NaN (a channel not measured) is passed over, an all-NaN bucket stays NaN
        lo, hi = np.fmin.reduceat(y, starts, axis=0), np.fmax.reduceat(y, starts, axis=0)
        n = len(y)
        idx = np.arange(n)[:, None]
        first_lo = np.minimum.reduceat(np.where(y == np.repeat(lo, lengths, axis=0), idx, n),
                                       starts, axis=0)
        first_hi = np.minimum.reduceat(np.where(y == np.repeat(hi, lengths, axis=0), idx, n),
                                       starts, axis=0)
        lo_first = first_lo <= first_hi
        bucket = k[starts]
        out[2 * bucket] = np.where(lo_first, lo, hi)
        out[2 * bucket + 1] = np.where(lo_first, hi, lo)
    return out[:, 0] if one else out


JSON_DECIMALS = {"x": 7, "x_d": 7, "e": 8, "alpha": 7, "u": 4, "p_a": 0, "p_b": 0, "p_l": 0}
"""Decimals of its SI unit each trace keeps on its way to the page: 0.1 um of a position (the
encoder's step is 1 um), 10 nm of the error, 0.1 mV of u, 1 Pa of a pressure (the ADC's step
is ~1 kPa). Finer is noise the page cannot show, and it costs 20 times a second: the desk
encodes every frame, the page parses it (a pressure at 1e-9 Pa took 17 characters, at 1 Pa 9)."""


def _plain(v: np.ndarray, decimals: int) -> list:
    """A trace for JSON: rounded to `decimals` of its unit, NaN as None (an empty bucket: a gap)."""
    return [None if x != x else x for x in np.round(v, decimals).tolist()]   # x != x: NaN


def bucket_times(t0: int, dt: float, buckets: int) -> np.ndarray:
    """The shared time axis of bucket_min_max [ns]: each bucket's start and middle."""
    starts = t0 + dt * np.arange(buckets)
    return np.column_stack([starts, starts + dt / 2]).ravel()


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
            self.reference.add(list(t[keep]), v[keep])
        self.reference.add(stamps, np.asarray(x_d, dtype=float).reshape(-1, 1))

    def add_command(self, stamps: Sequence[int], u: Sequence[float]) -> None:
        stamps = list(stamps)
        if stamps and self._restarted(self.command, stamps[0]):
            self.command.clear()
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

    def frame(self) -> dict:
        """The window decimated onto `buckets` time buckets (bucket_min_max): one time axis `t`
        [s since origin_ns] shared by every trace (SI units, None where a bucket is empty), the
        newest sample's values, the window's end and the run's max |e|."""
        end = self.samples.newest
        if end is None:
            end = max((s.newest for s in (self.reference, self.command) if s.newest is not None),
                      default=0)
        span = int(self.window_s * NS_PER_S)
        t0 = end - span
        dt = span / self.buckets
        origin = self.origin_ns if self.origin_ns is not None else 0
        traces: dict[str, list] = {}

        def put(name: str, t: np.ndarray, y: np.ndarray) -> None:
            traces[name] = _plain(bucket_min_max(t, y, t0, dt, self.buckets), JSON_DECIMALS[name])

        ts, vs = self.samples.since(t0)
        reduced = bucket_min_max(ts, vs[:, :len(SAMPLE_TRACES)], t0, dt, self.buckets)
        for i, name in enumerate(SAMPLE_TRACES):
            traces[name] = _plain(reduced[:, i], JSON_DECIMALS[name])
        tr, xr = self.reference.since(t0)
        put("x_d", tr, xr[:, 0])
        te, e = self.error(ts, vs[:, 0])
        put("e", te, e)
        tu, u = self.command.since(t0)
        put("u", tu, u[:, 0])
        last = None
        if len(ts):
            last = dict(zip(SAMPLE_FIELDS, (float(v) if np.isfinite(v) else None for v in vs[-1])))
        t_axis = np.round((bucket_times(t0, dt, self.buckets) - origin) * 1e-9, 5).tolist()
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
