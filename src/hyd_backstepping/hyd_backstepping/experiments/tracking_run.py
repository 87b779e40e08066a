"""One trajectory run's time series and figures -- the one result type of a run, whether it ran
on the ROS-free simulator (closed_loop.py), on the graph (session.py) or comes from a bag
(bag_tracking.py). SI units; the figures are the acceptance's: true position minus reference.
No rclpy import."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from hyd_msgs_util.units import NS_PER_S, S_PER_NS

from hyd_backstepping.reference.trajectories import Trajectory


@dataclass
class TrackingRun:
    name: str
    t: np.ndarray                       # s from the run's start
    x_ref: np.ndarray                   # m, the reference at those instants
    x_true: np.ndarray                  # m, the true (unquantised) position; NaN where unknown
    x_meas: Optional[np.ndarray] = None  # m, the measured position, where known
    u: Optional[np.ndarray] = None      # V, the pump command per sample (NaN where unknown)
    reported_max_u: Optional[float] = None  # V, max |u| as the controller reports it
    faults: int = 0                     # controller faults (0 V answers) during the run
    missing: int = 0                    # samples of the run whose true position never came
    wall_s: Optional[float] = None      # s of wall time the run took (a run on the graph)
    start_ns: int = 0                   # the run's start stamp [ns] (a run on the graph or in a bag)
    recv_window: tuple[int, int] = (0, 0)  # bag: receive times [ns] its messages were taken from

    @property
    def error(self) -> np.ndarray:
        """True position minus reference [m] (NaN where the truth is unknown)."""
        return self.x_true - self.x_ref

    @property
    def max_error(self) -> float:
        """max |x_true - x_d| over the samples whose truth is known (NaN if none is)."""
        return _nan_max_abs(self.error)

    @property
    def rms_error(self) -> float:
        e = self.error[np.isfinite(self.error)]
        return float(np.sqrt(np.mean(e ** 2))) if len(e) else float("nan")

    @property
    def max_measured_error(self) -> float:
        """max |x - x_d| of the measured position (what the controller's diagnostics report)."""
        return float("nan") if self.x_meas is None else _nan_max_abs(self.x_meas - self.x_ref)

    @property
    def max_u(self) -> float:
        """max |u| [V]: the controller's own figure where it reported one, else the series'."""
        if self.reported_max_u is not None:
            return self.reported_max_u
        return float("nan") if self.u is None else _nan_max_abs(self.u)

    def summary(self) -> str:
        """The figures alone: name, max and RMS error, max |u|."""
        return (f"{self.name:<16} max |e| {self.max_error * 1e6:7.1f} um   "
                f"RMS {self.rms_error * 1e6:6.1f} um   max |u| {self.max_u:5.2f} V")

    def line(self) -> str:
        """The figures, the measured error where known, and how the run was had: on the graph
        (rig and wall time, faults, truth missing) or from a bag (start stamp, truth missing)."""
        text = self.summary()
        if self.x_meas is not None:
            text += f"   measured {self.max_measured_error * 1e6:7.1f} um"
        if self.wall_s is not None:
            return (text + f"   ({self.t[-1]:.1f} s rig time, {len(self.t)} samples, "
                    f"{self.wall_s:.1f} s wall, {self.faults} controller faults"
                    + (f", {self.missing} samples without ground truth)" if self.missing else ")"))
        if self.start_ns:
            text += (f"   (from stamp {self.start_ns * S_PER_NS:.3f} s, {len(self.t)} samples"
                     + (f", {self.missing} true samples not in the bag)" if self.missing else ")"))
        return text


def _nan_max_abs(a: np.ndarray) -> float:
    a = np.abs(a[np.isfinite(a)])
    return float(a.max()) if len(a) else float("nan")


def run_from_truth(traj: Trajectory, truth: dict[int, float], start_ns: int, *,
                   max_u: float, faults: int, wall_s: float) -> TrackingRun:
    """A run on the graph from the true positions received by stamp [ns -> m]: the samples from
    `start_ns` to the trajectory's end, the reference evaluated from the same definition at the
    same stamps; `missing` counts stamps of the run's grid with no truth. ValueError with fewer
    than two samples."""
    end_ns = start_ns + int(round(traj.duration * NS_PER_S))
    stamps: Sequence[int] = sorted(s for s in truth if start_ns <= s <= end_ns)
    if len(stamps) < 2:
        raise ValueError(f"{len(stamps) or 'no'} samples of {traj.name} were recorded")
    t = (np.array(stamps) - start_ns) * S_PER_NS
    # the run's samples lie on the rig's grid: a gap in the stamps is truth that never came
    spacing = np.median(np.diff(stamps))
    missing = int(round((end_ns - start_ns) / spacing)) + 1 - len(stamps)
    x_true = np.array([truth[s] for s in stamps])
    x_ref = np.array([traj.at(ti)[0] for ti in t])
    return TrackingRun(traj.name, t, x_ref, x_true, reported_max_u=max_u, faults=faults,
                       missing=missing, wall_s=wall_s)
