"""What a controller on the real rig can know of the state: estimates from measured samples only.

The encoder gives position in 20 um steps and nothing else; velocity and the swashplate rate must
be estimated. Three tools, all SI, all stepped once per sample period T:

- `DerivativeFilter` -- seed 000 eq. (50)-(51): backward difference (s_k - s_{k-1}) / T, then the
  first-order low-pass y_k = a d_k + (1 - a) y_{k-1} with a = k_f T. A larger k_f filters *less*
  (a = 1 passes the raw difference); the manual says the opposite (rig.md §7).
- `MotionObserver` -- position and velocity. Default ("force"): the piston's momentum equation
  m v' = F_HY - Dv v - F_fric - F_load has m/Dv ~ 0.1 ms, so over one 1 ms sample the velocity is
  set by the measured forces: v_F = (p_A A1 - p_B A2 - F_fric - p_L A1) / Dv, with the pressure
  sensors' noise (~0.07 mm/s for 0.05 bar) and no lag. The encoder corrects what the model gets
  wrong: x_hat integrates v_hat = v_F + b_hat, and the position residual drives x_hat and the
  velocity bias b_hat with a second-order observer whose two poles sit at `bandwidth` rad/s. The
  20 um quantisation is averaged out instead of differentiated. Alternative ("derivative"):
  v_hat from eq. (50)-(51) on the encoder position, x_hat = the encoder position.
- `PumpObserver` -- swashplate stroke alpha and its rate from the measured z_act and the commanded
  voltage, with the pump model alpha'' = p1 alpha + p2 alpha' - p1 kpu u (eq. 44e) discretised
  exactly for a held input and a steady-state Kalman gain.
- `chamber_b_pressure` -- p_B for a rig without a p_B sensor: the eq. (9) valve flow inverted for
  the outflow A2 v (mode 1), or the rest pressure below the valve's cracking point.
No rclpy import.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from hyd_plant_sim.hydraulics import pressure_for_valve_outflow
from hyd_plant_sim.plant_model import P_B_REST_DEFAULT_MARGIN
from hyd_plant_sim.rig_params import RigParams

from hyd_backstepping.control.adaptation import Estimates


class DerivativeFilter:
    """Eq. (50) backward difference followed by the eq. (51) low-pass, a = k_f * T (capped at 1)."""

    def __init__(self, k_f: float, period: float):
        self.period = period
        self.set_constant(k_f)
        self._prev: Optional[float] = None
        self.value = 0.0

    def set_constant(self, k_f: float) -> None:
        """Change k_f [1/s]; the filter's state is kept, so the output does not jump."""
        self.k_f = k_f
        self.a = min(max(k_f * self.period, 0.0), 1.0)

    def reset(self, s: Optional[float] = None) -> None:
        """Forget the history; the next input's derivative counts from `s` (or from itself)."""
        self._prev = s
        self.value = 0.0

    def update(self, s: float, periods: int = 1) -> float:
        """Filtered derivative of s [unit/s] after this sample, `periods` periods after the last
        one (samples lost in between: the difference spans them, the filter runs that many times
        with it, so a gap does not read as a jump)."""
        if self._prev is None:
            self._prev = s
            return self.value
        d = (s - self._prev) / (self.period * periods)
        self._prev = s
        keep = (1.0 - self.a) ** periods
        self.value = d + keep * (self.value - d)
        return self.value


def force_velocity(prm: RigParams, p_a: float, p_b: float, p_l: float, v_prev: float,
                   forces: Optional[Estimates] = None) -> float:
    """Velocity [m/s] the measured forces sustain in mode 1: (F_HY - F_fric - p_L A1) / Dv.

    `v_prev` is only needed for the sign of the friction in the coulomb model. `forces`: the
    adapted force terms (adaptation.py) in place of the model's Dv and fc; their sign-following
    friction takes its sign from `v_prev`."""
    if forces is not None:
        sigma = math.tanh(v_prev / prm.v_coulomb)
        return (p_a * prm.A1 - p_b * prm.A2 - forces.friction(sigma) - p_l * prm.A1) / forces.dv
    if prm.friction_model == "coulomb":
        fric = prm.fc * math.tanh(v_prev / prm.v_coulomb)
    else:
        fric = prm.fc
    return (p_a * prm.A1 - p_b * prm.A2 - fric - p_l * prm.A1) / prm.Dv


def chamber_b_pressure(prm: RigParams, v: float) -> float:
    """p_B [Pa] of chamber B draining A2 v through the valve (eq. 9 inverted), at rest or retracting
    just below the cracking pressure (the simulator's rest value)."""
    rest = prm.cracking_pressure - P_B_REST_DEFAULT_MARGIN
    if v <= 0.0:
        return rest
    return max(pressure_for_valve_outflow(prm.A2 * v, prm), rest)


VELOCITY_SOURCES = ("force", "derivative")


class MotionObserver:
    """Position and velocity estimate from encoder samples (see module docstring)."""

    def __init__(self, prm: RigParams, period: float, source: str = "force",
                 bandwidth: float = 20.0, bias_bandwidth: float = 20.0, derivative_k: float = 200.0):
        if source not in VELOCITY_SOURCES:
            raise ValueError(f"velocity source must be one of {VELOCITY_SOURCES}, got {source!r}")
        self.prm = prm
        self.period = period
        self.source = source
        self.set_bandwidth(bandwidth, bias_bandwidth)
        self.derivative = DerivativeFilter(derivative_k, period)
        self.reset()

    def set_bandwidth(self, bandwidth: float, bias_bandwidth: float) -> None:
        """Observer poles at z = exp(-bandwidth T) (position) and exp(-bias_bandwidth T) (velocity
        bias) [rad/s]. bias_bandwidth 0 trusts the force model's velocity fully (no bias learned).

        Error dynamics [x~, b~]' = [[1 - l1, T], [-l2, 1]] [x~, b~] have the characteristic
        polynomial z^2 - (2 - l1) z + 1 - l1 + T l2 = (z - p_x)(z - p_b)."""
        self.bandwidth, self.bias_bandwidth = bandwidth, bias_bandwidth
        p_x = math.exp(-bandwidth * self.period)
        p_b = math.exp(-bias_bandwidth * self.period)
        self.l1 = 2.0 - p_x - p_b
        self.l2 = (1.0 - p_x) * (1.0 - p_b) / self.period

    def reset(self) -> None:
        self.x: Optional[float] = None
        self.v = 0.0
        self.bias = 0.0
        self.derivative.reset()

    def update(self, x_meas: float, p_a: float, p_b: float, p_l: float,
               periods: int = 1, forces: Optional[Estimates] = None) -> tuple[float, float]:
        """(x_hat [m], v_hat [m/s]) after this sample, `periods` periods after the last one;
        `forces` as force_velocity takes them."""
        if self.source == "derivative":
            self.v = self.derivative.update(x_meas, periods)
            self.x = x_meas
            return self.x, self.v
        v_f = force_velocity(self.prm, p_a, p_b, p_l, self.v, forces)
        if self.x is None:
            self.x, self.v, self.bias = x_meas, v_f, 0.0
            return self.x, self.v
        # predict with the trapezoid of the last and the present velocity, then correct
        x_pred = self.x + 0.5 * self.period * periods * (self.v + v_f + self.bias)
        resid = x_meas - x_pred
        self.x = x_pred + self.l1 * resid
        self.bias += self.l2 * resid
        self.v = v_f + self.bias
        return self.x, self.v


class PumpObserver:
    """Swashplate stroke and rate from z_act and the commanded voltage (steady-state Kalman filter)."""

    def __init__(self, prm: RigParams, period: float, alpha_noise: float = 5e-6,
                 input_noise: float = 0.2):
        a = np.array([[0.0, 1.0], [prm.p1, prm.p2]])
        b = np.array([[0.0], [-prm.p1 * prm.kpu]])
        # exact zero-order-hold discretisation: expm of the augmented matrix [[A, B], [0, 0]] T
        aug = np.zeros((3, 3))
        aug[:2, :2], aug[:2, 2:] = a, b
        e = expm(aug * period)
        self.phi, self.gamma = e[:2, :2], e[:2, 2]
        c = np.array([[1.0, 0.0]])
        q = (b @ b.T) * input_noise ** 2 * period  # the input is uncertain by ~input_noise volts
        r = np.array([[alpha_noise ** 2]])
        p = solve_discrete_are(self.phi.T, c.T, q + 1e-24 * np.eye(2), r)
        self.gain = (p @ c.T / (c @ p @ c.T + r)[0, 0]).ravel()
        self.alpha_max = prm.alpha_max
        self.reset()

    def reset(self) -> None:
        self.state: Optional[np.ndarray] = None

    def update(self, alpha_meas: float, u_prev: float, periods: int = 1) -> tuple[float, float]:
        """(alpha_hat [m], alpha_dot_hat [m/s]) after this sample, `periods` periods after the
        last one; `u_prev` [V] was held since then."""
        if self.state is None:
            self.state = np.array([alpha_meas, 0.0])
        else:
            pred = self.state
            for _ in range(periods):
                pred = self.phi @ pred + self.gamma * u_prev
            self.state = pred + self.gain * (alpha_meas - pred[0])
        return float(self.state[0]), float(self.state[1])
