# Relay identification over the stroke (hyd_backstepping identification; seed 004 §7, rig.md §6).
# The encoder resolution it assumes is sensors.yaml's sensors.encoder_step.
relay_identification:
  ros__parameters:
    positions: [0.05, 0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40, 0.45]   # m, 9 over the stroke
    relay:
      amplitude: 10.0       # V, M: the full input -- the limit cycle is ~15 um per volt, and must
                            # stand well above the 20 um encoder step (rig.md §7)
      hysteresis: 0.0       # m, eps (R_crit then uses the describing-function correction)
    move:
      position_gain: 5000.0 # V/m, P controller that brings the piston to each set position
      timeout_s: 60.0       # s, to reach rest there (the full stroke takes ~40 s at full flow)
      profile: p            # p: the P controller at full flow (the fastest: 60.7 s for the
                            # sweep); smooth: a trapezoidal path within speed and acceleration,
                            # its speed fed forward (61.8 s at 12.5 mm/s, 0.2 m/s^2; README)
      speed: 0.0125         # m/s, the smooth path's cruise (full flow: 12.7 mm/s)
      acceleration: 0.2     # m/s^2, the smooth path's acceleration and deceleration
    rest:
      band: 5.0e-5          # m, |x - x_set| within this ...
      time_s: 0.3           # s, ... for this long = at rest; the mean command then is the relay bias
    band: 0.002             # m, the relay phase aborts beyond this from the set position
    detector:
      settle_cycles: 2      # cycles ignored after switch-on
      stable_cycles: 6      # consecutive cycles that must agree ...
      period_tolerance: 0.05     # ... in period (switches fall on the 1 ms grid: +-1 sample)
      amplitude_tolerance: 0.05  # ... and in amplitude (fundamental per cycle)
      max_cycles: 60        # no sustained oscillation by then: abort
      max_time_s: 10.0      # s of relay operation, likewise
      harmonics: 7          # harmonics of the waveform fitted to the encoder's level crossings
    damping_position_unit: 0.001   # m: eq. (7.3) is not dimensionless; R_crit enters it in V/mm
    stale_after_s: 0.1      # s, a sample older than this aborts a sweep
    output_dir: log/identification   # result.yaml and result.png
