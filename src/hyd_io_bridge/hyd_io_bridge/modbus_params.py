"""ROS parameter definitions of the I/O map (`io.*`, config/io_bridge.yaml), read-only. The
inputs' converter and gains and the encoder are the sensors' (hyd_msgs_util.sensor_params,
config/sensors.yaml), shared with the simulated rig."""
from __future__ import annotations

from hyd_msgs_util.ros_params import ParamDef

from .register_map import VALVE_CHANNELS


def io_param_defs() -> list[ParamDef]:
    ro = dict(read_only=True)
    defs = [
        ParamDef("io.modbus.host", "Modbus TCP server address", kind=str, **ro),
        ParamDef("io.modbus.port", "Modbus TCP port", "", 1, 65535, kind=int, **ro),
        ParamDef("io.modbus.device_id", "Modbus device (unit) id", "", 0, 255, kind=int, **ro),
        ParamDef("io.modbus.timeout_s", "transaction timeout", "s", 0.001, 10.0, **ro),
        ParamDef("io.registers.inputs", "first input register", "", 0, 65000, kind=int, **ro),
        ParamDef("io.registers.outputs", "first output register", "", 0, 65000, kind=int, **ro),
        ParamDef("io.gains.control_unit_per_volt", "pump valve output gain (T11)", "unit/V", 1e-3,
                 10.0, **ro),
        ParamDef("io.gains.load_unit_per_bar", "desired load output gain (T11)", "unit/bar", 1e-5,
                 1.0, **ro),
        ParamDef("io.gains.pump_max_pressure_unit", "pump maximum pressure output (T11)", "unit",
                 -1.0, 1.0, **ro),
        ParamDef("io.has_p_b", "the rig has a p_B sensor", kind=bool, **ro),
    ]
    defs += [ParamDef(f"io.channels.{n}", f"IO channel of {n} (T5)", "", 0, 31, kind=int, **ro)
             for n in (*VALVE_CHANNELS, "end_left", "end_right")]
    return defs
