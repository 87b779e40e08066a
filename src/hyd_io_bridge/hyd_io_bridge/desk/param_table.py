"""A node's parameters as the desk's tuning panel shows them, and a page's value made ready for a
set. No rclpy import: descriptors are read by their fields (rcl_interfaces ParameterDescriptor),
values are plain Python.

Every hyd-rig parameter's description ends in its unit in brackets (ros_params.ParamDef), and its
range is in the descriptor: the panel shows both and the node itself judges a set (its on-set
callback gives the reason for a refusal, which the panel shows).
"""
from __future__ import annotations

import math
import re
from typing import Any, Sequence

# rcl_interfaces/msg/ParameterType
PARAMETER_BOOL, PARAMETER_INTEGER, PARAMETER_DOUBLE, PARAMETER_STRING = 1, 2, 3, 4
TYPE_NAMES = {1: "bool", 2: "int", 3: "double", 4: "string", 5: "bytes", 6: "bool[]",
              7: "int[]", 8: "double[]", 9: "string[]"}
_UNIT = re.compile(r"\[([^\]]+)\]")
HIDDEN_PREFIXES = ("qos_overrides.", "use_sim_time", "start_type_description_service")


def unit_of(description: str) -> str:
    """The unit in a description's first [brackets] ('' if none)."""
    m = _UNIT.search(description)
    return m.group(1) if m else ""


def _range(d: Any) -> tuple[float | None, float | None]:
    for r in (getattr(d, "floating_point_range", None) or []):
        return float(r.from_value), float(r.to_value)
    for r in (getattr(d, "integer_range", None) or []):
        return float(r.from_value), float(r.to_value)
    return None, None


def _plain(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, (list, tuple)) or hasattr(value, "tolist"):
        return [_plain(v) for v in (value.tolist() if hasattr(value, "tolist") else value)]
    return value


def parameter_rows(names: Sequence[str], descriptors: Sequence[Any], values: Sequence[Any]
                   ) -> list[dict]:
    """One row per parameter (the ROS graph's own ones left out): name, value, type, unit,
    range, description, read_only."""
    rows = []
    for name, d, value in zip(names, descriptors, values):
        if name.startswith(HIDDEN_PREFIXES):
            continue
        low, high = _range(d)
        rows.append({"name": name, "value": _plain(value), "type": TYPE_NAMES.get(d.type, "?"),
                     "unit": unit_of(d.description), "low": low, "high": high,
                     "description": d.description, "read_only": bool(d.read_only)})
    return rows


def value_for_set(name: str, type_code: int, value: Any) -> Any:
    """`value` from a page in the parameter's type (`type_code`, rcl_interfaces ParameterType);
    ValueError with the reason if it cannot be one (range and meaning are for the node to
    judge)."""
    if type_code == PARAMETER_DOUBLE:
        try:
            v = float(value) if not isinstance(value, bool) else math.nan
        except (TypeError, ValueError):
            raise ValueError(f"{name} takes a number, not {value!r}") from None
        if not math.isfinite(v):
            raise ValueError(f"{name} takes a finite number, not {value!r}")
        return v
    if type_code == PARAMETER_INTEGER:
        try:
            v = float(value) if not isinstance(value, bool) else math.nan
        except (TypeError, ValueError):
            raise ValueError(f"{name} takes an integer, not {value!r}") from None
        if not math.isfinite(v) or v != int(v):
            raise ValueError(f"{name} takes an integer, not {value!r}")
        return int(v)
    if type_code == PARAMETER_BOOL:
        if isinstance(value, bool):
            return value
        if str(value).lower() in ("true", "false"):
            return str(value).lower() == "true"
        raise ValueError(f"{name} takes true or false, not {value!r}")
    if type_code == PARAMETER_STRING:
        return str(value)
    raise ValueError(f"{name} is a {TYPE_NAMES.get(type_code, '?')} parameter: set it with "
                     "ros2 param set")
