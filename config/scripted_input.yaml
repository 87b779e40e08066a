# Open-loop driver (hyd_plant_sim scripted_input): the main job's scripted input for now.
scripted_input:
  ros__parameters:
    mode: 1                  # working cylinder forward (pump -> A, B -> tank)
    final_mode: 2            # all stop when the script ends
    load_pressure: 5.0e6     # Pa abs: the 50 bar test load
    segment_durations: [0.5, 3.0, 1.0, 2.0, 1.0, 2.0, 0.5]   # s
    segment_voltages:  [0.0, 5.0, 0.0, 10.0, 0.0, -5.0, 0.0]  # V
    print_period_s: 0.5
