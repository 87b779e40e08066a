"""The I/O bridge's parameters (node `io_bridge`): the map's `io.*` (modbus_params), the sensors'
shared `sensors.*` (hyd_msgs_util.sensor_params) and its own, from config/io_bridge.yaml,
sensors.yaml and realtime.yaml; the checks of a set of values and the link they
describe. No node here.
"""
from __future__ import annotations

from typing import Any, Mapping

from hyd_msgs_util import contract
from hyd_msgs_util.loop_params import REALTIME_CONFIG, REALTIME_DEFS
from hyd_msgs_util.ros_params import ParamDef
from hyd_msgs_util.sensor_params import SENSORS_CONFIG, sensor_param_defs

from .modbus_link import LinkConfig
from .modbus_params import io_param_defs
from .register_map import RegisterMap

NODE_NAME = contract.IO_BRIDGE_NODE
CONFIG_FILES = ("io_bridge.yaml", SENSORS_CONFIG, REALTIME_CONFIG)

PARAM_DEFS = (
    ParamDef("rate_hz", "poll rate (real time)", "Hz", 1.0, 5000.0, read_only=True),
    ParamDef("lockstep", "step the virtual rig one period per command", read_only=True, kind=bool),
    ParamDef("lockstep_resend_s", "lockstep: send an unanswered sample again after", "s", 0.01, 10.0),
    ParamDef("lockstep_timeout_s", "lockstep: a transaction not answered within this counts as "
             "lost (replaces io.modbus.timeout_s)", "s", 0.01, 60.0, read_only=True),
    ParamDef("stale_polls", "real time: polls with an unchanged step counter = stale", "", 2, 100000,
             kind=int),
    ParamDef("actuator_timeout_s", "real time: no valid pump command for this long -> 0 V and "
             "mode 2 written until the next one (a few selector watchdog periods)", "s", 0.01, 0.5,
             read_only=True),
    ParamDef("calibration_file", "YAML file for the encoder offset ('' = not stored)", kind=str),
    ParamDef("reconnect.min_s", "first reconnect delay", "s", 0.01, 60.0),
    ParamDef("reconnect.max_s", "longest reconnect delay", "s", 0.01, 600.0),
    *REALTIME_DEFS,
)


def param_defs() -> tuple[ParamDef, ...]:
    """Every parameter of the bridge: the register map's, the sensors' and the bridge's own."""
    return (*io_param_defs(), *sensor_param_defs(), *PARAM_DEFS)


def default_register_map() -> RegisterMap:
    """The register map the config files describe (io_bridge.yaml and the sensors' shared
    sensors.yaml), as a bridge started without overrides has it."""
    from hyd_msgs_util.config_files import read_defaults
    return RegisterMap.from_parameters(read_defaults(NODE_NAME, CONFIG_FILES))


def link_config(v: Mapping[str, Any]) -> LinkConfig:
    """The link as the parameters say now. Lockstep: the virtual rig does not move while an
    answer is late, so a slow answer (a loaded machine, a GC pause in the rig process) is no
    hazard -- a dead link is: `lockstep_timeout_s` replaces io.modbus.timeout_s."""
    return LinkConfig(v["io.modbus.host"], v["io.modbus.port"], v["io.modbus.device_id"],
                      v["lockstep_timeout_s"] if v["lockstep"] else v["io.modbus.timeout_s"],
                      v["reconnect.min_s"], v["reconnect.max_s"])


def values_problem(v: Mapping[str, Any]) -> str:
    """'' if the values are consistent, else why not."""
    if v["reconnect.max_s"] < v["reconnect.min_s"]:
        return "reconnect.max_s must not be below reconnect.min_s"
    return ""
