"""The rig's sensors over an array of rigs (issue 15's batched runs): sensors.SensorModel for
every column at once, each column its own SensorConfig (encoder step and offsets, converter,
noise, seed). The noise of column j is the stream SensorModel draws for its seed (blocks of
_NOISE_BLOCK rows), so a column reads what the one-by-one simulator reads. SI units; no rclpy
import.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .batched_plant import BatchState
from .sensors import _NOISE_BLOCK, SensorConfig


@dataclass
class BatchSample:
    """The measured sample over the columns (MeasuredSample's readings); p_ab is (p_A, p_B) as one
    (2, columns) array."""

    x: np.ndarray
    p_a: np.ndarray
    p_b: np.ndarray
    p_l: np.ndarray
    alpha: np.ndarray
    p_ab: np.ndarray


class BatchedSensors:
    """SensorModel over columns: each column its SensorConfig (encoder, noise, seed)."""

    def __init__(self, configs: Sequence[SensorConfig]):
        for c in configs:
            if not c.measure_p_b:
                raise ValueError("the batched sensors model a rig with a p_B sensor")
        self.configs = list(configs)
        f = lambda name: np.array([getattr(c, name) for c in configs], dtype=float)  # noqa: E731
        self.step_m, self.raw_offset, self.offset = f("encoder_step"), f("encoder_raw_offset"), f("encoder_offset")
        self.counts = np.array([c.adc_counts_per_unit if c.adc_quantisation else 0 for c in configs], float)
        self.p_unit, self.al_unit = f("pressure_per_unit"), f("alpha_per_unit")
        self.p_noise, self.al_noise = f("pressure_noise_std"), f("alpha_noise_std")
        self.quantised = self.step_m > 0.0
        self.safe_step = np.where(self.quantised, self.step_m, 1.0)
        self.per_unit = np.array((self.p_unit, self.p_unit, self.p_unit, self.al_unit))
        self.noise_std = np.array((self.p_noise, self.p_noise, self.p_noise, self.al_noise))
        self.all_quantised = bool((self.counts > 0).all())
        self.safe_counts = np.where(self.counts > 0, self.counts, 1.0)

    def noise(self, n_samples: int) -> np.ndarray:
        """Noise rows 0..n_samples-1 of each column's stream: array (n_samples, 4, columns)."""
        blocks = -(-n_samples // _NOISE_BLOCK)
        by_seed = {}
        out = np.empty((n_samples, 4, len(self.configs)))
        for j, c in enumerate(self.configs):
            if c.seed not in by_seed:
                rng = np.random.default_rng(c.seed)
                by_seed[c.seed] = rng.standard_normal((blocks * _NOISE_BLOCK, 4))[:n_samples]
            out[:, :, j] = by_seed[c.seed]
        return out

    def measure(self, s: BatchState, noise_row: np.ndarray) -> BatchSample:
        """SensorModel.measure for every column with its noise row (4, columns): the four analogue
        channels (p_A, p_B, p_L, alpha) as one (4, columns) array through the converter."""
        raw = s.x + self.raw_offset
        raw = np.where(self.quantised, self.safe_step * np.round(raw / self.safe_step), raw)
        value = np.array((s.p_a, s.p_b, s.p_l, s.alpha)) + self.noise_std * noise_row
        unit = np.minimum(np.maximum(value / self.per_unit, -1.0), 1.0)
        if self.all_quantised:
            unit = np.floor(unit * self.counts + 0.5) / self.counts
        else:
            unit = np.where(self.counts > 0, np.floor(unit * self.counts + 0.5) / self.safe_counts, unit)
        adc = unit * self.per_unit
        return BatchSample(raw - self.offset, adc[0], adc[1], adc[2], adc[3], adc[0:2])
