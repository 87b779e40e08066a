"""Closed loops over many rigs at once: closed_loop.run's loop with the plant, the sensors and the
controller stepped as arrays over columns (hyd_plant_sim.batched_plant, control/
batched_backstepping). Column j is a session on one rig: its trajectories run one after another,
each from rest at its start on a reset rig, on one controller (observers restart, estimates carry
over: closed_loop.run called in turn with one controller object, as a session runs them on the
graph), with the column's own plant constants, sensors (noise seed, encoder), test load and
adaptation settings, all on the same controller model. test_batched_loop holds a column to its
one-by-one runs. Where columns' k-th trajectories differ in length, the shorter hold their end
point (at rest) until the longest ends; their figures cover their own length.
`passes` runs each column's session that many times in a row. A column whose controller does not
adapt runs once: later passes would repeat the first exactly (same rest states, noise streams
and controller), so its figures are copied. SI units; no rclpy import.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np

from hyd_plant_sim.batched_plant import BatchedPlant
from hyd_plant_sim.batched_sensors import BatchedSensors
from hyd_plant_sim.plant_model import P_B_REST_DEFAULT_MARGIN
from hyd_plant_sim.rig_params import RigParams
from hyd_plant_sim.sensors import SensorConfig

from hyd_backstepping.control.adaptation import AdaptationSettings
from hyd_backstepping.control.backstepping import BacksteppingGains, ObserverSettings
from hyd_backstepping.control.batched_backstepping import BatchedBackstepping
from hyd_backstepping.experiments.acceptance import LOAD_PRESSURE
from hyd_backstepping.reference.trajectories import Trajectory


@dataclass(frozen=True)
class Column:
    """One session of the batch: its trajectories (in order), the rig, and the adaptation its
    controller runs with."""

    trajectories: tuple[Trajectory, ...]
    plant: RigParams
    sensors: SensorConfig = SensorConfig()
    load_pressure: float = LOAD_PRESSURE
    adaptation: AdaptationSettings = AdaptationSettings()


@dataclass
class BatchResult:
    """max |x_true - x_d| [m], array (passes, trajectories, columns); 0 V faults per column; the
    controllers at the end (their estimates); the last pass's time series if kept (per
    trajectory index: x_true, x_ref, u as (n, columns) arrays); wall time [s], steps taken."""

    max_error: np.ndarray
    faults: np.ndarray
    controller: BatchedBackstepping
    series: dict = field(default_factory=dict)
    wall_s: float = 0.0
    steps: int = 0


def reference_samples(traj: Trajectory, period: float, n: Optional[int] = None) -> np.ndarray:
    """(n, 4) reference points at the instants closed_loop.run uses (n: its count by default;
    more hold the end at rest)."""
    if n is None:
        n = int(round(traj.duration / period)) + 1
    return np.array([traj.at(t) for t in np.arange(n) * period])


def run_batched(columns: Sequence[Column], prm: RigParams, gains: BacksteppingGains,
                observer: ObserverSettings, period: float = 1e-3, passes: int = 1,
                friction_sign: str = "reference", keep_series: bool = False,
                progress: Optional[Callable[[str], None]] = None) -> BatchResult:
    """Run every column's session `passes` times (see the module docstring)."""
    t0 = time.perf_counter()
    m = len(columns)
    n_traj = len(columns[0].trajectories)
    if any(len(c.trajectories) != n_traj for c in columns):
        raise ValueError("every column needs the same number of trajectories")
    ctrl = BatchedBackstepping(prm, gains, period, observer, [c.adaptation for c in columns],
                               friction_sign)
    lengths = np.array([[int(round(t.duration / period)) + 1 for t in c.trajectories]
                        for c in columns]).T                      # (trajectories, columns)
    errors = np.zeros((passes, n_traj, m))
    series: dict = {}
    active = np.ones(m, bool)
    ctrl_all = ctrl
    steps = 0
    for p in range(passes):
        idx = np.flatnonzero(active)
        cols = [columns[j] for j in idx]
        if p:
            errors[p] = errors[p - 1]
        for i in range(n_traj):
            n = int(lengths[i, idx].max())
            if progress is not None:
                progress(f"pass {p + 1}/{passes}, trajectory {i + 1}/{n_traj}: {len(cols)} runs, "
                         f"{n * period:.0f} s of rig time")
            x_true, ref, u_all = _one_run(cols, i, ctrl, n, period, keep_series)
            inside = np.arange(n)[:, None] < lengths[i, idx][None, :]
            errors[p, i, idx] = np.where(inside, np.abs(x_true - ref[:, 0, :]), 0.0).max(axis=0)
            steps += n
            if keep_series and p == passes - 1:
                series[i] = {"x_true": x_true, "x_ref": ref[:, 0, :], "u": u_all,
                             "lengths": lengths[i, idx], "columns": idx}
        if p == 0 and passes > 1 and not ctrl.enabled.all():
            active = ctrl.enabled.copy()
            ctrl = ctrl.subset(active)
    if ctrl is not ctrl_all:
        # the adapting columns' estimates and counts back into the whole batch's controller
        ctrl_all.est[:, active] = ctrl.est
        ctrl_all.faults[active] = ctrl.faults
        ctrl_all.updates[active] = ctrl.updates
    return BatchResult(errors, ctrl_all.faults.copy(), ctrl_all, series,
                       time.perf_counter() - t0, steps)


def _one_run(cols: Sequence[Column], i: int, ctrl: BatchedBackstepping, n: int, period: float,
             keep_series: bool):
    """Every column's i-th trajectory from rest on a reset rig: (x_true, ref, u) as (n, columns)
    and (n, 4, columns) arrays."""
    m = len(cols)
    plant = BatchedPlant([c.plant for c in cols])
    sensors = BatchedSensors([c.sensors for c in cols])
    load = np.array([c.load_pressure for c in cols])
    p_b0 = np.array([c.plant.cracking_pressure - P_B_REST_DEFAULT_MARGIN for c in cols])
    by_traj: dict[int, np.ndarray] = {}
    for c in cols:
        t = c.trajectories[i]
        if id(t) not in by_traj:
            by_traj[id(t)] = reference_samples(t, period, n)
    ref = np.ascontiguousarray(np.stack([by_traj[id(c.trajectories[i])] for c in cols], axis=2))
    noise = sensors.noise(n + 1)
    plant.rest(np.array([c.trajectories[i].start for c in cols]), load, p_b0)
    ctrl.restart()
    s = sensors.measure(plant.state(), noise[0])
    x_true = np.empty((n, m))
    u_all = np.empty((n, m)) if keep_series else None
    for k in range(n):
        u = ctrl.update(s, ref[k])
        x_true[k] = plant.y[0]
        if u_all is not None:
            u_all[k] = u
        plant.step(u, period)
        s = sensors.measure(plant.state(), noise[k + 1])
    return x_true, ref, u_all
