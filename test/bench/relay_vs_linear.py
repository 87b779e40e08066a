"""Relay identification against the linearised plant, per position: the relay's oscillation
frequency 2 pi / T_crit and eq. (7.2)'s omega_crit against the phase crossover omega_180 of the
plant linearised at rest there (with the 1 ms sample-and-hold), and R_crit against 1/|G(j w180)|.

    test/bench/run.sh relay_vs_linear.py [result.yaml] [--plot log/relay_vs_linear.png] [--short]

Without a result file it runs the sweep on the simulator itself (no ROS, realistic sensors);
`--short`: at one position only (does it work).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import yaml

from hyd_backstepping.identification import result as result_file
from hyd_backstepping.identification.on_simulator import run_sweep
from hyd_backstepping.identification.sweep import IdentificationSettings
from hyd_plant_sim.linearisation import linearise, phase_crossover
from hyd_plant_sim.rig_params import default_rig_params


def sweep_here(positions=None) -> dict:
    t0 = time.process_time()
    settings = IdentificationSettings() if positions is None else IdentificationSettings(
        positions=tuple(positions))
    sweep, *_ = run_sweep(settings)
    print(f"(sweep run here: {sweep.rig_time:.1f} s rig time in {time.process_time() - t0:.1f} s CPU)")
    return result_file.to_dict(sweep.s, sweep.results, sweep.fits(), sweep.rig_time, sweep.state,
                               sweep.reason)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("result", nargs="?", help="an identification result.yaml")
    ap.add_argument("--plot", default="log/relay_vs_linear.png")
    ap.add_argument("--load", type=float, default=50e5, help="load pressure [Pa]")
    ap.add_argument("--short", action="store_true", help="the sweep at one position (250 mm)")
    opts = ap.parse_args()
    data = (yaml.safe_load(Path(opts.result).read_text()) if opts.result
            else sweep_here([0.25] if opts.short else None))
    prm = default_rig_params()
    rows = []
    print(f"{'x [mm]':>7} {'w180 lin':>9} {'2pi/T':>7} {'dev':>7} {'w_crit 7.2':>10} {'dev':>7} "
          f"{'R lin [V/m]':>12} {'R relay':>10} {'dev':>7} {'cycles':>6} {'A_osc um':>8}")
    for p in data["positions"]:
        lp = linearise(prm, p["position_m"], opts.load)
        w180 = phase_crossover(lp, 1e-3)
        r_lin = 1.0 / abs(lp.response(np.array([w180]))[0])
        rows.append((p["position_m"], w180, p["omega_osc_rad_s"], p["omega_crit_rad_s"], r_lin,
                     p["r_crit_v_per_m"]))
        print(f"{p['position_m'] * 1e3:7.0f} {w180:9.1f} {p['omega_osc_rad_s']:7.1f} "
              f"{(p['omega_osc_rad_s'] / w180 - 1) * 100:+6.1f}% {p['omega_crit_rad_s']:10.1f} "
              f"{(p['omega_crit_rad_s'] / w180 - 1) * 100:+6.1f}% {r_lin:12.4g} "
              f"{p['r_crit_v_per_m']:10.4g} {(p['r_crit_v_per_m'] / r_lin - 1) * 100:+6.1f}% "
              f"{p['cycles']:6d} {p['a_osc_m'] * 1e6:8.1f}")
    total_cycles = sum(p["cycles"] for p in data["positions"])
    print(f"sweep: {len(rows)} positions, {total_cycles} relay cycles, "
          f"{data['rig_time_s']:.1f} s rig time")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    a = np.array(rows)
    fig, ax = plt.subplots(figsize=(8, 5))
    ax.plot(a[:, 0] * 1e3, a[:, 1], "k-o", label="phase crossover, linearised plant + 1 ms hold")
    ax.plot(a[:, 0] * 1e3, a[:, 2], "s", label="relay: 2 pi / T_crit")
    ax.plot(a[:, 0] * 1e3, a[:, 3], "^", label="relay: omega_crit by eq. (7.2)")
    ax.set_xlabel("piston position x [mm]")
    ax.set_ylabel("rad/s")
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    ax.set_title("relay identification vs the linearised plant")
    fig.tight_layout()
    Path(opts.plot).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(opts.plot, dpi=90)
    print(f"plot: {opts.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
