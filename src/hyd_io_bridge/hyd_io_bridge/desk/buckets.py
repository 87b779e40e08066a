"""Time buckets of the desk's plots: every trace reduced to its minimum and maximum per bucket, in
time order, on one shared time axis. No rclpy import."""
from __future__ import annotations

import numpy as np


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


def bucket_times(t0: int, dt: float, buckets: int) -> np.ndarray:
    """The shared time axis of bucket_min_max [ns]: each bucket's start and middle."""
    starts = t0 + dt * np.arange(buckets)
    return np.column_stack([starts, starts + dt / 2]).ravel()
