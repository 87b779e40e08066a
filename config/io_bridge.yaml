# The rig's I/O over Modbus TCP: register map, channels (seed 000 Table 5) and gains (Table 11).
# Shared (`/**`) by the I/O bridge (hyd_io_bridge io_bridge) and the virtual rig
# (hyd_io_bridge virtual_rig), so both sides read one map. Describe a real I/O module here.
/**:
  ros__parameters:
    io:
      modbus:
        host: 127.0.0.1
        port: 15020
        device_id: 1
        timeout_s: 0.2          # s, a transaction not answered within this counts as lost
      registers:                # holding registers; one FC23 per period: write outputs, read inputs
        inputs: 0               # step_hi, step_lo, encoder_hi, encoder_lo, p_A, p_L, z_act, p_B, DI lo, DI hi
        outputs: 16             # answer_hi, answer_lo, pump valve, desired load, pump max pressure, DO lo, DO hi
      channels:                 # IO channel numbers (Table 5): bit n of a DI/DO word is IOn
        V0: 1
        V1: 3
        V2: 5
        V3: 7
        V4: 9
        V5: 11
        V6: 13
        end_left: 12
        end_right: 21
      # the inputs' converter and gains, the encoder step and offset: config/sensors.yaml (shared)
      gains:                        # Table 11, outputs
        control_unit_per_volt: 0.1      # pump valve output
        load_unit_per_bar: 0.0031746031746031746   # desired load output: 1/315 per bar
        pump_max_pressure_unit: 1.0     # pump maximum pressure output, a constant
      has_p_b: true                 # the virtual rig has a p_B sensor; the manual's rig does not
io_bridge:
  ros__parameters:
    rate_hz: 1000.0           # Hz, poll rate in real time (read-only)
    lockstep: false           # step the virtual rig one period per command (read-only)
    lockstep_resend_s: 0.2    # s, lockstep: publish the current sample again if unanswered
    lockstep_timeout_s: 5.0   # s, lockstep: a transaction unanswered this long = link lost (read-only)
    stale_polls: 20           # real time: this many polls with an unchanged step counter = stale input
    actuator_timeout_s: 0.2   # s, real time: no valid pump command for this long (the selector gone) ->
                              # 0 V and mode 2 written until the next one; 4 selector watchdog periods (read-only)
    calibration_file: ""      # YAML file the encoder offset is stored in ('' = not stored)
    reconnect:
      min_s: 0.1              # s, first reconnect delay after a lost connection
      max_s: 2.0              # s, the delay doubles up to this
