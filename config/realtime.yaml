# Real-time scheduling of the processes that close the 1 kHz loop: the simulator (or the virtual
# rig and the I/O bridge), the selector, and the controller or what runs in its place (PID,
# relay identification, the composed process). Each raises itself -- all its threads -- to
# SCHED_FIFO and locks its memory once it is up (hyd_msgs_util/realtime.py), as ros2_control's
# controller manager does; the recorder, the reference node, evaluators and panels stay at the
# normal priority. Where the OS refuses (no root / CAP_SYS_NICE and no rtprio limit), the node
# says so once and runs on at the normal priority. Read-only; per node: a section named after it.
# Lockstep graphs run their loop at the normal priority (graph_spec.LOCKSTEP_LOOP_PARAMS).
/**:
  ros__parameters:
    realtime:
      thread_priority: 50   # SCHED_FIFO 1..99 (0: normal scheduling on any CPU); ros2_control's default
      lock_memory: true     # mlockall(MCL_CURRENT | MCL_FUTURE)
      cpu_affinity: [-1]    # all loop processes on the last CPU (negative: counted from the last);
                            # the loop is a chain with nothing to run in parallel, and across two
                            # cores FIFO threads migrate at every wake-up (~30 % more CPU here).
                            # The other core is left to the recorder, reference, desk, jobs ...
