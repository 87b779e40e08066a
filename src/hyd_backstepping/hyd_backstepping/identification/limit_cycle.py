"""The relay test's limit cycle from position samples: period T_crit and amplitude A_osc.

No rclpy import; SI units (t in s, x in m). On this rig the cycle is small -- about 15 um per volt
of relay amplitude, a period of 70-130 ms -- so at M = 10 V its amplitude is ~7 encoder steps
of 20 um, and single quantised peaks are off by up to a step (7 %). Two estimators:

- `fit_limit_cycle` (used online, and offline on a recorded signal): a least-squares fit of a
  periodic waveform (mean + `harmonics` harmonics) over whole cycles. The period comes from the
  relay's switching instants (or crossings); A_osc is half the peak-to-peak of the fitted waveform.
  With a quantised reading the fit is to the encoder's level crossings, not to the readings: the
  limit cycle locks to the sample grid, so the readings' quantisation error repeats every cycle
  and would not average out (it biased A_osc by up to 4.5 %; the crossings by under 2 %).
- `limit_cycle_from_signal` (offline, seed 004 §6.3/7.1.1): optional zero-phase low-pass
  (Butterworth, filtfilt), scipy.signal.find_peaks for the peaks and troughs, the period from
  interpolated crossings of the mean -- what the thesis did with findpeaks; on the true (noise-
  free) position it measures the limit cycle directly.

`OnlineDetector` takes the loop's samples one at a time and decides when the oscillation is
sustained: per-cycle period and amplitude stable within tolerances over consecutive cycles, with
limits on cycles and time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np


@dataclass(frozen=True)
class LimitCycle:
    """Period [s], amplitude (half peak-to-peak) [m], mean position [m], over `cycles` cycles."""

    period: float
    amplitude: float
    center: float
    cycles: int
    t_start: float
    t_end: float


def _design(t: np.ndarray, period: float, harmonics: int) -> np.ndarray:
    w = 2.0 * math.pi / period
    cols = [np.ones_like(t)]
    for k in range(1, harmonics + 1):
        cols += [np.cos(k * w * t), np.sin(k * w * t)]
    return np.column_stack(cols)


def fit_waveform(t: np.ndarray, x: np.ndarray, period: float, harmonics: int = 7) -> np.ndarray:
    """Least-squares coefficients [mean, a1, b1, a2, b2, ...] of x(t) periodic in `period`."""
    t = np.asarray(t, float)
    return _fit_at(t, np.asarray(x, float), t[0], period, harmonics)


SMOOTHNESS = 1e-3
"""Weight of the curvature penalty in fits to level crossings (relative to the data term)."""


def _fit_at(t: np.ndarray, x: np.ndarray, t0: float, period: float, harmonics: int,
            smoothness: float = 0.0) -> np.ndarray:
    a = _design(t - t0, period, harmonics)
    if smoothness <= 0.0:
        coef, *_ = np.linalg.lstsq(a, x, rcond=None)
        return coef
    # level crossings leave gaps where the signal dwells in a level (at the peaks): penalise the
    # k-th harmonic by k^4 (its curvature), so that high harmonics cannot swing in the gaps
    k = np.array([0.0] + [float(n) for n in range(1, harmonics + 1) for _ in (0, 1)])
    penalty = smoothness * len(t) * k ** 4
    return np.linalg.solve(a.T @ a + np.diag(penalty), a.T @ x)


def waveform_extent(coef: np.ndarray, period: float, points: int = 2000) -> tuple[float, float]:
    """(min, max) of the fitted periodic waveform over one period."""
    harmonics = (len(coef) - 1) // 2
    tt = np.linspace(0.0, period, points, endpoint=False)
    y = _design(tt, period, harmonics) @ coef
    return float(y.min()), float(y.max())


def level_crossings(t: np.ndarray, x: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Where a rounding quantiser of resolution `step` changed level: (times, thresholds).

    Between two samples whose readings differ by n steps the true signal crossed the n thresholds
    halfway between the levels; each is placed at the interval's midpoint in time (n > 1: spread
    evenly over it). These points lie on the true signal to within half a sample period -- unlike
    the readings, which can be off by half a step for as long as the signal dwells in a level."""
    t, x = np.asarray(t, float), np.asarray(x, float)
    levels = np.rint(x / step)
    jumps = np.diff(levels)
    tc: list[float] = []
    xc: list[float] = []
    for k in np.nonzero(jumps)[0]:
        n = int(abs(jumps[k]))
        sgn = 1.0 if jumps[k] > 0 else -1.0
        for i in range(n):
            tc.append(t[k] + (i + 0.5) / n * (t[k + 1] - t[k]))
            xc.append((levels[k] + sgn * (i + 0.5)) * step)
    return np.array(tc), np.array(xc)


def fit_limit_cycle(t: np.ndarray, x: np.ndarray, period: float, harmonics: int = 7,
                    step: float = 0.0) -> LimitCycle:
    """The limit cycle in samples (t, x) spanning whole cycles of the given period.

    `step` > 0: x is read by a quantiser of that resolution, and the waveform is fitted to its
    level crossings (see `level_crossings`). That matters here: the relay's limit cycle locks to
    the sample grid (its period is a whole number of samples), so the quantisation error repeats
    identically every cycle and no amount of averaging over the readings removes it."""
    t, x = np.asarray(t, float), np.asarray(x, float)
    if step > 0.0:
        tc, xc = level_crossings(t, x, step)
        if len(tc) < 2 * harmonics + 4:
            raise ValueError(f"only {len(tc)} level crossings: the oscillation is too small for "
                             f"a {step * 1e6:g} um quantiser")
        coef = _fit_at(tc, xc, t[0], period, harmonics, SMOOTHNESS)
    else:
        coef = fit_waveform(t, x, period, harmonics)
    lo, hi = waveform_extent(coef, period)
    cycles = int(round((t[-1] - t[0]) / period))
    return LimitCycle(period, 0.5 * (hi - lo), float(coef[0]), cycles, float(t[0]), float(t[-1]))


def crossing_times(t: np.ndarray, x: np.ndarray, level: float, rising: bool = True) -> np.ndarray:
    """Instants [s] where x crosses `level` upwards (or downwards), linearly interpolated."""
    t, x = np.asarray(t, float), np.asarray(x, float)
    d = x - level
    if rising:
        idx = np.nonzero((d[:-1] < 0.0) & (d[1:] >= 0.0))[0]
    else:
        idx = np.nonzero((d[:-1] > 0.0) & (d[1:] <= 0.0))[0]
    frac = d[idx] / (d[idx] - d[idx + 1])
    return t[idx] + frac * (t[idx + 1] - t[idx])


def zero_phase_lowpass(x: np.ndarray, fs: float, cutoff: float, order: int = 4) -> np.ndarray:
    """Butterworth low-pass applied forwards and backwards (scipy filtfilt): no phase shift, so the
    filter does not bias the period -- seed 004 §6.3's reason to filter offline."""
    from scipy.signal import butter, filtfilt
    if not 0.0 < cutoff < 0.5 * fs:
        raise ValueError(f"cut-off {cutoff} Hz must be between 0 and fs/2 = {0.5 * fs} Hz")
    b, a = butter(order, cutoff / (0.5 * fs))
    return filtfilt(b, a, np.asarray(x, float))


def limit_cycle_from_signal(t: np.ndarray, x: np.ndarray, lowpass_hz: Optional[float] = None,
                            min_period: float = 0.02) -> LimitCycle:
    """The limit cycle of a recorded, sustained oscillation: peaks and troughs (find_peaks, at
    least `min_period` apart), the period from crossings of the mean. ValueError if fewer than
    two whole cycles are found."""
    from scipy.signal import find_peaks
    t, x = np.asarray(t, float), np.asarray(x, float)
    if len(t) < 3 or not np.all(np.isfinite(x)):
        raise ValueError("need at least 3 finite samples")
    fs = (len(t) - 1) / (t[-1] - t[0])
    y = zero_phase_lowpass(x, fs, lowpass_hz) if lowpass_hz else x
    center = float(np.mean(y))
    up = crossing_times(t, y, center)
    if len(up) < 3:
        raise ValueError(f"only {len(up)} crossings of the mean: no sustained oscillation")
    # peaks between the first and the last crossing only: whole cycles
    inside = (t >= up[0]) & (t <= up[-1])
    distance = max(1, int(0.5 * min_period * fs))
    span = float(np.ptp(y[inside]))
    peaks, _ = find_peaks(y[inside], distance=distance, prominence=0.25 * span)
    troughs, _ = find_peaks(-y[inside], distance=distance, prominence=0.25 * span)
    if len(peaks) < 2 or len(troughs) < 2:
        raise ValueError("fewer than two peaks or troughs: no sustained oscillation")
    yi = y[inside]
    amplitude = 0.5 * (float(np.mean(yi[peaks])) - float(np.mean(yi[troughs])))
    cycles = len(up) - 1
    period = float(up[-1] - up[0]) / cycles
    return LimitCycle(period, amplitude, center, cycles, float(up[0]), float(up[-1]))


@dataclass
class DetectorSettings:
    """When the oscillation counts as sustained."""

    settle_cycles: int = 2          # cycles ignored after the relay is switched on
    stable_cycles: int = 6          # consecutive cycles that must agree
    period_tolerance: float = 0.05  # (max - min) / mean of their periods (switches are on
                                    # the 1 ms sample grid: +-1 sample is 2-3 % of a 70 ms cycle)
    amplitude_tolerance: float = 0.05  # (max - min) / mean of their per-cycle amplitudes
    max_cycles: int = 60
    max_time: float = 10.0          # s of relay operation
    harmonics: int = 7
    encoder_step: float = 20e-6     # m, resolution of the position reading (0: not quantised)


@dataclass
class OnlineDetector:
    """Fed every sample of the relay phase (t [s], measured x [m], the relay's state); a cycle
    ends at each low->high switch of the relay. Per cycle: its period (switch to switch) and its
    fundamental amplitude (a one-harmonic fit over the cycle's samples, robust to quantisation).
    `state`: 'running', 'converged' (then `result`) or 'failed' (then `reason`)."""

    settings: DetectorSettings = field(default_factory=DetectorSettings)
    state: str = "running"
    result: Optional[LimitCycle] = None
    reason: str = ""

    def __post_init__(self) -> None:
        self._t: list[float] = []
        self._x: list[float] = []
        self._switch_idx: list[int] = []   # sample index of each low->high switch
        self._high: Optional[bool] = None
        self.periods: list[float] = []
        self.amplitudes: list[float] = []
        self._t0: Optional[float] = None

    @property
    def cycles(self) -> int:
        return len(self.periods)

    def update(self, t: float, x: float, relay_high: bool) -> str:
        if self.state != "running":
            return self.state
        if self._t0 is None:
            self._t0 = t
        self._t.append(t)
        self._x.append(x)
        relay_high = bool(relay_high)  # numpy booleans from recorded data are not `False`
        if self._high is False and relay_high:
            self._switch_idx.append(len(self._t) - 1)
            if len(self._switch_idx) >= 2:
                self._close_cycle()
        self._high = relay_high
        if self.state == "running":
            s = self.settings
            if self.cycles >= s.max_cycles:
                self._fail(f"no sustained oscillation within {s.max_cycles} cycles")
            elif t - self._t0 > s.max_time:
                self._fail(f"no sustained oscillation within {s.max_time:g} s "
                           f"({self.cycles} cycles)")
        return self.state

    def _fail(self, reason: str) -> None:
        self.state, self.reason = "failed", reason

    def _close_cycle(self) -> None:
        a, b = self._switch_idx[-2], self._switch_idx[-1]
        t = np.asarray(self._t[a:b + 1])
        x = np.asarray(self._x[a:b + 1])
        period = t[-1] - t[0]
        coef = fit_waveform(t[:-1], x[:-1], period, harmonics=1)
        self.periods.append(float(period))
        self.amplitudes.append(float(math.hypot(coef[1], coef[2])))
        s = self.settings
        if self.cycles < s.settle_cycles + s.stable_cycles:
            return
        p = np.array(self.periods[-s.stable_cycles:])
        amp = np.array(self.amplitudes[-s.stable_cycles:])
        if (np.ptp(p) / p.mean() <= s.period_tolerance
                and np.ptp(amp) / amp.mean() <= s.amplitude_tolerance):
            first = self._switch_idx[-1 - s.stable_cycles]
            tw = np.asarray(self._t[first:b])
            xw = np.asarray(self._x[first:b])
            period = (self._t[b] - self._t[first]) / s.stable_cycles
            self.result = fit_limit_cycle(tw, xw, period, s.harmonics, s.encoder_step)
            self.state = "converged"
