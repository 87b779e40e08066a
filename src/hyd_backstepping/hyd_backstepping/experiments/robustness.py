"""The robustness table (issue 15, seed 002 §6's style): the test set on every plant variant of
plant_variants.VARIANTS, the controller on the nominal model, adaptation off and on, worst of
the noise seeds -- one batched simulation (batched_loop). SI units inside; the table in um.
No rclpy import.

Protocol. For every (variant, seed) a session runs the test set in order, each trajectory from
rest on a reset rig, on one controller, with adaptation off and on. With adaptation on the
session runs twice and the second is the figure: the estimates learnt in the first carry over,
as the node keeps them from one run to the next (the first session's figures are kept too,
"first run"). Without adaptation a second session would repeat the first exactly.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from hyd_plant_sim.rig_params import RigParams
from hyd_plant_sim.sensors import SensorConfig

from hyd_backstepping.control.adaptation import AdaptationSettings
from hyd_backstepping.control.backstepping import BacksteppingGains, ObserverSettings
from hyd_backstepping.experiments.batched_loop import BatchResult, Column, run_batched
from hyd_backstepping.experiments.plant_variants import ROBUSTNESS_SEEDS, VARIANTS, PlantVariant
from hyd_backstepping.reference.trajectories import Trajectory

ADAPTATION_LIMIT = 20e-6
"""m: issue 15's acceptance with adaptation on, per variant and trajectory (the 40 um encoder's
floor is half its step)."""
MODES = ("off", "on")
RESOLUTION = 1.0e-6
"""m: how much a max |e| figure moves under a perturbation that changes nothing physical -- the
20 um encoder's rounding makes it jumpy: estimates that moved 0.13 N (4e-5) on the nominal plant
changed a 10.4 um figure to 10.9 um. Adaptation counts as worse than none beyond this."""


@dataclass
class RobustnessTable:
    """max |e| [m], worst over the seeds: errors[mode][variant, trajectory]; `first` the
    adaptive controller's first runs."""

    variants: Sequence[PlantVariant]
    trajectories: Sequence[str]
    seeds: Sequence[int]
    errors: dict
    first: np.ndarray
    faults: int
    batch: BatchResult

    def limit(self, i: int) -> float:
        """The acceptance figure of variant i with adaptation on [m]: infinite for a variant whose
        floor (half an encoder step) reaches it -- the issue excepts the 40 um encoder."""
        return ADAPTATION_LIMIT if self.variants[i].floor < ADAPTATION_LIMIT else float("inf")

    def failures(self) -> list[str]:
        """What misses issue 15's acceptance: over the limit with adaptation on, or worse on than
        off by more than RESOLUTION."""
        out = []
        for i, v in enumerate(self.variants):
            for j, t in enumerate(self.trajectories):
                on, off = self.errors["on"][i, j], self.errors["off"][i, j]
                if on > self.limit(i):  # noqa: SIM102
                    out.append(f"{v.name} / {t}: {on * 1e6:.1f} um with adaptation (limit "
                               f"{self.limit(i) * 1e6:.0f} um)")
                if on > off + RESOLUTION:
                    out.append(f"{v.name} / {t}: {on * 1e6:.1f} um with adaptation, "
                               f"{off * 1e6:.1f} um without")
        return out

    def text(self) -> str:
        """The table as text (markdown), um."""
        short = [t.replace("-", " ") for t in self.trajectories]
        head = ("| variant | " + " | ".join(f"{t} off / on" for t in short)
                + " | worst off / on | first run on |")
        rule = "|" + "---|" * (len(short) + 3)
        lines = [head, rule]
        for i, v in enumerate(self.variants):
            off, on = self.errors["off"][i], self.errors["on"][i]
            cells = [f"{a * 1e6:.1f} / {b * 1e6:.1f}" for a, b in zip(off, on)]
            lines.append(f"| {v.name} | " + " | ".join(cells)
                         + f" | {off.max() * 1e6:.1f} / {on.max() * 1e6:.1f} | "
                         f"{self.first[i].max() * 1e6:.1f} |")
        return "\n".join(lines)

    def heat_map(self, path: Path) -> None:
        """The table as a PNG heat map: variants down, trajectories across, off and on side by
        side, colour on a log scale of max |e| [um], the figure in each cell."""
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.colors import LogNorm
        fig, axes = plt.subplots(1, 2, figsize=(12, 0.45 * len(self.variants) + 2.2), sharey=True)
        norm = LogNorm(vmin=3.0, vmax=100.0)
        for ax, mode in zip(axes, MODES):
            data = self.errors[mode] * 1e6
            im = ax.imshow(data, cmap="RdYlGn_r", norm=norm, aspect="auto")
            for (i, j), val in np.ndenumerate(data):
                over = val > self.limit(i) * 1e6
                ax.text(j, i, f"{val:.1f}", ha="center", va="center", fontsize=8,
                        fontweight="bold" if over else "normal")
            ax.set_xticks(range(len(self.trajectories)), self.trajectories, rotation=20, fontsize=8)
            ax.set_title(f"adaptation {mode}" + (" (second run)" if mode == "on" else ""))
        axes[0].set_yticks(range(len(self.variants)), [v.name for v in self.variants], fontsize=8)
        fig.colorbar(im, ax=axes, label="max |x - x_d| [um], worst of "
                     f"{len(self.seeds)} seeds", shrink=0.8)
        fig.suptitle("Robustness: test set on plant variants, controller on the nominal model")
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=90, bbox_inches="tight")
        plt.close(fig)


def robustness_columns(prm: RigParams, trajectories: Sequence[Trajectory],
                       adaptation: AdaptationSettings, variants: Sequence[PlantVariant] = VARIANTS,
                       seeds: Sequence[int] = ROBUSTNESS_SEEDS,
                       sensors: SensorConfig = SensorConfig()) -> list[Column]:
    """The batch's columns (sessions), in the order (variant, seed, mode)."""
    modes = (dataclasses.replace(adaptation, enabled=False), dataclasses.replace(adaptation, enabled=True))
    return [Column(tuple(trajectories), v.plant_params(prm), v.sensors(sensors, seed),
                   v.load_pressure, a)
            for v in variants for seed in seeds for a in modes]


def robustness_table(prm: RigParams, gains: BacksteppingGains, observer: ObserverSettings,
                     trajectories: Sequence[Trajectory], adaptation: AdaptationSettings,
                     variants: Sequence[PlantVariant] = VARIANTS,
                     seeds: Sequence[int] = ROBUSTNESS_SEEDS, sensors: SensorConfig = SensorConfig(),
                     progress: Optional[Callable[[str], None]] = None) -> RobustnessTable:
    """Run the table (module docstring) as one batch."""
    cols = robustness_columns(prm, trajectories, adaptation, variants, seeds, sensors)
    res = run_batched(cols, prm, gains, observer, passes=2, progress=progress)
    shape = (len(trajectories), len(variants), len(seeds), len(MODES))
    last, first = res.max_error[1].reshape(shape), res.max_error[0].reshape(shape)
    errors = {mode: last[:, :, :, m].max(axis=2).T for m, mode in enumerate(MODES)}
    return RobustnessTable(variants, [t.name for t in trajectories], list(seeds), errors,
                           first[:, :, :, 1].max(axis=2).T, int(res.faults.sum()), res)
