# The rig model in SI units: seed 000 eq. (21)-(22), Tables 1-2, read as shared/design/rig.md §1a.
# `/**` applies these to every node that declares `model.*` parameters: the simulator (the "true"
# plant) and the controllers (their model terms f1, f2, g). Give one node other values on its command
# line (e.g. -p model.Eo:=2.4e9) to study robustness. Units and ranges: hyd_plant_sim/rig_params.py.
/**:
  ros__parameters:
    model:
      m: 333.06            # kg, both moving masses (T1)
      Dv: 3.403e6          # N*s/m, viscous damping (T1: 34.03 "bar*m^2" per m/s)
      fc: 3596.0           # N, Coulomb friction (T1: 3.596 kN)
      friction_model: constant   # constant: fc subtracted as in eq. (21); coulomb: fc*tanh(v/v_coulomb)
      v_coulomb: 0.001     # m/s, smooth-sign scale for the coulomb model
      A1: 0.0314           # m^2, piston area (T1)
      A2: 0.016            # m^2, ring area (T1)
      V10: 0.0035          # m^3, chamber A volume at x = 0 (T1)
      V20: 0.00801         # m^3, chamber B volume at x = 0 (T1); only 10 mL left at full stroke
      kqb1: 61.275         # (L/min)^2/bar, eq. (9) in the manual's units (T1)
      kqb2: -63.478        # (L/min)^2, eq. (9): cracking at Po + 1.036 bar = 2.04 bar abs (T1)
      Po: 1.0e5            # Pa, atmospheric / tank pressure (T1: 1 bar)
      KQ: 0.0235           # m^3/s per m of control-cylinder stroke (T1): 10 V -> 4.0e-4 m^3/s = 24 L/min
      Eo: 1.6e9            # Pa, bulk modulus of oil (T1: 1.6e4 bar)
      kair: 0.005          # entrained air ratio in eq. (7) (T1)
      p1: -44444.0         # 1/s^2, pump model, eq. (44e) sign convention (T2)
      p2: -333.3333        # 1/s, pump model (T2)
      kpu: 0.0017          # m/V, control-cylinder stroke per volt (T2)
      alpha_max: 0.017     # m, stroke limit = kpu * 10 V (T7: 17.72 mm control cylinder stroke)
      u_max: 10.0          # V, pump valve input range +-10 V (T11: control output 1/10 per volt)
      stroke: 0.5          # m, cylinder stroke (T8)
      p_relief: 2.5e7      # Pa, system pressure limit 250 bar (§1)
      k_relief: 8.0e-10    # m^3/(s*Pa): full pump flow passes 5 bar above p_relief (simulator's choice)
      k_suction: 2.0e-9    # m^3/(s*Pa): anti-cavitation check from tank (simulator's choice)
      p_floor: 5000.0      # Pa abs, vapour-pressure floor of the chamber pressures (simulator's choice)
      tau_load: 0.02       # s, load pressure following its setpoint through the DBE relief valve (simulator's choice)
