"""The main job: the graph on the simulated rig, each node in its own process.

    ros2 run hyd_msgs_util main_job [--lockstep]

For now: the simulator driven open loop by the scripted input (config/scripted_input.yaml), which
prints what the rig does. Stops every process it started, also on Ctrl-C.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
from typing import Optional, Sequence

from .launcher import LaunchError, ProcessGroup, param_args


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lockstep", action="store_true",
                        help="simulator advances one period per command (faster than real time)")
    parser.add_argument("--timeout", type=float, default=120.0,
                        help="give up after this many seconds of wall time")
    opts = parser.parse_args(argv)

    # A SIGTERM to the launcher ends it like Ctrl-C, so its processes are stopped too.
    signal.signal(signal.SIGTERM, _interrupt)
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print(f"main job: simulated rig, open loop, {'lockstep' if opts.lockstep else 'real time'}; "
          f"ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0')}", flush=True)
    code = 0
    try:
        with ProcessGroup(env=env) as group:
            group.start("hyd_plant_sim", "simulator", param_args({"lockstep": opts.lockstep}))
            driver = group.start("hyd_plant_sim", "scripted_input")
            rc = driver.wait(opts.timeout)
            if rc is None:
                print(f"main job: the script did not finish within {opts.timeout:g} s", flush=True)
                code = 1
            elif rc != 0:
                print(f"main job: scripted input exited with code {rc}", flush=True)
                code = rc
    except LaunchError as exc:
        print(f"main job: {exc}", file=sys.stderr, flush=True)
        return 2
    except KeyboardInterrupt:
        print("main job: interrupted; all nodes stopped", flush=True)
        return 130
    print("main job: done" if code == 0 else "main job: FAILED", flush=True)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
