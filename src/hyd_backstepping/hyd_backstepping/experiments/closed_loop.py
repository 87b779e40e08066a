"""A closed loop without ROS: RigSimulator + a controller + a trajectory, stepped as lockstep does.

Sample k (taken at t_k) goes to the controller, its output is held over [t_k, t_k+1) -- exactly
what the lockstep simulator node does with a command that answers sample k. For tuning, for
tests of the control core and for comparing controllers; the acceptance tests run the same loop
over DDS. No rclpy import.
"""
from __future__ import annotations

from typing import Callable, Optional, Protocol

import numpy as np

from hyd_msgs_util.sample import MeasuredSample
from hyd_msgs_util.units import NS_PER_S
from hyd_msgs_util.valve_modes import default_mode_table
from hyd_plant_sim.rig_params import RigParams
from hyd_plant_sim.sensors import SensorConfig
from hyd_plant_sim.simulator import InitialConditions, RigSimulator

from hyd_backstepping.experiments.acceptance import LOAD_PRESSURE
from hyd_backstepping.experiments.tracking_run import TrackingRun
from hyd_backstepping.reference.trajectories import RefPoint, Trajectory

MODE1 = 1


class Controller(Protocol):
    def update(self, s: MeasuredSample, ref: RefPoint): ...


def run(traj: Trajectory, controller: Controller, prm: RigParams,
        sensors: SensorConfig = SensorConfig(), period: float = 1e-3, load_pressure: float = LOAD_PRESSURE,
        plant_prm: Optional[RigParams] = None,
        on_step: Optional[Callable[[int, RigSimulator], None]] = None) -> TrackingRun:
    """Run `traj` once from rest at its start. `plant_prm` lets the plant differ from the model the
    controller was built with (robustness); `on_step(k, sim)` may change things mid-run."""
    modes = default_mode_table()
    init = InitialConditions(x=traj.start, p_l=load_pressure,
                             p_b=(plant_prm or prm).cracking_pressure - 0.05e5,
                             pattern=modes.mode(MODE1).pattern)
    sim = RigSimulator(plant_prm or prm, sensors, modes, init, int(round(period * NS_PER_S)))
    n = int(round(traj.duration / period)) + 1
    t = np.arange(n) * period
    x_ref, x_true, x_meas, u = (np.empty(n) for _ in range(4))
    faults = 0
    s = sim.last_sample
    reset = getattr(controller, "reset", None)
    if reset is not None:
        reset()  # a new run on a reset rig: on the graph its clock restart resets the law (loop.py)
    for k in range(n):
        ref = traj.at(t[k])
        out = controller.update(s, ref)
        faults += bool(out.fault)
        x_ref[k], x_true[k], x_meas[k], u[k] = ref[0], sim.truth()[0], s.x, out.u
        if on_step is not None:
            on_step(k, sim)
        sim.command_pump(out.u)
        s = sim.step()
    return TrackingRun(traj.name, t, x_ref, x_true, x_meas=x_meas, u=u, faults=faults)
