# Reference trajectory node (hyd_backstepping reference).
reference:
  ros__parameters:
    trajectory_file: ""          # '' = config/trajectories.yaml (read-only)
    trajectory: sine-5mm-0.2Hz   # selected trajectory; set it live to select another
    autostart: false             # start the selected trajectory at the first sample (read-only)
    rate_hz: 1000.0              # Hz, control rate (read-only)
    lead_periods: 200            # the reference for stamp t is sent with the sample batch of t - 0.2 s:
                                 # a chunk may come up to ~0.15 s late without starving the controller (read-only)
    limits:
      max_acceleration: 0.1      # m/s^2, largest accepted reference acceleration
      speed_fraction: 1.0        # accepted speed: this fraction of K_Q alpha_max / A1 = 12.7 mm/s
      stroke_margin: 0.001       # m, keep the reference this far from both end stops
    nice: -10                    # every thread: ahead of a browser or other work on a contested CPU
                                 # (the controller waits for these points), behind the loop (read-only)
    start_tolerance: 0.0005      # m, a start needs the piston this close to the trajectory's start
