#!/usr/bin/env python3
"""Soak of the adaptation (issue 15): a 10-minute hold and a 10-minute repeated sine, with 0.1 bar
of pressure noise, on the ROS-free closed loop (closed_loop.run, the loop the graph runs); the
estimates must stay bounded and not drift.

    test/bench/run.sh soak_adaptation.py [--minutes 10] [--out log/soak_adaptation] [--short]

Each case runs on the nominal plant (the estimates must stay where the model puts them) and on a
plant with Dv and fc 30 % above the model (they must settle and stay). The estimates are sampled
every 0.1 s; printed per case: their range over the last half against the first, the drift
(last-minute mean minus the mean of the minute after the first), the tracking error per minute.
Writes soak_adaptation.png (the estimates over time) and exits 1 if, over the last half, an
estimate moves away from the plant's value by more than DRIFT_LIMIT of its scale (or ranges
wider than that on the nominal plant), or the error grows. --short: 5 s, not
judged (the script's machinery; settling takes minutes).
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from hyd_backstepping.control.backstepping import BacksteppingController
from hyd_backstepping.control.defaults import default_adaptation, default_settings
from hyd_backstepping.experiments.closed_loop import run
from hyd_backstepping.reference.trajectories import Hold, Sine, Trajectory
from hyd_plant_sim.rig_params import default_rig_params
from hyd_plant_sim.sensors import SensorConfig

DRIFT_LIMIT = 0.01
"""Over the last half of a soak, as a fraction of an estimate's scale (Dv: the model's; fc, f0:
the model's fc; kq: 1): the largest range of an estimate on the plant the model describes, and
the most its distance to the plant's own value may grow (an estimate still converging -- Dv and
fc separate slowly on a sine, where v and sign(v) look alike -- comes closer: that is no drift)."""


def soak(traj: Trajectory, plant, seconds: float):
    prm = default_rig_params()
    gains, obs = default_settings()
    c = BacksteppingController(prm, gains, 1e-3, obs, adaptation=default_adaptation(enabled=True))
    t, est = [], []

    def sample(k, sim):
        if k % 100 == 0:
            e = c.adapt.estimates
            t.append(k * 1e-3)
            est.append((e.dv, e.fc, e.f0, e.kq))
    r = run(traj, c, prm, SensorConfig(pressure_noise_std=0.1e5), plant_prm=plant, on_step=sample)
    minute = max(int(round(60.0 / 1e-3)), 1) if seconds >= 120 else max(int(len(r.t) // 10), 1)
    err = [float(np.abs(r.error[i:i + minute]).max()) for i in range(0, len(r.t) - 1, minute)]
    return np.array(t), np.array(est), err, c


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--out", type=Path, default=Path("log/soak_adaptation"))
    ap.add_argument("--short", action="store_true")
    args = ap.parse_args()
    seconds = 5.0 if args.short else args.minutes * 60.0
    prm = default_rig_params()
    cases = {"hold": Trajectory("hold", 0.25, [Hold(seconds)]),
             "sine": Trajectory("sine", 0.248, [Sine(0.002, 0.5, seconds)])}
    plants = {"nominal": prm, "Dv, fc +30 %": dataclasses.replace(prm, Dv=prm.Dv * 1.3, fc=prm.fc * 1.3)}
    # the plant's own values of (Dv, fc sign-following, f0 lumped, K_Q factor): constant friction
    truth = {name: np.array([p.Dv, 0.0, p.fc, 1.0]) for name, p in plants.items()}
    scale = np.array([prm.Dv, prm.fc, prm.fc, 1.0])
    bad = []
    curves = {}
    for cname, traj in cases.items():
        for pname, plant in plants.items():
            t, est, err, c = soak(traj, plant, seconds)
            half = len(t) // 2
            spread_last = np.ptp(est[half:], axis=0) / scale
            away_half = np.abs(est[half] - truth[pname]) / scale
            away_end = np.abs(est[-1] - truth[pname]) / scale
            curves[f"{cname}, {pname}"] = (t, est)
            print(f"{cname:4s} {pname:13s} {seconds / 60:.1f} min: estimates at the end Dv "
                  f"{est[-1, 0]:.4g} N s/m, fc {est[-1, 1]:.4g} N, f0 {est[-1, 2]:.4g} N, K_Q x "
                  f"{est[-1, 3]:.4f}; over the last half range/scale "
                  f"{' '.join(f'{x:.2e}' for x in spread_last)}; from the plant's values at half "
                  f"time {' '.join(f'{x:.2e}' for x in away_half)}, at the end "
                  f"{' '.join(f'{x:.2e}' for x in away_end)} (limit {DRIFT_LIMIT:g}); max |e| per "
                  f"{'minute' if seconds >= 120 else 'tenth'}: "
                  f"{' '.join(f'{e * 1e6:.1f}' for e in err)} um; updates {c.adapt.updates}")
            if args.short:
                continue   # 5 s: the machinery only; settling takes minutes (not judged)
            if np.any(away_end > away_half + DRIFT_LIMIT):
                bad.append(f"{cname}, {pname}: estimates moved away from the plant's values by "
                           f"{(away_end - away_half).max():.3g} of their scale over the last half")
            if pname == "nominal" and np.any(spread_last > DRIFT_LIMIT):
                bad.append(f"{cname}, {pname}: estimates ranged over {spread_last.max():.3g} of "
                           f"their scale over the last half")
            if len(err) > 3 and max(err[len(err) // 2:]) > 1.5 * max(err[1:len(err) // 2]) + 2e-6:
                bad.append(f"{cname}, {pname}: the error grew ({err})")
    args.out.mkdir(parents=True, exist_ok=True)
    plot(curves, scale, args.out / "soak_adaptation.png")
    print(f"plot: {args.out / 'soak_adaptation.png'}")
    for b in bad:
        print(f"soak_adaptation: FAILED: {b}")
    print("soak_adaptation: ok" if not bad else "soak_adaptation: bounds broken")
    return 1 if bad else 0


def plot(curves, scale, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    labels = ("Dv / model", "fc / model fc", "f0 / model fc", "K_Q factor")
    for name, (t, est) in curves.items():
        for i, ax in enumerate(axes):
            ax.plot(t / 60.0, est[:, i] / scale[i], lw=0.8, label=name)
    for ax, lab in zip(axes, labels):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t [min]")
    fig.suptitle("Adaptation soak: estimates over time (0.1 bar pressure noise)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
