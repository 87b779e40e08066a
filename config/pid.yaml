# The PID baseline (hyd_backstepping pid_controller): gains, derivative filter, tuning source,
# The loop timing and safe states are control_loop.yaml's, shared with the backstepping controller.
pid_controller:
  ros__parameters:
    gains:
      kp: 54480.0         # V/m  (Z-N PID at 250 mm of the default identification, 0.6 R_crit)
      ti: 0.052           # s    (0.5 T_crit; 0 = no integral action)
      td: 0.013           # s    (0.125 T_crit)
    derivative_n: 10.0    # derivative filter time constant Td / N
    tuning:
      file: ""            # relay identification result (YAML); '' = use gains above
      kind: PID           # P, PI, PD or PID (seed 004 Table 2)
      position: 0.25      # m, take the gains identified nearest to here
