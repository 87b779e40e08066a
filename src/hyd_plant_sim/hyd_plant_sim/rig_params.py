"""Rig model constants in SI units (seed 000 Tables 1-2 as read by shared/design/rig.md §1a).

Values come from `config/rig_model.yaml` (parameters `model.<name>`); this module gives each one a
type, a unit, a description and an admissible range, and checks the relations between them. The
plant, the simulator node and the controller's model terms all build from one `RigParams`, so the
controller's f1, f2, g use the same numbers as the plant unless a node is deliberately given others.
No rclpy import.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Mapping

from hyd_msgs_util.rig_limits import VALVE_VOLTAGE_MAX_V


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """Unit, admissible range and meaning of one model constant (turned into a ROS descriptor)."""

    unit: str
    low: float
    high: float
    description: str


# name -> spec. Order is the order of RigParams' fields.
MODEL_SPECS: dict[str, ParamSpec] = {
    "m": ParamSpec("kg", 1.0, 1.0e4, "moving mass of both coupled pistons and rods"),
    "Dv": ParamSpec("N*s/m", 0.0, 1.0e8, "viscous damping (manual: 34.03 bar*m^2/(m/s))"),
    "fc": ParamSpec("N", 0.0, 1.0e5, "Coulomb friction force"),
    "v_coulomb": ParamSpec("m/s", 1.0e-6, 0.1,
                           "velocity scale of the smooth sign fc*tanh(v/v_coulomb) (coulomb model)"),
    "A1": ParamSpec("m^2", 1.0e-4, 1.0, "piston area, chamber A"),
    "A2": ParamSpec("m^2", 1.0e-4, 1.0, "ring area, chamber B"),
    "V10": ParamSpec("m^3", 1.0e-6, 1.0, "chamber A volume at x = 0 (incl. lines)"),
    "V20": ParamSpec("m^3", 1.0e-6, 1.0, "chamber B volume at x = 0 (incl. lines)"),
    "kqb1": ParamSpec("(L/min)^2/bar", 0.0, 1.0e4,
                      "B-side valve coefficient: Q_B[L/min] = sqrt(kqb1*(p_B-Po)[bar] + kqb2)"),
    "kqb2": ParamSpec("(L/min)^2", -1.0e4, 1.0e4, "B-side valve offset (sets the cracking pressure)"),
    "Po": ParamSpec("Pa", 1.0e4, 2.0e5, "atmospheric / tank pressure (absolute)"),
    "KQ": ParamSpec("m^3/s per m", 0.0, 10.0, "pump flow per metre of control-cylinder stroke alpha"),
    "Eo": ParamSpec("Pa", 1.0e8, 1.0e10, "bulk modulus of air-free oil"),
    "kair": ParamSpec("1", 0.0, 0.5, "entrained air volume ratio in E(p), eq. (7)"),
    "p1": ParamSpec("1/s^2", -1.0e8, -1.0, "pump model: alpha'' = p1*alpha + p2*alpha' - p1*kpu*u"),
    "p2": ParamSpec("1/s", -1.0e5, -1.0e-3, "pump model damping term (eq. 44e sign convention)"),
    "kpu": ParamSpec("m/V", 1.0e-5, 1.0, "steady-state control-cylinder stroke per volt"),
    "alpha_max": ParamSpec("m", 1.0e-4, 0.1, "control-cylinder stroke limit (swashplate saturation)"),
    "u_max": ParamSpec("V", 0.1, VALVE_VOLTAGE_MAX_V, "pump valve input range is +-u_max (at most the valve's)"),
    "stroke": ParamSpec("m", 0.01, 5.0, "cylinder stroke: end stops at 0 and stroke"),
    "p_relief": ParamSpec("Pa", 1.0e6, 5.0e7, "system pressure relief on the pump line"),
    "k_relief": ParamSpec("m^3/(s*Pa)", 0.0, 1.0e-6, "relief valve flow per Pa above p_relief"),
    "k_suction": ParamSpec("m^3/(s*Pa)", 0.0, 1.0e-6,
                           "anti-cavitation check valve flow from tank per Pa below Po"),
    "p_floor": ParamSpec("Pa", 1.0, 1.0e5, "lowest chamber pressure (vapour pressure floor)"),
    "tau_load": ParamSpec("s", 1.0e-4, 10.0, "time constant of the load pressure following its setpoint"),
}

FRICTION_MODELS = ("constant", "coulomb")
"""'constant': fc subtracted as in eq. (21); 'coulomb': fc*tanh(v/v_coulomb), sign-correct."""


class RigParamsError(ValueError):
    """An inadmissible model constant or combination; the text names it."""


@dataclass(frozen=True, slots=True)
class RigParams:
    """All model constants, SI. Build with `from_mapping` (validated) or `RigParams(...)` then `check()`."""

    m: float
    Dv: float
    fc: float
    v_coulomb: float
    A1: float
    A2: float
    V10: float
    V20: float
    kqb1: float
    kqb2: float
    Po: float
    KQ: float
    Eo: float
    kair: float
    p1: float
    p2: float
    kpu: float
    alpha_max: float
    u_max: float
    stroke: float
    p_relief: float
    k_relief: float
    k_suction: float
    p_floor: float
    tau_load: float
    friction_model: str = "constant"

    def check(self) -> "RigParams":
        """Raise RigParamsError if a value is out of its range or the set is inconsistent."""
        for name, spec in MODEL_SPECS.items():
            problem = spec_problem(name, getattr(self, name))
            if problem:
                raise RigParamsError(problem)
        if self.friction_model not in FRICTION_MODELS:
            raise RigParamsError(
                f"model.friction_model must be one of {FRICTION_MODELS}, got {self.friction_model!r}")
        if self.A2 >= self.A1:
            raise RigParamsError(f"ring area A2 ({self.A2}) must be smaller than piston area A1 ({self.A1})")
        if self.V20 - self.A2 * self.stroke <= 0.0:
            raise RigParamsError(
                f"chamber B volume V20 - A2*stroke = {self.V20 - self.A2 * self.stroke:.3g} m^3 must stay > 0")
        if self.p1 * self.p1 <= 0 or self.p2 >= 0:
            raise RigParamsError("pump model needs p1 < 0 and p2 < 0 (eq. 44e form, else unstable)")
        if self.p_floor >= self.Po:
            raise RigParamsError("p_floor must lie below the tank pressure Po")
        return self

    @property
    def cracking_pressure(self) -> float:
        """Chamber B pressure [Pa abs] at which the B-side valve starts to pass flow (eq. 9)."""
        return self.Po + max(-self.kqb2 / self.kqb1, 0.0) * 1.0e5 if self.kqb1 > 0 else math.inf

    @property
    def max_speed(self) -> float:
        """Piston speed [m/s] with the full pump flow into chamber A: K_Q*alpha_max/A1."""
        return self.KQ * self.alpha_max / self.A1


def spec_problem(name: str, value: object) -> str:
    """'' if `value` is admissible for model constant `name`, else the reason."""
    spec = MODEL_SPECS[name]
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return f"model.{name} must be a number, got {value!r}"
    if not math.isfinite(v):
        return f"model.{name} must be finite, got {v}"
    if not spec.low <= v <= spec.high:
        return f"model.{name} = {v:g} {spec.unit} is outside [{spec.low:g}, {spec.high:g}]"
    return ""


PARAM_NAMES: tuple[str, ...] = tuple(f.name for f in fields(RigParams))


def from_mapping(values: Mapping[str, object], prefix: str = "model.") -> RigParams:
    """RigParams from flat parameters `<prefix><name>`; every field is required. Validated."""
    kwargs: dict[str, object] = {}
    for name in PARAM_NAMES:
        key = prefix + name
        if key not in values:
            raise RigParamsError(f"parameter {key} is missing")
        raw = values[key]
        if name == "friction_model":
            kwargs[name] = str(raw)
        else:
            problem = spec_problem(name, raw)
            if problem:
                raise RigParamsError(problem)
            kwargs[name] = float(raw)  # type: ignore[arg-type]
    return RigParams(**kwargs).check()  # type: ignore[arg-type]


def default_rig_params() -> RigParams:
    """The rig model of config/rig_model.yaml (for scripts, benchmarks and tests)."""
    from hyd_msgs_util.config_files import read_defaults
    return from_mapping(read_defaults("default", ["rig_model.yaml"]))
