#!/usr/bin/env python3
"""Benchmark of the batched robustness runs (issue 15). Prints figures; asserts nothing.

    test/bench/run.sh bench_robustness.py [--seeds 10] [--sample 6] [--short]

The robustness table's sessions (experiments/robustness.py: the test set per variant and seed,
adaptation off once and on twice) run as one batch; a sample of the same sessions runs one by one
(closed_loop.run on a BacksteppingController), half before the batch and half after it (this VM's
speed drifts). From the sample: the one-by-one time of a session off and on, hence of the whole
table; the ratio of that to the batch's time is the speed-up per run (target >= 20). The
sampled sessions' max |e| figures are compared with the batch's (target: equal to 0.1 um).
--short: two variants, one seed, one short trajectory (the script's machinery in seconds).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from hyd_msgs_util.config_files import config_path, load_yaml
from hyd_plant_sim.rig_params import default_rig_params

from hyd_backstepping.control.backstepping import BacksteppingController
from hyd_backstepping.control.defaults import default_adaptation, default_settings
from hyd_backstepping.experiments.closed_loop import run
from hyd_backstepping.experiments.plant_variants import VARIANTS
from hyd_backstepping.experiments.robustness import robustness_table
from hyd_backstepping.reference.trajectories import load_trajectory_file


def one_by_one(col, prm, gains, obs, passes: int) -> tuple[float, list[float]]:
    """(wall time [s], max |e| of the last pass per trajectory) of one session, one by one."""
    c = BacksteppingController(prm, gains, 1e-3, obs, adaptation=col.adaptation)
    t0 = time.perf_counter()
    for _ in range(passes):
        errs = [run(t, c, prm, col.sensors, load_pressure=col.load_pressure,
                    plant_prm=col.plant).max_error for t in col.trajectories]
    return time.perf_counter() - t0, errs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--sample", type=int, default=6, help="sessions run one by one")
    ap.add_argument("--short", action="store_true")
    args = ap.parse_args()
    prm = default_rig_params()
    gains, obs = default_settings()
    trajectories = load_trajectory_file(config_path("trajectories.yaml"))
    names = load_yaml(config_path("trajectories.yaml"))["test_set"]
    variants = VARIANTS
    if args.short:
        names, variants, args.seeds, args.sample = ["poly-10mm-2s"], VARIANTS[:2], 1, 2
    trajs = [trajectories[n] for n in names]
    adaptation = default_adaptation()
    from hyd_backstepping.experiments.robustness import robustness_columns
    cols = robustness_columns(prm, trajs, adaptation, variants, range(1, args.seeds + 1))
    # an even sample over the columns, off and on alike (columns alternate off, on)
    picks = sorted({int(round(x)) for x in np.linspace(0, len(cols) - 1, args.sample)})
    half = len(picks) // 2
    timed: dict[int, tuple[float, list[float]]] = {}
    for j in picks[:half]:
        timed[j] = one_by_one(cols[j], prm, gains, obs, 2 if cols[j].adaptation.enabled else 1)
    t0 = time.perf_counter()
    table = robustness_table(prm, gains, obs, trajs, adaptation, variants, range(1, args.seeds + 1))
    batch_s = time.perf_counter() - t0
    for j in picks[half:]:
        timed[j] = one_by_one(cols[j], prm, gains, obs, 2 if cols[j].adaptation.enabled else 1)
    res = table.batch
    diffs = [abs(a - b) for j, (_, errs) in timed.items() for a, b in zip(errs, res.max_error[-1, :, j])]
    per = {True: [], False: []}
    for j, (t, _) in timed.items():
        per[cols[j].adaptation.enabled].append(t)
    n_on = sum(c.adaptation.enabled for c in cols)
    n_off = len(cols) - n_on
    mean = {k: float(np.mean(v)) if v else float("nan") for k, v in per.items()}
    if not per[False] or not per[True]:  # a sample of one kind only: scale by the passes
        known = per[True] or per[False]
        base = float(np.mean(known)) / (2 if per[True] else 1)
        mean = {True: 2 * base, False: base}
    loop_s = n_off * mean[False] + n_on * mean[True]
    print(f"robustness batch: {len(cols)} sessions of {len(trajs)} trajectories ({len(variants)} "
          f"variants x {args.seeds} seeds x off/on), {res.steps} batched steps in {batch_s:.1f} s "
          f"({batch_s / res.steps * 1e6:.0f} us per step)")
    print(f"one by one (sample of {len(timed)}): a session off {mean[False]:.2f} s, on (twice) "
          f"{mean[True]:.2f} s -> the table {loop_s:.0f} s")
    print(f"speed-up per run, batched / one by one: {loop_s / batch_s:.1f}x (target >= 20)")
    print(f"batched vs one by one, max |e| of the sampled sessions: largest difference "
          f"{max(diffs) * 1e6:.2g} um over {len(diffs)} figures (target <= 0.1 um)")
    misses = table.failures()
    print(f"table: {len(misses)} misses of the acceptance" + "".join(f"\n  {m}" for m in misses))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
