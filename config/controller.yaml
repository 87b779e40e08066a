# Backstepping position controller (hyd_backstepping controller). The model terms f1, f2, g come
# from rig_model.yaml (model.*). Gains are live: `ros2 param set /backstepping_controller gains.k1 30.0`
# (`gains.rho1 1e-11` too: number text is taken as the number); `ros2 param dump` loads back.
# How these defaults were found, and their margins: README "Controller tuning". The loop timing
# and safe states (rate, stale samples, missing references) are in control_loop.yaml.
backstepping_controller:
  ros__parameters:
    gains:
      k1: 40.0        # 1/s, position error (x2d = x1d' - k1 e1); stable up to ~2x at kf = 150
      k2: 1.0e4       # 1/s, velocity error; of the order of Dv/m = 1.02e4 (rig.md §7)
      k3: 80.0        # 1/s, force error; Table 14's 1e-5 is too small with a held 1 ms output
      k4: 10.0        # 1/s, swashplate error (Table 14)
      k5: 100.0       # 1/s, swashplate rate error (Table 14)
      # Lyapunov weights: only the ratios beta_i = rho_i / rho_(i+1) enter the law (Table 14:
      # beta1..beta4 = 100, 10, 1e-15, 10)
      rho1: 1.0e-11
      rho2: 1.0e-13
      rho3: 1.0e-14
      rho4: 10.0
      rho5: 1.0
      # eq. (51) low-pass constants of the numerical derivatives x3d', x4d', x5d' [1/s]: a = k T;
      # the loop needs kf of at least ~2 k1 and ~k3; larger passes more pressure noise to u
      kf3: 150.0
      kf4: 150.0
      kf5: 150.0
    gain_ramp_s: 0.2          # s, a gain change ramps in over this time (no jump in u)
    observer:
      velocity_source: force  # force: v from the measured force balance, corrected by the encoder;
                              # derivative: eq. (50)-(51) on the encoder (the manual's way; ~1 mm errors)
      bandwidth: 20.0         # rad/s, position-correction pole of the motion observer
      bias_bandwidth: 20.0    # rad/s, velocity-bias pole (absorbs Dv / fc model error; 0 = none)
      derivative_k: 200.0     # 1/s, eq. (51) constant for the derivative velocity source
      alpha_noise: 5.0e-6     # m, z_act noise assumed by the pump observer
      input_noise: 0.2        # V, pump input uncertainty assumed by the pump observer
      p_b_source: measured    # measured (falls back to the model without a p_B sensor) | model
    friction:
      sign_source: reference  # the friction's smooth sign tanh(v / model.v_coulomb) follows the
                              # reference velocity (reference) or the estimated one (estimate)
    adaptation:               # online estimates of the force terms and K_Q (control/adaptation.py;
                              # README "Adaptation"); on/off and rates are live
      enabled: false
      rate_dv: 5.0e4          # s/m^2: times v^2 Dv's inverse time constant (8 /s at full speed)
      rate_fc: 3.0            # 1/s, sign-following Coulomb friction
      rate_f0: 3.0            # 1/s, lumped constant force
      rate_kq: 2.0            # 1/s, K_Q factor (at full flow)
      # projection bounds (physical): read-only
      dv_min: 1.0e6           # N*s/m (the model: 3.403e6)
      dv_max: 1.0e7
      fc_min: 0.0             # N (the model: 3596)
      fc_max: 1.5e4
      f0_min: -3.0e4          # N
      f0_max: 3.0e4
      kq_min: 0.5             # factor on model.KQ
      kq_max: 1.5
      rest_band_steps: 1.0    # frozen while the reference rests and |e| is within an encoder step
      dead_zone: 250.0        # N: a (low-passed) force residual within this does not move the estimates
      lumped_force: 0.0       # N, start of the lumped force beyond the model's (a saved file sets it)
      estimates_file: controller_estimates.yaml   # ~/save_estimates writes here
