"""The rig's accuracy requirement: its one home, for the judges of a run (hyd_backstepping's
acceptance, plots, jobs) and for what shows it to an operator (the control desk's error band).
SI units. No rclpy import."""
from __future__ import annotations

TRACKING_REQUIREMENT_M = 100e-6
"""m: the position error must stay below 0.1 mm (seed 000 §5)."""
