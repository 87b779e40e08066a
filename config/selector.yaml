# Working-mode selector (hyd_io_bridge selector): the only path to the actuators.
# Safety limits are read-only at run time (rig.md §4) and bounded by the rig's hard limits
# (hyd_msgs_util/rig_limits.py): a value beyond them here is refused at start-up with the reason.
# Start-up: idle in mode 2 at 0 V, not latched; nothing moves until a mode is requested.
selector:
  ros__parameters:
    safety:
      u_max: 10.0              # V, pump valve range; commands beyond are refused / trip
      watchdog_s: 0.05         # s, automatic operation: a controller command older than this trips
      sample_timeout_s: 0.1    # s, no sample for this long trips
      wall_watchdog_s: 3.0     # s of wall time: both watchdogs also when simulated time stands still
                               # (lockstep: a frozen graph; 1 s tripped on a loaded 2-core CI machine,
                               # where nothing moves while the graph waits)
      pressure_limit: 2.5e7    # Pa, 250 bar system limit (§1): any pressure above trips
      manual_switch_limit: 0.5 # V, manual -> automatic only if the two commands are this close (<= 1 V)
      manual_timeout_s: 0.3    # s of wall time, dead-man: a manual command must be repeated within
                               # this (a panel sends one every 0.1 s), else it falls to 0 V
    load_pressure: 5.0e6       # Pa abs, load pressure setpoint sent to the relief valve (50 bar)
    return:
      start_position: 0.01     # m, return to start runs mode 3 until the piston is here
      tolerance: 0.0005        # m
