"""What the rig's sensors make of the plant state: the measured sample, SI units.

- Position: absolute SSI encoder TR CE-65 (T9), 20 um steps. It reads the piston position plus a raw
  zero offset (its zero is not the cylinder's, Task 4); the published position subtracts the
  calibrated offset. x_raw = q * round((x + raw_offset) / q), x_c = x_raw - offset.
- Pressures p_A, p_B, p_L: 0-315 bar sensors read by a 16-bit +-10 V ADC (T11: 315 bar per unit):
  Gaussian noise of `pressure_noise_std`, then the ADC step 315 bar / 32768.
- Swashplate z_act (alpha): 17.72 mm per unit, Gaussian noise `alpha_noise_std`, ADC step.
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

ADC_COUNTS_PER_UNIT = 32768
"""DS1104 ADC: 16 bit over +-10 V = +-1 unit."""
PRESSURE_PER_UNIT = 315.0 * PA_PER_BAR
"""T11: 315 bar per unit."""
ALPHA_PER_UNIT = 17.72 * M_PER_MM
"""T11: 17.72 mm per unit."""

_NOISE_BLOCK = 4096  # draw noise in blocks: one numpy call per 4096 samples, not per sample


@dataclass(frozen=True, slots=True)
class SensorConfig:
    """Sensor model settings, SI. Defaults live in config/plant_sim.yaml (`sensors.*`)."""

    encoder_step: float = 20.0e-6           # m
    encoder_raw_offset: float = 0.0         # m, what the raw encoder reads at x = 0
    encoder_offset: float = 0.0             # m, calibrated offset subtracted from the raw reading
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
        p_a = _adc(state.p_a + c.pressure_noise_std * n_a, PRESSURE_PER_UNIT, c.adc_quantisation)
        p_b = _adc(state.p_b + c.pressure_noise_std * n_b, PRESSURE_PER_UNIT, c.adc_quantisation)
        p_l = _adc(state.p_l + c.pressure_noise_std * n_l, PRESSURE_PER_UNIT, c.adc_quantisation)
        alpha = _adc(state.alpha + c.alpha_noise_std * n_al, ALPHA_PER_UNIT, c.adc_quantisation)
        return MeasuredSample(
            stamp_ns=stamp_ns, x=raw - c.encoder_offset, p_a=p_a,
            p_b=p_b if c.measure_p_b else None, p_l=p_l, alpha=alpha,
            end_left=state.x <= c.end_switch_band,
            end_right=state.x >= c.stroke - c.end_switch_band,
            x_raw=raw)


def _adc(value: float, per_unit: float, quantise: bool) -> float:
    """Clip to the ADC's +-1 unit range and, if asked, round to its 16-bit step."""
    unit = max(-1.0, min(1.0, value / per_unit))
    if quantise:
        unit = math.floor(unit * ADC_COUNTS_PER_UNIT + 0.5) / ADC_COUNTS_PER_UNIT
    return unit * per_unit
