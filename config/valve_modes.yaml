# The five working modes (seed 000 Table 6) and the simulator's reading of their hydraulics
# (shared/design/rig.md §2). The selector takes mode -> pattern from here, the simulator
# pattern -> ports. Describe a real rig's plumbing here; no code change is needed.
#   pattern:   V0..V6, V0 first
#   port_a/b:  pump | tank | blocked   (what working-cylinder chamber A / B is connected to)
#   load_side: A (load chamber A pushes the piston back, F = -p_L A1) | B (ring side pulls it forward)
/**:
  ros__parameters:
    valve_modes:
      mode1: {name: working cylinder forward,  pattern: [1, 0, 0, 0, 0, 0, 1], port_a: pump,    port_b: tank,    load_side: A}
      mode2: {name: all stop,                  pattern: [0, 0, 0, 0, 0, 0, 1], port_a: blocked, port_b: blocked, load_side: A}
      mode3: {name: load cylinder forward,     pattern: [0, 0, 0, 1, 1, 0, 1], port_a: tank,    port_b: tank,    load_side: A}
      mode4: {name: working cylinder backward, pattern: [0, 1, 0, 0, 0, 0, 1], port_a: tank,    port_b: pump,    load_side: A}
      mode5: {name: load cylinder backward,    pattern: [0, 0, 1, 0, 1, 0, 1], port_a: tank,    port_b: tank,    load_side: B}
