"""The plant variants of the robustness runs (issue 15, in the style of seed 002 §6): how a real
rig may differ from the model the controller is built on. SI units; no rclpy import.

Each variant changes the plant's constants (`plant`: RigParams field -> factor, or a value for a
text field), the test load [Pa] or the encoder step [m]; the controller keeps the nominal model.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Mapping, Optional

from hyd_plant_sim.rig_params import RigParams
from hyd_plant_sim.sensors import SensorConfig

from hyd_backstepping.experiments.acceptance import LOAD_PRESSURE

ROBUSTNESS_NOISE = 0.1e5
"""Pa: the pressure sensors' noise in the robustness runs (twice sensors.yaml's 0.05 bar)."""
ROBUSTNESS_SEEDS = tuple(range(1, 11))
"""The noise seeds each variant runs with; the table gives the worst (the issue measured the
worst of three; ten cost the batch little: see bench_robustness)."""


@dataclass(frozen=True)
class PlantVariant:
    """One row of the table: `plant` scales (float) or sets (str) RigParams fields."""

    name: str
    plant: Mapping[str, Any] = field(default_factory=dict)
    load_pressure: float = LOAD_PRESSURE
    encoder_step: Optional[float] = None

    def plant_params(self, nominal: RigParams) -> RigParams:
        """The plant's constants for this variant."""
        changes = {k: (v if isinstance(v, str) else getattr(nominal, k) * v)
                   for k, v in self.plant.items()}
        return dataclasses.replace(nominal, **changes).check()

    def sensors(self, base: SensorConfig, seed: int) -> SensorConfig:
        """The realistic sensors of the runs (base), with this variant's encoder and `seed`."""
        s = dataclasses.replace(base, seed=seed, pressure_noise_std=ROBUSTNESS_NOISE)
        if self.encoder_step is not None:
            s = dataclasses.replace(s, encoder_step=self.encoder_step)
        return s

    @property
    def floor(self) -> float:
        """The error no controller can beat [m]: half an encoder step (0 for the nominal
        encoder, whose half step is below the acceptance figure)."""
        return 0.5 * self.encoder_step if self.encoder_step is not None else 0.0


VARIANTS: tuple[PlantVariant, ...] = (
    PlantVariant("nominal"),
    PlantVariant("Eo -50 %", {"Eo": 0.5}),
    PlantVariant("Eo +50 %", {"Eo": 1.5}),
    PlantVariant("Dv -30 %", {"Dv": 0.7}),
    PlantVariant("Dv +30 %", {"Dv": 1.3}),
    PlantVariant("fc -30 %", {"fc": 0.7}),
    PlantVariant("fc +30 %", {"fc": 1.3}),
    PlantVariant("Dv, fc +30 %", {"Dv": 1.3, "fc": 1.3}),
    PlantVariant("tanh Coulomb", {"friction_model": "coulomb"}),
    PlantVariant("K_Q -10 %", {"KQ": 0.9}),
    PlantVariant("air x3", {"kair": 3.0}),
    PlantVariant("load 20 bar", load_pressure=20e5),
    PlantVariant("load 150 bar", load_pressure=150e5),
    PlantVariant("encoder 40 um", encoder_step=40e-6),
)
"""The table the robustness job runs (issue 15's list, plus Dv and fc +30 % together)."""
