"""The simulated rig's parameters (node `plant_sim`), shared by the simulator node and the virtual
rig: their definitions, the checks of a set of values, and the RigSimulator they make.

All parameters: config/plant_sim.yaml, rig_model.yaml, valve_modes.yaml, realtime.yaml, sensors.yaml. The
definitions come through hyd_msgs_util.ros_params.ParamDef; the functions here take plain
mappings of values (no node).
"""
from __future__ import annotations

from typing import Any, Mapping

from hyd_msgs_util import contract
from hyd_msgs_util.loop_params import REALTIME_CONFIG, REALTIME_DEFS
from hyd_msgs_util.ros_params import ParamDef
from hyd_msgs_util.selector_state import SelectorState, rig_may_be_moved
from hyd_msgs_util.sensor_params import (ADC_COUNTS_PER_UNIT, ENCODER_OFFSET, ENCODER_STEP,
                                         PRESSURE_BAR_PER_UNIT, SENSORS_CONFIG, Z_ACT_MM_PER_UNIT,
                                         sensor_param_defs)
from hyd_msgs_util.units import M_PER_MM, NS_PER_S, PA_PER_BAR
from hyd_msgs_util.valve_mode_params import valve_mode_param_defs
from hyd_msgs_util.valve_modes import N_VALVES, ValveModeError, table_from_parameters, validate_pattern

from .model_params import model_param_defs
from .rig_params import RigParamsError, from_mapping
from .sensors import SensorConfig
from .simulator import InitialConditions, RigSimulator

NODE_NAME = contract.SIMULATOR_NODE
CONFIG_FILES = ("rig_model.yaml", "valve_modes.yaml", REALTIME_CONFIG, SENSORS_CONFIG, "plant_sim.yaml")
MOVES_THE_RIG = ("initial.x", ENCODER_OFFSET)
"""Parameters whose change moves the piston in the controller's eyes: written only while the
selector holds the rig (rule 7 of issue 12; the reset is guarded the same way)."""

SIM_PARAM_DEFS: tuple[ParamDef, ...] = (
    ParamDef("rate_hz", "sample and model step rate", "Hz", 10.0, 10000.0, read_only=True),
    ParamDef("lockstep", "advance one period per pump command answering the last sample",
             read_only=True, kind=bool),
    ParamDef("lockstep_resend_s", "lockstep: re-send the current sample after this long unanswered",
             "s", 0.01, 10.0),
    ParamDef("lockstep_speed", "lockstep: at most this many simulated seconds per wall second "
             "(1: paced to real time; 0: as fast as the graph answers)", "", 0.0, 100.0,
             read_only=True),
    ParamDef("substeps", "integrator steps per period", "", 1, 100, read_only=True, kind=int),
    ParamDef("actuator_timeout_s", "real time: no valid pump command for this long -> 0 V and "
             "mode 2 until the next one (a few selector watchdog periods)", "s", 0.01, 0.5,
             read_only=True),
    ParamDef("publish_ground_truth", "also publish the true state on /hyd/sim/ground_truth",
             read_only=True, kind=bool),
    *REALTIME_DEFS,
    ParamDef("initial.x", "initial piston position (at rest); applies at the next reset", "m", 0.0, 5.0),
    ParamDef("initial.p_l", "initial load pressure and setpoint; applies at the next reset",
             "Pa", 0.0, 315.0 * PA_PER_BAR),
    ParamDef("initial.p_b", "initial chamber B pressure (at most the valve cracking pressure)",
             "Pa", 1.0, 50.0 * PA_PER_BAR),
    ParamDef("initial.pattern", "valve pattern V0..V6 at start and after reset", kind=list,
             length=N_VALVES),
    ParamDef("sensors.seed", "noise stream seed (equal seeds repeat a run)", "", 0, 2**31 - 1,
             read_only=True, kind=int),
    *sensor_param_defs(),   # config/sensors.yaml, shared with the I/O bridge
    ParamDef("sensors.encoder_raw_offset", "raw encoder reading at x = 0 (the rig's true offset)",
             "m", -10.0, 10.0, read_only=True),
    ParamDef("sensors.pressure_noise_std", "pressure sensor noise (standard deviation)", "Pa",
             0.0, 10.0 * PA_PER_BAR),
    ParamDef("sensors.alpha_noise_std", "z_act sensor noise (standard deviation)", "m", 0.0, 1.0e-3),
    ParamDef("sensors.adc_quantisation", "round analogue channels to the 16-bit ADC step", kind=bool),
    ParamDef("sensors.measure_p_b", "publish p_B (false: as a rig without that sensor)",
             read_only=True, kind=bool),
    ParamDef("sensors.end_switch_band", "end switches are active within this distance of an end",
             "m", 0.0, 0.05),
)


def param_defs() -> tuple[ParamDef, ...]:
    """Every parameter of the simulated rig: model, valve modes, simulator."""
    return (*model_param_defs(), *valve_mode_param_defs(), *SIM_PARAM_DEFS)


def sensor_config(values: Mapping[str, Any], stroke: float) -> SensorConfig:
    """The sensor model's configuration from the `sensors.*` values; `stroke` [m]."""
    return SensorConfig(
        encoder_step=values[ENCODER_STEP],
        encoder_raw_offset=values["sensors.encoder_raw_offset"],
        encoder_offset=values[ENCODER_OFFSET],
        adc_counts_per_unit=values[ADC_COUNTS_PER_UNIT],
        pressure_per_unit=values[PRESSURE_BAR_PER_UNIT] * PA_PER_BAR,
        alpha_per_unit=values[Z_ACT_MM_PER_UNIT] * M_PER_MM,
        pressure_noise_std=values["sensors.pressure_noise_std"],
        alpha_noise_std=values["sensors.alpha_noise_std"],
        adc_quantisation=values["sensors.adc_quantisation"],
        measure_p_b=values["sensors.measure_p_b"],
        end_switch_band=values["sensors.end_switch_band"],
        stroke=stroke, seed=values["sensors.seed"])


def initial_conditions(values: Mapping[str, Any]) -> InitialConditions:
    """The initial conditions from the `initial.*` values (SI)."""
    return InitialConditions(x=values["initial.x"], p_l=values["initial.p_l"],
                             p_b=values["initial.p_b"], pattern=tuple(values["initial.pattern"]))


def period_ns(values: Mapping[str, Any]) -> int:
    """The sample period [ns] of `rate_hz`."""
    return int(round(NS_PER_S / values["rate_hz"]))


def make_simulator(values: Mapping[str, Any]) -> RigSimulator:
    """The RigSimulator the values describe (stamps from 0; the caller resets it to its origin)."""
    prm = from_mapping(values)
    return RigSimulator(prm, sensor_config(values, prm.stroke), table_from_parameters(values),
                        initial_conditions(values), period_ns(values), values["substeps"])


def values_problem(v: Mapping[str, Any]) -> str:
    """'' if the values make a consistent rig, else why not (the model, the mode table, the
    initial state within the stroke and chamber B at rest)."""
    try:
        prm = from_mapping(v)
        table_from_parameters(v)
    except (RigParamsError, ValveModeError) as exc:
        return str(exc)
    if not 0.0 <= v["initial.x"] <= prm.stroke:
        return f"initial.x = {v['initial.x']} m is outside the stroke [0, {prm.stroke}] m"
    if v["initial.p_b"] > prm.cracking_pressure:
        return (f"initial.p_b = {v['initial.p_b']:.0f} Pa is above the valve cracking pressure "
                f"{prm.cracking_pressure:.0f} Pa: chamber B would not be at rest")
    try:
        validate_pattern(v["initial.pattern"])
    except ValveModeError as exc:
        return f"initial.pattern: {exc}"
    return ""


def moving_params_refusal(new: Mapping[str, Any], current: Mapping[str, Any] | None,
                          selector: SelectorState) -> str:
    """Rule 7: '' unless `new` changes a parameter of MOVES_THE_RIG against `current` while the
    selector does not hold the rig (then the reason). `current` None: the start-up values
    (config files, overrides) -- no write to a running rig."""
    if current is None:
        return ""
    changed = [k for k in MOVES_THE_RIG if new[k] != current[k]]
    if not changed:
        return ""
    reason = rig_may_be_moved(selector)
    return f"{', '.join(changed)} refused: {reason}" if reason else ""
