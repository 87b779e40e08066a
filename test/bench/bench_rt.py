"""What the benchmarks share: the loop's real-time settings for their bare baselines, and the CPU
share of processes. A baseline must be scheduled as the thing it is compared with: the bare rclpy
processes raise themselves exactly as the loop's nodes do (config/realtime.yaml)."""
from __future__ import annotations

import os
from typing import Mapping, Sequence

from hyd_msgs_util.config_files import config_path, read_parameter_file
from hyd_msgs_util.loop_params import CPU_AFFINITY, LOCK_MEMORY, PRIORITY
from hyd_msgs_util.realtime import cpus_of, raise_to_realtime

_HZ = os.sysconf("SC_CLK_TCK")


def loop_settings(node: str = "") -> tuple[int, bool, list[int]]:
    """(priority, lock memory, CPU affinity) of the loop's node `node` (config/realtime.yaml; ''
    = the loop's default)."""
    v = read_parameter_file(config_path("realtime.yaml"), node or "bench")
    return int(v[PRIORITY]), bool(v[LOCK_MEMORY]), [int(c) for c in v[CPU_AFFINITY]]


def raise_like_the_loop(node: str = "") -> str:
    """This process scheduled as the loop's node `node` (plant_sim, selector, ...); the report."""
    return raise_to_realtime(*loop_settings(node)).text()


def raise_beside_the_loop() -> str:
    """This process at the loop's priority but on the CPUs the loop leaves free (a measuring
    probe: it must not take the loop's core, nor wait behind ordinary processes)."""
    prio, _, affinity = loop_settings()
    loop = set(cpus_of(affinity))   # the control chain's core (the rig's side has the other)
    others = [c for c in sorted(os.sched_getaffinity(0)) if c not in loop] or sorted(loop)
    return raise_to_realtime(prio, False, others).text()


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process `pid` so far [s] (Linux /proc)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _HZ


def cpu_shares(before: Mapping[str, float], after: Mapping[str, float], wall_s: float) -> dict:
    """Per process: the share of one core used between two cpu_seconds readings."""
    return {n: (after[n] - before[n]) / wall_s for n in before if n in after}


def shares_line(shares: Mapping[str, float], loop: Sequence[str] = ()) -> str:
    """'name 28 %, ...; total 95 % (the loop's core: 80 %)'."""
    total = sum(shares.values())
    text = ", ".join(f"{n} {v * 100:.0f} %" for n, v in shares.items())
    in_loop = sum(v for n, v in shares.items() if n in loop)
    return (f"{text}; total {total * 100:.0f} % of a core"
            + (f" (the loop's processes {in_loop * 100:.0f} %)" if loop else ""))
