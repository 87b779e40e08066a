"""The plant linearised at rest, and its phase crossover -- what the relay test's oscillation
frequency is to be compared with. No rclpy import; SI units.

At a rest state (x, p_L, a valve mode) the model's analytic Jacobian gives A (7x7: x, v, p_A,
p_B, p_L, alpha, alpha_dot), a central difference in u gives B, and C picks x. The loop the relay
closes samples x and holds u for one period T: the zero-order hold adds the phase lag omega T / 2
(its magnitude (sin(wT/2)/(wT/2)) is ~1 below 100 rad/s). The phase crossover omega_180 is where
arg G(j omega) - omega T / 2 = -pi; the ideal relay oscillates there (describing-function
approximation), a relay with hysteresis eps where the phase is -pi + asin(eps / A).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from hyd_msgs_util.valve_modes import default_mode_table

from .plant_model import IX
from .rig_params import RigParams
from .sensors import SensorConfig
from .simulator import InitialConditions, RigSimulator


@dataclass(frozen=True)
class LinearPlant:
    """dx/dt = A x + B u, y = C x, about a rest state (deviations, SI, u in V)."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray

    def response(self, omega: np.ndarray) -> np.ndarray:
        """G(j omega) from u [V] to x [m] (complex, per omega [rad/s])."""
        n = self.a.shape[0]
        out = np.empty(len(np.atleast_1d(omega)), complex)
        for i, w in enumerate(np.atleast_1d(omega)):
            out[i] = (self.c @ np.linalg.solve(1j * w * np.eye(n) - self.a, self.b)).item()
        return out


def linearise(prm: RigParams, x: float, p_l: float, mode: int = 1, du: float = 1e-3,
              p_b_margin: float = 0.05e5) -> LinearPlant:
    """The plant at rest at position x [m] under load pressure p_l [Pa] in valve mode `mode`, with
    p_B `p_b_margin` [Pa] below the check valve's cracking pressure (as the simulator starts)."""
    modes = default_mode_table()
    pattern = modes.mode(mode).pattern
    sim = RigSimulator(prm, SensorConfig.ideal(), modes,
                       InitialConditions(x=x, p_l=p_l, p_b=prm.cracking_pressure - p_b_margin,
                                         pattern=pattern), 1_000_000)
    plant = sim.plant
    y = np.array(plant.state_tuple())
    a = plant.jacobian(y, 0.0)
    b = (plant.derivatives(y, du) - plant.derivatives(y, -du)) / (2.0 * du)
    c = np.zeros(len(y))
    c[IX] = 1.0
    return LinearPlant(a, b.reshape(-1, 1), c.reshape(1, -1))


def loop_phase(plant: LinearPlant, omega: float, hold_period: float) -> float:
    """arg G(j omega) [rad], continuous (unwrapped from low frequency), minus the hold's omega T/2."""
    w = np.geomspace(1e-2, omega, 400)
    ph = np.unwrap(np.angle(plant.response(w)))
    return float(ph[-1]) - 0.5 * omega * hold_period


def phase_crossover(plant: LinearPlant, hold_period: float, target: float = -math.pi,
                    lo: float = 1.0, hi: float = 2000.0) -> float:
    """omega [rad/s] where the loop phase (plant + hold) is `target` (default -pi)."""
    return brentq(lambda w: loop_phase(plant, w, hold_period) - target, lo, hi, xtol=1e-6)
