# The rig's sensors: each fact that both the simulated rig (hyd_plant_sim simulator, also inside
# the virtual rig) and the I/O bridge use, once -- the encoder's step and its calibrated offset,
# the analogue inputs' converter and gains (seed 000 T9, T11). Shared (`/**`): read by the
# simulator, the virtual rig, the I/O bridge and the relay identification (the encoder step it
# fits the limit cycle to). Read-only but the offset, which /hyd/io/zero_encoder sets (Task 4).
# Former names (still accepted, with a warning): io_bridge `encoder_offset`,
# `io.encoder_m_per_count`, `io.adc_counts_per_unit`, `io.gains.pressure_bar_per_unit`,
# `io.gains.z_act_mm_per_unit`; relay_identification `io.encoder_m_per_count`.
/**:
  ros__parameters:
    sensors:
      encoder_step: 2.0e-5          # m per count, SSI encoder TR CE-65 (T9)
      encoder_offset: 0.1234        # m, raw encoder reading at x = 0, subtracted from it (Task 4)
      adc_counts_per_unit: 32768    # 16-bit converters: +-1 unit (+-10 V) = +-32768 counts (at most 32768:
                                    # +1 unit is written as the top code 32767; an input reading 32767
                                    # or -32768 is at full scale: unknown, NaN and an all-stop)
      pressure_bar_per_unit: 315.0  # p_A, p_L (and p_B where fitted), absolute (T11); must lie above the
                                    # 250 bar system limit (else an over-pressure could never be read)
      z_act_mm_per_unit: 17.72      # swashplate position z_act (T11)
