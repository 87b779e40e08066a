# Reference trajectories (hyd_backstepping reference node: parameters trajectory_file, trajectory).
# A trajectory starts at rest at `start` [m]; its segments run end to end, each from where the last
# one ended. Segment types (SI units):
#   hold:        {duration}
#   sine:        {amplitude, frequency, duration}     x = x0 + A (1 - cos(2 pi f t)), from rest at x0
#   smooth_step: {height, tau, duration}              step through four first-order lags of tau
#   poly7:       {distance, duration}                 seed 002's -20t^7+70t^6-84t^5+35t^4 move
# The first four are the controller's acceptance test set (shared/design/rig.md §5).
trajectories:
  sine-5mm-0.2Hz:          # x_d = 0.25 m - 5 mm cos(2 pi 0.2 Hz t), 15 s
    start: 0.245
    segments:
      - {type: sine, amplitude: 0.005, frequency: 0.2, duration: 15.0}
  sine-2mm-0.5Hz:          # x_d = 0.25 m - 2 mm cos(2 pi 0.5 Hz t), 10 s
    start: 0.248
    segments:
      - {type: sine, amplitude: 0.002, frequency: 0.5, duration: 10.0}
  poly-100mm-20s:          # 0.20 -> 0.30 m in 20 s, then 2 s hold
    start: 0.20
    segments:
      - {type: poly7, distance: 0.100, duration: 20.0}
      - {type: hold, duration: 2.0}
  poly-10mm-2s:            # 0.245 -> 0.255 m in 2 s, then 2 s hold
    start: 0.245
    segments:
      - {type: poly7, distance: 0.010, duration: 2.0}
      - {type: hold, duration: 2.0}
  step-5mm:                # a smoothed 5 mm step and back
    start: 0.25
    segments:
      - {type: smooth_step, height: 0.005, tau: 0.15, duration: 2.5}
      - {type: smooth_step, height: -0.005, tau: 0.15, duration: 2.5}
  demo-sequence:           # a little of everything
    start: 0.20
    segments:
      - {type: hold, duration: 0.5}
      - {type: poly7, distance: 0.05, duration: 10.0}
      - {type: sine, amplitude: 0.003, frequency: 0.25, duration: 8.0}
      - {type: smooth_step, height: -0.01, tau: 0.3, duration: 4.0}
      - {type: poly7, distance: -0.04, duration: 8.0}
      - {type: hold, duration: 1.0}
test_set: [sine-5mm-0.2Hz, sine-2mm-0.5Hz, poly-100mm-20s, poly-10mm-2s]
