"""A closed loop without ROS: RigSimulator + a controller + a trajectory, stepped as lockstep does.

Sample k (taken at t_k) goes to the controller, its output is held over [t_k, t_k+1) -- exactly
what the lockstep simulator node does with a command that answers sample k. For tuning, for
tests of the control core and for comparing controllers; the acceptance tests run the same loop
over DDS. No rclpy import.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional, Protocol

import numpy as np

from hyd_msgs_util.sample import MeasuredSample
from hyd_msgs_util.valve_modes import default_mode_table
from hyd_plant_sim.rig_params import RigParams
from hyd_plant_sim.sensors import SensorConfig
from hyd_plant_sim.simulator import InitialConditions, RigSimulator

from .trajectories import RefPoint, Trajectory

MODE1 = 1


class Controller(Protocol):
    def update(self, s: MeasuredSample, ref: RefPoint): ...


@dataclass
class RunResult:
    """Time series of one run at the sample instants (SI) and its figures."""

    name: str
    t: np.ndarray
    x_ref: np.ndarray
    x_true: np.ndarray
    x_meas: np.ndarray
    u: np.ndarray
    faults: int

    @property
    def error(self) -> np.ndarray:
        """True position minus reference [m]."""
        return self.x_true - self.x_ref

    @property
    def max_error(self) -> float:
        return float(np.abs(self.error).max())

    @property
    def rms_error(self) -> float:
        return float(np.sqrt(np.mean(self.error ** 2)))

    @property
    def max_u(self) -> float:
        return float(np.abs(self.u).max())

    def summary(self) -> str:
        return (f"{self.name:<16} max |e| {self.max_error * 1e6:7.1f} um   RMS {self.rms_error * 1e6:6.1f} um"
                f"   max |u| {self.max_u:5.2f} V")


def run(traj: Trajectory, controller: Controller, prm: RigParams,
        sensors: SensorConfig = SensorConfig(), period: float = 1e-3, load_pressure: float = 50e5,
        plant_prm: Optional[RigParams] = None,
        on_step: Optional[Callable[[int, RigSimulator], None]] = None) -> RunResult:
    """Run `traj` once from rest at its start. `plant_prm` lets the plant differ from the model the
    controller was built with (robustness); `on_step(k, sim)` may change things mid-run."""
    modes = default_mode_table()
    init = InitialConditions(x=traj.start, p_l=load_pressure,
                             p_b=(plant_prm or prm).cracking_pressure - 0.05e5,
                             pattern=modes.mode(MODE1).pattern)
    sim = RigSimulator(plant_prm or prm, sensors, modes, init, int(round(period * 1e9)))
    n = int(round(traj.duration / period)) + 1
    t = np.arange(n) * period
    x_ref, x_true, x_meas, u = (np.empty(n) for _ in range(4))
    faults = 0
    s = sim.last_sample
    for k in range(n):
        ref = traj.at(t[k])
        out = controller.update(s, ref)
        faults += bool(out.fault)
        x_ref[k], x_true[k], x_meas[k], u[k] = ref[0], sim.truth()[0], s.x, out.u
        if on_step is not None:
            on_step(k, sim)
        sim.command_pump(out.u)
        s = sim.step()
    return RunResult(traj.name, t, x_ref, x_true, x_meas, u, faults)
