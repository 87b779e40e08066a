# Simulator node (hyd_plant_sim simulator). Model constants: rig_model.yaml; valve modes:
# valve_modes.yaml; the sensors' shared facts: sensors.yaml. Ranges and meanings:
# `ros2 param describe /plant_sim <name>`.
plant_sim:
  ros__parameters:
    rate_hz: 1000.0          # sample rate = model step rate [Hz] (read-only)
    lockstep: false          # true: advance one period per pump command answering the last sample (read-only)
    lockstep_resend_s: 0.2   # lockstep: re-send the current sample if no answer came within this [s]
    lockstep_speed: 0.0      # lockstep: at most this many simulated s per wall s (1.0: paced to real
                             # time, as the desk's tests run it; 0: as fast as the graph answers) (read-only)
    substeps: 1              # integrator steps per period (read-only); 1 meets the accuracy target at 1 kHz
    actuator_timeout_s: 0.2  # s, real time: no valid pump command for this long (the selector gone) -> 0 V
                             # and mode 2 until the next one; 4 selector watchdog periods (read-only)
    publish_ground_truth: true   # also publish the true state on /hyd/sim/ground_truth (read-only)
    initial:                 # state after start and after each reset (changes apply at the next reset)
      x: 0.25                # m, piston at rest here
      p_l: 5.0e6             # Pa abs, load pressure (and its setpoint): the 50 bar test load
      p_b: 1.98e5            # Pa abs, chamber B at rest: just below the valve's 2.04 bar cracking pressure
      pattern: [0, 0, 0, 0, 0, 0, 0]   # valves at power-up: de-energised (in no mode: ports blocked)
    sensors:
      seed: 1                # noise stream seed: equal seeds give the same stream (read-only);
                             # over the graph a run takes it from wherever the stream is then
      # encoder step and calibrated offset, ADC counts and gains: config/sensors.yaml (shared)
      encoder_raw_offset: 0.1234   # m, what the simulated encoder reads at x = 0: the rig's truth, which
                                   # the calibration (sensors.encoder_offset) matches (read-only)
      pressure_noise_std: 5000.0   # Pa (0.05 bar) per pressure channel
      alpha_noise_std: 5.0e-6      # m, z_act channel noise
      adc_quantisation: true       # round analogue channels to the 16-bit ADC step (T11 gains)
      measure_p_b: true            # false: publish no p_B, as a rig without that sensor (read-only)
      end_switch_band: 5.0e-4      # m, end switches are active within this distance of each end
