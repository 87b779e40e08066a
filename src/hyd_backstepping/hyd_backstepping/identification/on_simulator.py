"""A relay sweep on the ROS-free simulated rig (hyd_plant_sim.simulator), one 1 ms step at a
time: what the identification node does over DDS, without ROS -- for tests and benchmarks."""
from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from hyd_msgs_util.valve_modes import default_mode_table
from hyd_plant_sim.rig_params import default_rig_params
from hyd_plant_sim.sensors import SensorConfig
from hyd_plant_sim.simulator import InitialConditions, RigSimulator

from hyd_backstepping.experiments.acceptance import LOAD_PRESSURE
from hyd_backstepping.identification.sweep import IdentificationSettings, RelaySweep

MAX_STEPS = 400_000
"""Steps (400 s of rig time) after which a sweep that has not ended is cut off."""


def run_sweep(settings: IdentificationSettings, x0: float = 0.25,
              on_step: Optional[Callable[[int, RelaySweep], None]] = None
              ) -> tuple[RelaySweep, np.ndarray, np.ndarray, np.ndarray]:
    """Run `settings`' sweep from rest at `x0` [m] under the 50 bar load in mode 1, realistic
    sensors; returns the sweep, and per step the time [s], the true position [m] and the
    command [V]. `on_step(k, sweep)` is called before each step (e.g. to abort it)."""
    prm, modes = default_rig_params(), default_mode_table()
    init = InitialConditions(x=x0, p_l=LOAD_PRESSURE, p_b=prm.cracking_pressure - 0.05e5,
                             pattern=modes.mode(1).pattern)
    sim = RigSimulator(prm, SensorConfig(), modes, init, 1_000_000)
    sweep = RelaySweep(settings)
    s, k = sim.last_sample, 0
    t_log, x_true, u_log = [], [], []
    while True:
        t = k * 1e-3
        u = sweep.update(t, s.x)
        t_log.append(t)
        x_true.append(sim.truth()[0])
        u_log.append(u)
        if not sweep.active or k > MAX_STEPS:
            break
        if on_step is not None:
            on_step(k, sweep)
        sim.command_pump(u)
        s = sim.step()
        k += 1
    return sweep, np.array(t_log), np.array(x_true), np.array(u_log)
