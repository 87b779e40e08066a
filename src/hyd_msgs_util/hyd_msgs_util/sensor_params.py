"""The rig's sensor facts that the simulated rig and the I/O bridge share (config/sensors.yaml,
`/**` `sensors.*`): the encoder's step and calibrated offset, the analogue inputs' converter
counts and gains (seed 000 T9, T11). One definition here, declared by the simulator, the virtual
rig, the I/O bridge and the relay identification alike; the former names of the bridge's and the
identification's copies are aliases (ParamDef.aliases). SI inside; the gains are named with the
seed's units (bar, mm per converter unit) because that is how the rig's documents give them.
No rclpy import.
"""
from __future__ import annotations

from .ros_params import ParamDef

SENSORS_CONFIG = "sensors.yaml"

ENCODER_STEP = "sensors.encoder_step"
ENCODER_OFFSET = "sensors.encoder_offset"
ADC_COUNTS_PER_UNIT = "sensors.adc_counts_per_unit"
PRESSURE_BAR_PER_UNIT = "sensors.pressure_bar_per_unit"
Z_ACT_MM_PER_UNIT = "sensors.z_act_mm_per_unit"

_DEFS = {
    ENCODER_STEP: ParamDef(ENCODER_STEP, "encoder resolution: one count (T9)", "m", 1e-9, 1e-3,
                           read_only=True, aliases=("io.encoder_m_per_count",)),
    # rule 7 of issue 12: the nodes refuse a change while the rig runs (it moves x)
    ENCODER_OFFSET: ParamDef(ENCODER_OFFSET, "calibrated encoder offset: the raw reading at x = 0, "
                             "subtracted from it (Task 4; /hyd/io/zero_encoder sets it)", "m",
                             -10.0, 10.0, aliases=("encoder_offset",)),
    ADC_COUNTS_PER_UNIT: ParamDef(ADC_COUNTS_PER_UNIT, "converter counts per unit (+-10 V); at most "
                                  "32768: +-1 unit must fit a 16-bit signed register", "", 1,
                                  1 << 15, read_only=True, kind=int,
                                  aliases=("io.adc_counts_per_unit",)),
    PRESSURE_BAR_PER_UNIT: ParamDef(PRESSURE_BAR_PER_UNIT, "pressure input gain (T11), absolute",
                                    "bar/unit", 1.0, 1000.0, read_only=True,
                                    aliases=("io.gains.pressure_bar_per_unit",)),
    Z_ACT_MM_PER_UNIT: ParamDef(Z_ACT_MM_PER_UNIT, "z_act input gain (T11)", "mm/unit", 0.1, 100.0,
                                read_only=True, aliases=("io.gains.z_act_mm_per_unit",)),
}
SENSOR_PARAMETERS = tuple(_DEFS)


def sensor_param_defs(names: tuple[str, ...] = SENSOR_PARAMETERS) -> tuple[ParamDef, ...]:
    """The definitions of the shared sensor parameters `names` (default: all of them)."""
    unknown = [n for n in names if n not in _DEFS]
    if unknown:
        raise KeyError(f"no shared sensor parameter {unknown[0]!r} ({', '.join(_DEFS)})")
    return tuple(_DEFS[n] for n in names)
