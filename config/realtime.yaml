# Real-time scheduling of the processes that close the 1 kHz loop: the simulator (or the virtual
# rig and the I/O bridge), the selector, and the controller or what runs in its place (PID,
# relay identification, the composed process). Each raises itself -- all its threads -- to
# SCHED_FIFO on its CPU and locks its memory once it is up (hyd_msgs_util/realtime.py), as ros2_control's
# controller manager does; the recorder and evaluators stay at the normal priority, the reference
# node and the control desk at nice -10 (their `nice` parameter: ahead of a browser). Where the OS refuses (no root / CAP_SYS_NICE and no rtprio limit), the node
# says so once and runs on at the normal priority. Read-only; per node: a section named after it.
# A loop node in lockstep or on use_sim_time runs at the normal priority on any CPU whatever this
# says (node_main.paced_by_the_simulator): a lockstep loop has no real time to keep -- unless the
# lockstep is paced to real time (paced_lockstep).
/**:
  ros__parameters:
    realtime:
      thread_priority: 50   # SCHED_FIFO 1..99 (0: normal scheduling on any CPU); ros2_control's default
      lock_memory: true     # mlockall(MCL_CURRENT | MCL_FUTURE)
      cpu_affinity: [-1]    # the control chain (selector, controller) on the last CPU (negative:
                            # counted from the last); the rig's side on the one before (below)
      paced_lockstep: false # true (the graph launchers' --paced): in lockstep paced to real time
                            # the loop keeps this scheduling -- it has the real time's CPU to spend
# The rig's side -- the simulator (and the virtual rig, also node plant_sim) and the I/O bridge --
# on a core of its own: its work after it has sent a sample (the plant step, the batches) then runs
# beside the controller's, not before it. Each process stays on its core: across two cores the
# SCHED_FIFO threads were pushed from core to core at every wake-up (~1200 migrations a second
# per process, ~30 % more CPU). Measured here on a slow spell of this VM: all three on one core
# answered 5 % of the samples late or not at all (p99 3.0 ms from the sampling instant); the
# simulator on the other core: none (p99 1.25 ms), for 107 % instead of 93 % of a core in all.
plant_sim:
  ros__parameters:
    realtime:
      cpu_affinity: [-2]
io_bridge:
  ros__parameters:
    realtime:
      cpu_affinity: [-2]
