"""ROS parameter definitions of the rig model constants (`model.*`), from rig_params.MODEL_SPECS.

Declared read-only by the simulator (the plant cannot change at run time) and by the controllers
(their model terms); the values come from config/rig_model.yaml.
"""
from __future__ import annotations

from hyd_msgs_util.ros_params import ParamDef

from .rig_params import FRICTION_MODELS, MODEL_SPECS


def model_param_defs(read_only: bool = True) -> list[ParamDef]:
    defs = [ParamDef(f"model.{name}", spec.description, spec.unit, spec.low, spec.high,
                     read_only=read_only)
            for name, spec in MODEL_SPECS.items()]
    defs.append(ParamDef("model.friction_model", "friction law", read_only=read_only, kind=str,
                         choices=FRICTION_MODELS))
    return defs
