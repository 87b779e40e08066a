"""The rig's hard limits (shared/design/rig.md §1, §4): what no parameter may widen.

Safety parameters (the selector's `safety.*`, the actuator edge's command-age limits) are bounded
by these in their declared ranges, so neither `ros2 param set` nor a params file can set them
wider. SI units.
"""
from __future__ import annotations

SYSTEM_PRESSURE_LIMIT_PA = 250e5
"""Pa: the system pressure limit (250 bar, §1). The selector trips above its `pressure_limit`,
which may be set lower, never higher; a pressure channel's full scale must lie above it (the
I/O bridge checks), or a reading could never show the trip."""

VALVE_VOLTAGE_MAX_V = 10.0
"""V: the pump valve's input range is +-10 V (seed 000 T11)."""

WATCHDOG_MAX_S = 0.2
"""s: the longest admissible controller-command watchdog and sample timeout. At the pump's
largest flow (12.7 mm/s of piston speed) the piston moves 2.5 mm in this time."""

WALL_WATCHDOG_MAX_S = 5.0
"""s of wall time: the longest admissible wall-clock watchdog (it guards a lockstep graph whose
simulated time stands still; 3 s is the configured value, 1 s tripped on a loaded CI machine)."""

MANUAL_SWITCH_LIMIT_MAX_V = 1.0
"""V: manual -> automatic is bumpless only if the two commands agree to within at most this
(10 % of the valve's range)."""

MANUAL_TIMEOUT_MAX_S = 1.0
"""s of wall time: the longest admissible dead-man time of the manual command."""
