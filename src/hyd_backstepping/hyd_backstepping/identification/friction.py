"""Friction Dv and fc from constant-velocity stretches of a recorded bag (seed 000 task 5,
`hyd_bag friction`), on the sample arrays of one pass over it (bag_summary.sample_arrays). No
rclpy import; SI units."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from hyd_msgs_util.bag_reader import BagData, BagError, segments_of_stamps
from hyd_msgs_util.bag_summary import PERIOD_NS, sample_arrays
from hyd_msgs_util.units import S_PER_NS

@dataclass
class FrictionFit:
    dv: float                 # N s/m
    fc: float                 # N
    v: np.ndarray             # m/s, per constant-velocity window
    force: np.ndarray         # N, p_A A1 - p_B A2 - p_L A1 there
    rms: float                # N, residual

    def text(self) -> str:
        return (f"friction from {len(self.v)} constant-velocity windows, v = "
                f"{self.v.min() * 1e3:.2f} .. {self.v.max() * 1e3:.2f} mm/s: "
                f"Dv = {self.dv:.5g} N s/m, fc = {self.fc:.5g} N (residual RMS {self.rms:.3g} N)")

    def plot(self, path: Path) -> None:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7, 5))
        ax.plot(self.v * 1e3, self.force * 1e-3, "o", label="F = p_A A1 - p_B A2 - p_L A1")
        vv = np.linspace(0.0, self.v.max() * 1.05, 50)
        ax.plot(vv * 1e3, (self.dv * vv + self.fc) * 1e-3, "-",
                label=f"Dv v + fc: Dv = {self.dv:.4g} N s/m, fc = {self.fc:.4g} N")
        ax.set_xlabel("v [mm/s]")
        ax.set_ylabel("friction force [kN]")
        ax.grid(alpha=0.3)
        ax.legend(loc="best")
        fig.tight_layout()
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=90)
        plt.close(fig)


def friction_fit(data: BagData, a1: Optional[float] = None, a2: Optional[float] = None,
                 window: float = 0.1, min_duration: float = 0.3, min_speed: float = 0.5e-3,
                 tolerance: float = 0.01) -> FrictionFit:
    """Dv and fc by a first-order polynomial fit of friction force against velocity (seed 000
    task 5), from forward constant-velocity stretches: windows of `window` s whose velocity (a
    line through the positions) stays within `tolerance` of its neighbours' for `min_duration`."""
    if a1 is None or a2 is None:
        from hyd_plant_sim.rig_params import default_rig_params
        prm = default_rig_params()
        a1, a2 = prm.A1, prm.A2
    s = sample_arrays(data)
    if np.any(np.isnan(s.p_b)):
        raise BagError("friction needs p_B in the samples (this rig has no p_B sensor)")
    n_win = int(round(window / (PERIOD_NS * S_PER_NS)))
    need = max(1, int(round(min_duration / window)))
    vs, fs, counts = [], [], []
    for a, b in segments_of_stamps(s.stamp, PERIOD_NS):
        t = (s.stamp[a:b] - s.stamp[a]) * S_PER_NS
        force = s.p_a[a:b] * a1 - s.p_b[a:b] * a2 - s.p_l[a:b] * a1
        wins = []
        for k in range(0, len(t) - n_win, n_win):
            sl = slice(k, k + n_win)
            v = np.polyfit(t[sl], s.x[a:b][sl], 1)[0]
            wins.append((v, float(np.mean(force[sl]))))
        run: list = []
        for v, f in wins + [(math.nan, math.nan)]:
            if run and (not math.isfinite(v) or abs(v - run[0][0]) > tolerance * abs(run[0][0])):
                if len(run) >= need + 2 and run[0][0] > min_speed:
                    inner = run[1:-1]          # drop the edges: they may hold an acceleration
                    v_run = float(np.mean([w[0] for w in inner]))
                    f_run = float(np.mean([w[1] for w in inner]))
                    if vs and abs(v_run - vs[-1]) <= tolerance * abs(vs[-1]):
                        # the same plateau, interrupted (a window spoilt by a re-sent or
                        # reordered sample): one point, weighted by its windows
                        k = counts[-1]
                        vs[-1] = (vs[-1] * k + v_run * len(inner)) / (k + len(inner))
                        fs[-1] = (fs[-1] * k + f_run * len(inner)) / (k + len(inner))
                        counts[-1] = k + len(inner)
                    else:
                        vs.append(v_run)
                        fs.append(f_run)
                        counts.append(len(inner))
                run = []
            if math.isfinite(v):
                run.append((v, f))
    if len(vs) < 2:
        raise BagError(f"found {len(vs)} forward constant-velocity segment(s) of at least "
                       f"{min_duration:g} s: need two or more at different speeds")
    v, f = np.array(vs), np.array(fs)
    if np.ptp(v) < 0.1 * v.max():
        raise BagError("the constant-velocity segments are all at about the same speed: "
                       "need different speeds to separate Dv from fc")
    dv, fc = np.polyfit(v, f, 1)
    rms = float(np.sqrt(np.mean((np.polyval([dv, fc], v) - f) ** 2)))
    return FrictionFit(float(dv), float(fc), v, f, rms)
