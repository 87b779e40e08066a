"""What the rig's sensors make of the plant state: the measured sample, SI units.

- Position: absolute SSI encoder TR CE-65 (T9), 20 um steps. It reads the piston position plus a raw
  zero offset (its zero is not the cylinder's, Task 4); the published position subtracts the
  calibrated offset. x_raw = q * round((x + raw_offset) / q), x_c = x_raw - offset.
- Pressures p_A, p_B, p_L: 0-315 bar sensors read by a 16-bit +-10 V ADC (T11: 315 bar per unit):
  Gaussian noise of `pressure_noise_std`, then the ADC step 315 bar / 32768.
- Swashplate z_act (alpha): 17.72 mm per unit, Gaussian noise `alpha_noise_std`, ADC step.
The encoder step and offset, the converter's counts and the gains are the I/O bridge's too: the
nodes take them from config/sensors.yaml; the defaults below are the same values (T9, T11), for
the ROS-free core (a test holds them to the file).
- End switches: active within `end_switch_band` of each end.
Noise comes from a seeded numpy Generator, so a run repeats exactly for the same seed. Velocity is
not measured (the encoder gives position only). No rclpy import.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hyd_msgs_util.sample import MeasuredSample
from hyd_msgs_util.units import PA_PER_BAR, M_PER_MM

from .plant_model import PlantState


_NOISE_BLOCK = 4096  # draw noise in blocks: one numpy call per 4096 samples, not per sample


@dataclass(frozen=True, slots=True)
class SensorConfig:
    """Sensor model settings, SI. The nodes' values: config/sensors.yaml and plant_sim.yaml
    (`sensors.*`)."""

    encoder_step: float = 20.0e-6           # m
    encoder_raw_offset: float = 0.0         # m, what the raw encoder reads at x = 0
    encoder_offset: float = 0.0             # m, calibrated offset subtracted from the raw reading
    adc_counts_per_unit: int = 32768        # 16-bit converter over +-10 V = +-1 unit
    pressure_per_unit: float = 315.0 * PA_PER_BAR   # Pa per converter unit (T11)
    alpha_per_unit: float = 17.72 * M_PER_MM        # m per converter unit (T11)
    pressure_noise_std: float = 0.05e5      # Pa
    alpha_noise_std: float = 5.0e-6         # m
    adc_quantisation: bool = True
    measure_p_b: bool = True                # False: the sample omits p_B, as a rig without that sensor
    end_switch_band: float = 0.5e-3         # m
    stroke: float = 0.5                     # m
    seed: int = 1

    @classmethod
    def ideal(cls, stroke: float = 0.5) -> "SensorConfig":
        """Noise-free, unquantised sensors (for tests of the plant and the controller alone)."""
        return cls(encoder_step=0.0, pressure_noise_std=0.0, alpha_noise_std=0.0,
                   adc_quantisation=False, stroke=stroke)


class SensorModel:
    """Turns plant states into measured samples; holds the seeded noise stream."""

    def __init__(self, config: SensorConfig):
        self.config = config
        self.reseed(config.seed)

    def reseed(self, seed: int) -> None:
        """Restart the noise stream (a reset of the simulator repeats the same noise)."""
        self._rng = np.random.default_rng(seed)
        self._noise = np.empty((0, 4))
        self._i = 0

    def _next_noise(self) -> np.ndarray:
        if self._i >= len(self._noise):
            self._noise = self._rng.standard_normal((_NOISE_BLOCK, 4))
            self._i = 0
        row = self._noise[self._i]
        self._i += 1
        return row

    def measure(self, state: PlantState, stamp_ns: int) -> MeasuredSample:
        """The sample the rig's sensors would give for `state` at time `stamp_ns`."""
        c = self.config
        n_a, n_b, n_l, n_al = self._next_noise().tolist()
        raw = state.x + c.encoder_raw_offset
        if c.encoder_step > 0.0:
            raw = c.encoder_step * round(raw / c.encoder_step)
        counts = c.adc_counts_per_unit if c.adc_quantisation else 0
        p_a = _adc(state.p_a + c.pressure_noise_std * n_a, c.pressure_per_unit, counts)
        p_b = _adc(state.p_b + c.pressure_noise_std * n_b, c.pressure_per_unit, counts)
        p_l = _adc(state.p_l + c.pressure_noise_std * n_l, c.pressure_per_unit, counts)
        alpha = _adc(state.alpha + c.alpha_noise_std * n_al, c.alpha_per_unit, counts)
        return MeasuredSample(
            stamp_ns=stamp_ns, x=raw - c.encoder_offset, p_a=p_a,
            p_b=p_b if c.measure_p_b else None, p_l=p_l, alpha=alpha,
            end_left=state.x <= c.end_switch_band,
            end_right=state.x >= c.stroke - c.end_switch_band,
            x_raw=raw)


def _adc(value: float, per_unit: float, counts_per_unit: int) -> float:
    """Clip to the ADC's +-1 unit range and round to its step of 1/`counts_per_unit` unit
    (0: not rounded)."""
    unit = max(-1.0, min(1.0, value / per_unit))
    if counts_per_unit:
        unit = math.floor(unit * counts_per_unit + 0.5) / counts_per_unit
    return unit * per_unit
