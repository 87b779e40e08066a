"""The analyses behind `hyd_bag` (bag_cli.py), on BagData from bag_reader.py. No rclpy import;
SI units. Sample stamps are the time axis (a simulator reset sends them back: each run of
non-decreasing stamps is one stamp segment).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from . import contract
from .bag_reader import BagData, BagError, segments_of_stamps, stamp_ns
from .sample import SampleError, sample_from_channels

PERIOD_NS = 1_000_000


# ------------------------------------------------------------------ samples
@dataclass
class SampleArrays:
    recv: np.ndarray    # receive time [ns]
    stamp: np.ndarray   # sample stamp [ns]
    x: np.ndarray       # m
    p_a: np.ndarray     # Pa
    p_b: np.ndarray     # Pa (nan without the sensor)
    p_l: np.ndarray     # Pa
    bad: int            # malformed samples skipped


def sample_arrays(data: BagData) -> SampleArrays:
    data.need(contract.SAMPLE.name)
    rows, bad = [], 0
    for t, m in data.messages[contract.SAMPLE.name]:
        try:
            s = sample_from_channels(stamp_ns(m), list(m.name), list(m.position))
        except SampleError:
            bad += 1
            continue
        rows.append((t, s.stamp_ns, s.x, s.p_a, math.nan if s.p_b is None else s.p_b, s.p_l))
    # times as integers: ns since 1970 do not fit a float's 53 bits (a float keeps them to 256 ns)
    times = np.array([r[:2] for r in rows], dtype=np.int64).reshape(-1, 2)
    a = np.array([r[2:] for r in rows], dtype=float).reshape(-1, 4)
    return SampleArrays(times[:, 0], times[:, 1], a[:, 0], a[:, 1], a[:, 2], a[:, 3], bad)


# ------------------------------------------------------------------ summary
def summary(data: BagData, period_ns: int = PERIOD_NS) -> list[str]:
    out = [f"bag: {', '.join(p.name for p in data.parts)}"]
    for topic in sorted(data.messages):
        msgs = data.messages[topic]
        n = len(msgs)
        span = (msgs[-1][0] - msgs[0][0]) * 1e-9 if n > 1 else 0.0
        rate = f"{(n - 1) / span:9.1f} Hz" if span > 0 else "        - "
        out.append(f"  {topic:<34} {data.types.get(topic, '?'):<38} {n:>8} msgs {rate} over {span:8.2f} s")
    if data.messages.get(contract.SAMPLE.name):
        s = sample_arrays(data)
        segs = segments_of_stamps(list(s.stamp), period_ns)
        gaps = missing = repeats = 0
        for a, b in segs:
            d = np.diff(s.stamp[a:b])
            gaps += int(np.sum(d > period_ns))
            missing += int(np.sum(d[d > period_ns] // period_ns - 1))
            repeats += int(np.sum(d == 0))
        out.append(f"  samples: {len(s.stamp)} in {len(segs)} stamp segment(s) (a reset starts one); "
                   f"{gaps} gaps leaving out {missing} samples; {repeats} re-sent; "
                   f"{s.bad} malformed")
    return out


# ------------------------------------------------------------------ tracking
@dataclass
class TrackingSegment:
    name: str
    start_ns: int
    t: np.ndarray           # s from the start
    x_ref: np.ndarray
    x_meas: np.ndarray
    x_true: Optional[np.ndarray]
    u: np.ndarray           # V at the sample stamps (nan where none was recorded)
    recv_window: tuple = (0, 0)   # receive times [ns] the segment's messages were taken from

    @property
    def max_error(self) -> float:
        """max |x - x_d| of the measured position (what the controller's diagnostics report)."""
        return float(np.max(np.abs(self.x_meas - self.x_ref)))

    @property
    def truth_missing(self) -> int:
        """Samples of the segment without a recorded true position."""
        return len(self.t) if self.x_true is None else int(np.sum(np.isnan(self.x_true)))

    @property
    def max_true_error(self) -> float:
        """max |x_true - x_d| over the samples whose true position was recorded (nan if none)."""
        if self.x_true is None or self.truth_missing == len(self.t):
            return float("nan")
        return float(np.nanmax(np.abs(self.x_true - self.x_ref)))

    @property
    def rms_true_error(self) -> float:
        if self.x_true is None or self.truth_missing == len(self.t):
            return float("nan")
        return float(np.sqrt(np.nanmean((self.x_true - self.x_ref) ** 2)))

    def line(self) -> str:
        return (f"{self.name:<16} from stamp {self.start_ns * 1e-9:8.3f} s, {len(self.t)} samples: "
                f"max |x - x_d| measured {self.max_error * 1e6:7.1f} um, true "
                f"{self.max_true_error * 1e6:7.1f} um (RMS {self.rms_true_error * 1e6:6.1f} um), "
                f"max |u| {np.nanmax(np.abs(self.u)) if np.any(np.isfinite(self.u)) else float('nan'):5.2f} V"
                + (f" ({self.truth_missing} true samples not in the bag)" if self.truth_missing else ""))

    def plot(self, path: Path) -> None:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
        ax[0].plot(self.t, self.x_ref * 1e3, label="reference x_d")
        ax[0].plot(self.t, self.x_meas * 1e3, ".", ms=1, label="measured x")
        if self.x_true is not None:
            ax[0].plot(self.t, self.x_true * 1e3, "--", label="true x")
        ax[0].set_ylabel("mm")
        ax[0].legend(loc="best")
        ax[0].set_title(f"{self.name} (bag): max |e| true {self.max_true_error * 1e6:.1f} um, "
                        f"measured {self.max_error * 1e6:.1f} um")
        ax[1].plot(self.t, (self.x_meas - self.x_ref) * 1e6, lw=0.6, label="measured - x_d")
        if self.x_true is not None:
            ax[1].plot(self.t, (self.x_true - self.x_ref) * 1e6, lw=0.8, label="true - x_d")
        ax[1].set_ylabel("um")
        ax[1].legend(loc="best")
        ax[2].plot(self.t, self.u, lw=0.6)
        ax[2].set_ylabel("u [V]")
        ax[2].set_xlabel("t [s]")
        for a in ax:
            a.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(path, dpi=90)
        plt.close(fig)


BATCH_GRACE_NS = 500_000_000
"""Rows of a batch may arrive after the next stamp segment's first sample (their batch is sent at
the restart, on another topic): so long after it they are still taken, for stamps of the
segment not taken yet."""


def _by_stamp(msgs, lo_recv: int, hi_recv: int, value, stamps: tuple[int, int]
              ) -> dict[int, float]:
    """stamp -> value(msg) of the messages received in [lo_recv, hi_recv] (a later one wins), and
    of those received up to BATCH_GRACE_NS later whose stamp lies in `stamps` (first, last) and
    has no value yet -- the tail of the segment's batches, not the next segment's rows."""
    out: dict[int, float] = {}
    for t, m in msgs:
        if lo_recv <= t <= hi_recv:
            out[stamp_ns(m)] = value(m)
        elif hi_recv < t <= hi_recv + BATCH_GRACE_NS:
            st = stamp_ns(m)
            if stamps[0] <= st <= stamps[1]:
                out.setdefault(st, value(m))
    return out


def tracking_segments(data: BagData) -> list[TrackingSegment]:
    """One segment per trajectory start ('<name>:running:<start>' on the status topic): the samples
    of its stamp segment from the start on, paired by stamp with the reference, true position and
    pump voltage received in the same stamp segment."""
    s = sample_arrays(data)
    data.need(contract.REFERENCE.name, contract.REFERENCE_STATUS.name)
    starts = []
    previous = None
    for t, m in data.messages[contract.REFERENCE_STATUS.name]:
        try:
            name, state, start = m.data.rsplit(":", 2)
            start_ns = int(start)
        except ValueError:
            continue
        # the status is published on change: a repeat of the same text is the same run (a
        # latched copy); the same trajectory started again after a reset differs in between
        if state == "running" and m.data != previous:
            starts.append((name, start_ns, t))
        previous = m.data
    out = []
    segs = segments_of_stamps(list(s.stamp), PERIOD_NS)
    for name, start, t_status in starts:
        seg = next(((a, b) for a, b in segs if s.recv[a] <= t_status + 1_000_000_000
                    and s.recv[b - 1] >= t_status and s.stamp[a] <= start <= s.stamp[b - 1]), None)
        if seg is None:
            continue
        a, b = seg
        # stamps repeat after a reset: take only what was received while this stamp segment ran
        # (references, answers and truth all follow the segment's first sample)
        nxt = int(s.recv[b]) if b < len(s.recv) else None   # the next stamp segment's start
        lo = int(s.recv[a]) - 50_000_000
        hi = nxt if nxt is not None else int(s.recv[b - 1]) + 1_000_000_000
        idx = np.arange(a, b)[s.stamp[a:b] >= start]
        bounds = (int(s.stamp[a]), int(s.stamp[b - 1]))
        refs = _by_stamp(data.messages[contract.REFERENCE.name], lo, hi, lambda m: m.position[0],
                         bounds)
        stamps = s.stamp[idx]
        keep = np.array([st in refs for st in stamps], bool)
        idx, stamps = idx[keep], stamps[keep]
        if len(idx) == 0:
            continue
        truth = None
        if data.messages.get(contract.GROUND_TRUTH.name):
            tr = _by_stamp(data.messages[contract.GROUND_TRUTH.name], lo, hi,
                           lambda m: m.position[0], bounds)
            if tr:
                # a true sample the recorder did not get (best effort under load) stays NaN and
                # is counted -- never filled in
                truth = np.array([tr.get(st, math.nan) for st in stamps])
        us = _by_stamp(data.messages.get(contract.PUMP_VOLTAGE.name, []), lo, hi,
                       lambda m: m.position[0], bounds)
        out.append(TrackingSegment(name, start, (stamps - start) * 1e-9,
                                   np.array([refs[st] for st in stamps]), s.x[idx], truth,
                                   np.array([us.get(st, math.nan) for st in stamps]), (lo, hi)))
    return out


# ------------------------------------------------------------------ friction (task 5)
@dataclass
class FrictionFit:
    dv: float                 # N s/m
    fc: float                 # N
    v: np.ndarray             # m/s, per constant-velocity window
    force: np.ndarray         # N, p_A A1 - p_B A2 - p_L A1 there
    rms: float                # N, residual

    def text(self) -> str:
        return (f"friction from {len(self.v)} constant-velocity windows, v = "
                f"{self.v.min() * 1e3:.2f} .. {self.v.max() * 1e3:.2f} mm/s: "
                f"Dv = {self.dv:.5g} N s/m, fc = {self.fc:.5g} N (residual RMS {self.rms:.3g} N)")

    def plot(self, path: Path) -> None:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7, 5))
        ax.plot(self.v * 1e3, self.force * 1e-3, "o", label="F = p_A A1 - p_B A2 - p_L A1")
        vv = np.linspace(0.0, self.v.max() * 1.05, 50)
        ax.plot(vv * 1e3, (self.dv * vv + self.fc) * 1e-3, "-",
                label=f"Dv v + fc: Dv = {self.dv:.4g} N s/m, fc = {self.fc:.4g} N")
        ax.set_xlabel("v [mm/s]")
        ax.set_ylabel("friction force [kN]")
        ax.grid(alpha=0.3)
        ax.legend(loc="best")
        fig.tight_layout()
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=90)
        plt.close(fig)


def friction_fit(data: BagData, a1: Optional[float] = None, a2: Optional[float] = None,
                 window: float = 0.1, min_duration: float = 0.3, min_speed: float = 0.5e-3,
                 tolerance: float = 0.01) -> FrictionFit:
    """Dv and fc by a first-order polynomial fit of friction force against velocity (seed 000
    task 5), from forward constant-velocity stretches: windows of `window` s whose velocity (a
    line through the positions) stays within `tolerance` of its neighbours' for `min_duration`."""
    if a1 is None or a2 is None:
        from .config_files import config_path, load_yaml
        model = load_yaml(config_path("rig_model.yaml"))["/**"]["ros__parameters"]["model"]
        a1, a2 = float(model["A1"]), float(model["A2"])
    s = sample_arrays(data)
    if np.any(np.isnan(s.p_b)):
        raise BagError("friction needs p_B in the samples (this rig has no p_B sensor)")
    n_win = int(round(window / (PERIOD_NS * 1e-9)))
    need = max(1, int(round(min_duration / window)))
    vs, fs, counts = [], [], []
    for a, b in segments_of_stamps(list(s.stamp), PERIOD_NS):
        t = (s.stamp[a:b] - s.stamp[a]) * 1e-9
        force = s.p_a[a:b] * a1 - s.p_b[a:b] * a2 - s.p_l[a:b] * a1
        wins = []
        for k in range(0, len(t) - n_win, n_win):
            sl = slice(k, k + n_win)
            v = np.polyfit(t[sl], s.x[a:b][sl], 1)[0]
            wins.append((v, float(np.mean(force[sl]))))
        run: list = []
        for v, f in wins + [(math.nan, math.nan)]:
            if run and (not math.isfinite(v) or abs(v - run[0][0]) > tolerance * abs(run[0][0])):
                if len(run) >= need + 2 and run[0][0] > min_speed:
                    inner = run[1:-1]          # drop the edges: they may hold an acceleration
                    v_run = float(np.mean([w[0] for w in inner]))
                    f_run = float(np.mean([w[1] for w in inner]))
                    if vs and abs(v_run - vs[-1]) <= tolerance * abs(vs[-1]):
                        # the same plateau, interrupted (a window spoilt by a re-sent or
                        # reordered sample): one point, weighted by its windows
                        k = counts[-1]
                        vs[-1] = (vs[-1] * k + v_run * len(inner)) / (k + len(inner))
                        fs[-1] = (fs[-1] * k + f_run * len(inner)) / (k + len(inner))
                        counts[-1] = k + len(inner)
                    else:
                        vs.append(v_run)
                        fs.append(f_run)
                        counts.append(len(inner))
                run = []
            if math.isfinite(v):
                run.append((v, f))
    if len(vs) < 2:
        raise BagError(f"found {len(vs)} forward constant-velocity segment(s) of at least "
                       f"{min_duration:g} s: need two or more at different speeds")
    v, f = np.array(vs), np.array(fs)
    if np.ptp(v) < 0.1 * v.max():
        raise BagError("the constant-velocity segments are all at about the same speed: "
                       "need different speeds to separate Dv from fc")
    dv, fc = np.polyfit(v, f, 1)
    rms = float(np.sqrt(np.mean((np.polyval([dv, fc], v) - f) ** 2)))
    return FrictionFit(float(dv), float(fc), v, f, rms)


# ------------------------------------------------------------------ relay, offline
def relay_offline(data: BagData) -> list[str]:
    """The relay identification of each recorded relay phase, re-run offline with the same
    detector on the recorded samples and commands, against the online result in the bag."""
    import yaml
    from hyd_backstepping.limit_cycle import DetectorSettings, OnlineDetector
    from hyd_backstepping.relay import RelayFeedback, critical_gain
    data.need(contract.SAMPLE.name, contract.CONTROL_COMMAND.name,
              contract.IDENTIFICATION_PROGRESS.name, contract.IDENTIFICATION_RESULT.name)
    result = yaml.safe_load(data.messages[contract.IDENTIFICATION_RESULT.name][-1][1].data)
    settings = result["settings"]
    m_amp = settings["relay_amplitude_v"]
    s = sample_arrays(data)
    cmd = {stamp_ns(m): m.position[0] for _, m in data.messages[contract.CONTROL_COMMAND.name]}
    phases = [t for t, m in data.messages[contract.IDENTIFICATION_PROGRESS.name]
              if ": relay" in m.data]
    lines = []
    for i, (t_relay, online) in enumerate(zip(phases, result["positions"])):
        bias = online["bias_v"]
        idx = np.nonzero(s.recv >= t_relay - 1_000_000_000)[0]
        d = settings["detector"]
        det = OnlineDetector(DetectorSettings(
            settle_cycles=d["settle_cycles"], stable_cycles=d["stable_cycles"],
            period_tolerance=d["period_tolerance"], amplitude_tolerance=d["amplitude_tolerance"],
            max_cycles=d["max_cycles"], max_time=d["max_time_s"], harmonics=d["harmonics"],
            encoder_step=d["encoder_step_m"]))
        relay = None
        previous = None
        x_set = online["position_m"]
        for k in idx:
            if s.stamp[k] == previous:
                continue  # a re-sent sample (the node answers it again, the same way)
            previous = s.stamp[k]
            x = float(s.x[k])
            u = cmd.get(int(s.stamp[k]))
            if relay is None:
                if u is None:
                    continue
                # the first relay command: as online, the relay starts on this sample and the
                # detector with the next one; the relay's state is recomputed from the recorded
                # positions by the same RelayFeedback (the command on the deciding sample is
                # already the next move's, not the relay's)
                if abs(abs(u - bias) - m_amp) < 1e-9 and abs(x - x_set) < 1e-3:
                    relay = RelayFeedback(m_amp, settings["relay_hysteresis_m"], bias)
                    relay.update(x_set - x)
                continue
            relay.update(x_set - x)
            if det.update(s.stamp[k] * 1e-9, x, relay.high) != "running":
                break
        if det.state != "converged":
            lines.append(f"position {online['position_m'] * 1e3:.1f} mm: offline detector "
                         f"{det.state} ({det.reason})")
            continue
        lc = det.result
        r = critical_gain(m_amp, lc.amplitude, settings["relay_hysteresis_m"])
        lines.append(
            f"position {online['position_m'] * 1e3:5.1f} mm: T_crit {lc.period * 1e3:8.3f} ms "
            f"(online {online['t_crit_s'] * 1e3:8.3f}), A_osc {lc.amplitude * 1e6:7.2f} um "
            f"(online {online['a_osc_m'] * 1e6:7.2f}), R_crit {r:.5g} V/m "
            f"(online {online['r_crit_v_per_m']:.5g}), {det.cycles} cycles")
    return lines
