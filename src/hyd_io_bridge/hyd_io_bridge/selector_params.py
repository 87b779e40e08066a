"""The selector node's parameters: the safety limits, bounded by what the rig allows
(hyd_msgs_util.rig_limits, rig.md §4) and read-only at run time, and the rest. No rclpy import."""
from __future__ import annotations

from typing import Any, Mapping

from hyd_msgs_util import rig_limits
from hyd_msgs_util.loop_params import RATE_DEF, REALTIME_DEFS
from hyd_msgs_util.ros_params import ParamDef

from .selector import SafetyLimits

# The safety limits' ranges are the rig's (rig_limits, rig.md §4): neither a params file nor an
# override can set them wider, and they are read-only at run time.
PARAM_DEFS = (
    ParamDef("safety.u_max", "pump valve range", "V", 0.1, rig_limits.VALVE_VOLTAGE_MAX_V,
             read_only=True),
    ParamDef("safety.watchdog_s", "controller command older than this trips (modes 1, 4)", "s",
             1e-3, rig_limits.WATCHDOG_MAX_S, read_only=True),
    ParamDef("safety.sample_timeout_s", "no sample for this long trips", "s", 1e-3,
             rig_limits.WATCHDOG_MAX_S, read_only=True),
    ParamDef("safety.wall_watchdog_s", "the watchdogs in wall time (simulated time may stop)", "s",
             0.01, rig_limits.WALL_WATCHDOG_MAX_S, read_only=True),
    ParamDef("safety.pressure_limit", "system pressure limit: any pressure above trips", "Pa",
             1e5, rig_limits.SYSTEM_PRESSURE_LIMIT_PA, read_only=True),
    ParamDef("safety.manual_switch_limit", "manual -> automatic only within this difference", "V",
             0.0, rig_limits.MANUAL_SWITCH_LIMIT_MAX_V, read_only=True),
    ParamDef("safety.manual_timeout_s", "dead-man: a manual command not repeated within this "
             "falls to 0 V", "s", 0.05, rig_limits.MANUAL_TIMEOUT_MAX_S, read_only=True),
    ParamDef("load_pressure", "load pressure setpoint", "Pa", 0.0, rig_limits.SYSTEM_PRESSURE_LIMIT_PA),
    ParamDef("return.start_position", "return to start stops here", "m", 0.0, 0.5),
    ParamDef("return.tolerance", "return to start tolerance", "m", 1e-6, 0.01),
    RATE_DEF,   # the batches of the actuator commands follow the loop's period
    *REALTIME_DEFS,
)


def limits_from(values: Mapping[str, Any]) -> SafetyLimits:
    """The selector's safety limits from its parameters (`safety.*`)."""
    return SafetyLimits(**{name: values[f"safety.{name}"] for name in (
        "u_max", "watchdog_s", "sample_timeout_s", "wall_watchdog_s", "pressure_limit",
        "manual_switch_limit", "manual_timeout_s")})
