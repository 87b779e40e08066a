"""Parameters every node of the 1 kHz loop has: the loop rate and the real-time settings.

`rate_hz` is config/control_loop.yaml's (the loop timing every node that answers or forwards the
samples shares). The real-time settings (realtime.py does the raising, node_main calls it) are
config/realtime.yaml's, read-only -- as ros2_control's controller manager has `thread_priority`,
`lock_memory` and `cpu_affinity`. Observers (recorder, reference, evaluators, panels) have neither: they stay at
the normal priority.
"""
from __future__ import annotations

from .realtime import MAX_PRIORITY
from .ros_params import ParamDef

LOOP_CONFIG = "control_loop.yaml"
REALTIME_CONFIG = "realtime.yaml"
PRIORITY = "realtime.thread_priority"
LOCK_MEMORY = "realtime.lock_memory"
CPU_AFFINITY = "realtime.cpu_affinity"
PACED_LOCKSTEP = "realtime.paced_lockstep"

NICE_DEF = ParamDef("nice", "niceness of every thread of this process (negative: ahead of a "
                    "browser or other work on a contested CPU, never ahead of the loop's "
                    "SCHED_FIFO processes)", "", -20, 19, read_only=True, kind=int)
"""For the nodes beside the loop that it waits for or that guard it -- the reference node (the
controller waits for its points), the control desk (the jog's dead-man) -- see realtime.renice."""

RATE_DEF = ParamDef("rate_hz", "control rate (= sample rate)", "Hz", 10.0, 10000.0, read_only=True)

REALTIME_DEFS = (
    ParamDef(PRIORITY, "SCHED_FIFO priority of this loop process once it is up (0: normal "
             "scheduling, on any CPU)", "", 0, MAX_PRIORITY, read_only=True, kind=int),
    ParamDef(LOCK_MEMORY, "lock the process's memory (mlockall) once it is up", read_only=True,
             kind=bool),
    ParamDef(CPU_AFFINITY, "CPUs this loop process runs on once it is up (negative: counted from "
             "the last CPU, -1 = the last; list every CPU to leave it free)", read_only=True,
             kind=list, item=int),
    ParamDef(PACED_LOCKSTEP, "the graph runs in lockstep paced to real time (the simulator's "
             "lockstep_speed 1): keep the real-time scheduling on simulated time too",
             read_only=True, kind=bool),
)
