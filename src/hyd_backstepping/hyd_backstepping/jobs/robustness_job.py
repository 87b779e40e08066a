"""The robustness job: the test set over the table of plant variants, adaptation off and on.

    ros2 run hyd_backstepping robustness_job [--out log/robustness] [--seeds 10] [--variants ...]

The controller runs on the nominal model (config/rig_model.yaml, controller.yaml with its
adaptation settings switched off and on); each variant changes the plant (experiments/
plant_variants.py). All runs go as one batched simulation (experiments/batched_loop.py), no ROS
graph: prints the table (max |x - x_d| per variant and trajectory, worst of the seeds) and what
misses issue 15's acceptance, writes OUT/robustness.md and the heat map OUT/robustness.png.
Exit status 1 if anything misses.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Optional, Sequence

from hyd_msgs_util.config_files import config_path, load_yaml
from hyd_plant_sim.rig_params import default_rig_params

from hyd_backstepping.control.defaults import default_adaptation, default_settings
from hyd_backstepping.experiments.plant_variants import ROBUSTNESS_SEEDS, VARIANTS
from hyd_backstepping.experiments.robustness import robustness_table
from hyd_backstepping.reference.trajectories import load_trajectory_file


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("log/robustness"), help="output directory")
    ap.add_argument("--seeds", type=int, default=len(ROBUSTNESS_SEEDS),
                    help="noise seeds per run (the table: the worst)")
    ap.add_argument("--variants", nargs="*", default=None,
                    help="variant names (default: all of plant_variants.VARIANTS)")
    ap.add_argument("--trajectories", nargs="*", default=None, help="default: the test set")
    args = ap.parse_args(argv)
    if args.seeds < 1:
        ap.error("--seeds must be at least 1")
    names = args.trajectories or load_yaml(config_path("trajectories.yaml"))["test_set"]
    all_traj = load_trajectory_file(config_path("trajectories.yaml"))
    unknown = [n for n in names if n not in all_traj]
    if unknown:
        ap.error(f"unknown trajectories {unknown}; known: {', '.join(all_traj)}")
    variants = VARIANTS
    if args.variants:
        by_name = {v.name: v for v in VARIANTS}
        missing = [n for n in args.variants if n not in by_name]
        if missing:
            ap.error(f"unknown variants {missing}; known: {', '.join(by_name)}")
        variants = tuple(by_name[n] for n in args.variants)
    prm = default_rig_params()
    gains, observer = default_settings()
    t0 = time.perf_counter()
    table = robustness_table(prm, gains, observer, [all_traj[n] for n in names], default_adaptation(),
                             variants, range(1, args.seeds + 1),
                             progress=lambda line: print(f"robustness job: {line}", flush=True))
    wall = time.perf_counter() - t0
    text = table.text()
    print(text)
    misses = table.failures()
    sessions = table.batch.max_error.shape[2]
    summary = (f"{sessions} sessions of {len(names)} trajectories ({len(variants)} variants x "
               f"{args.seeds} seeds x adaptation off/on; on: twice) in {wall:.1f} s, "
               f"{table.batch.steps} batched steps; 0 V faults: {table.faults}")
    print(f"robustness job: {summary}")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "robustness.md").write_text(text + "\n\n" + summary + "\n"
                                             + "".join(f"\nmisses: {m}" for m in misses) + "\n")
    table.heat_map(args.out / "robustness.png")
    print(f"robustness job: table in {args.out / 'robustness.md'}, heat map in "
          f"{args.out / 'robustness.png'}")
    for m in misses:
        print(f"robustness job: misses: {m}")
    return 1 if misses or table.faults else 0


if __name__ == "__main__":
    sys.exit(main())
