"""What a run on the rig is judged by, and under which load it runs."""
from hyd_msgs_util.tracking_requirement import TRACKING_REQUIREMENT_M

REQUIREMENT = TRACKING_REQUIREMENT_M  # m: position error below 0.1 mm (seed 000 §5)
LOAD_PRESSURE = 50e5  # Pa: the test load (rig.md §5)
"""The one home of the test load in code. A node started on its own takes its config default,
which is this value too (plant_sim.yaml initial.p_l, selector.yaml load_pressure,
scripted_input.yaml load_pressure): test_contract_and_config checks that they agree."""
