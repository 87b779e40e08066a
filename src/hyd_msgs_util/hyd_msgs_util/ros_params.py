"""Declaring, validating and applying a node's parameters the same way in every hyd-rig node.

A node lists its parameters as `ParamDef`s (meaning, unit, range, read-only); their default values
come from `config/*.yaml` (see config_files). `ParameterBinder` declares each one with a full
ParameterDescriptor, refuses bad sets with a reason (type, range, choices, then the node's own
cross-checks) before anything changes, and hands accepted values to the node afterwards.
Read-only parameters (safety limits, model constants) can only be given at start-up.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Optional, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.node import Node
from rclpy.parameter import Parameter

from .config_files import ConfigError, read_defaults_with_sources


@dataclass(frozen=True)
class ParamDef:
    """One parameter: its name, what it means, its unit and admissible values."""

    name: str
    description: str
    unit: str = ""
    low: Optional[float] = None
    high: Optional[float] = None
    read_only: bool = False
    choices: tuple[str, ...] = ()
    kind: type = float
    """float, int, bool, str, or list (of ints) -- the declared type."""
    length: Optional[int] = None
    """For list parameters: the required number of entries."""
    item: type = int
    """For list parameters: the type of the entries (int or float)."""

    def descriptor(self) -> ParameterDescriptor:
        text = self.description + (f" [{self.unit}]" if self.unit else "")
        if self.choices:
            text += f" (one of: {', '.join(self.choices)})"
        d = ParameterDescriptor(description=text, read_only=self.read_only)
        if self.kind is float and self.low is not None and self.high is not None:
            d.floating_point_range = [FloatingPointRange(
                from_value=float(self.low), to_value=float(self.high), step=0.0)]
        elif self.kind is int and self.low is not None and self.high is not None:
            d.integer_range = [IntegerRange(
                from_value=int(self.low), to_value=int(self.high), step=1)]
        if self.choices:
            d.additional_constraints = "one of: " + ", ".join(self.choices)
        return d

    def coerce(self, value: Any) -> Any:
        """The value in the declared type (YAML `3` for a float parameter becomes 3.0)."""
        if self.kind is float and isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        if self.kind is list and isinstance(value, (list, tuple)):
            if self.item is float:
                return [float(x) if isinstance(x, int) and not isinstance(x, bool) else x
                        for x in value]
            return list(value)
        return value

    def problem(self, value: Any) -> str:
        """'' if `value` is admissible, else why not (for messages the user reads)."""
        k = self.kind
        if k is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f"{self.name} must be a number, got {value!r}"
            if not math.isfinite(value):
                return f"{self.name} must be finite, got {value}"
        elif k is int:
            if isinstance(value, bool) or not isinstance(value, int):
                return f"{self.name} must be an integer, got {value!r}"
        elif k is bool:
            if not isinstance(value, bool):
                return f"{self.name} must be true or false, got {value!r}"
        elif k is str:
            if not isinstance(value, str):
                return f"{self.name} must be a string, got {value!r}"
            if self.choices and value not in self.choices:
                return f"{self.name} must be one of {', '.join(self.choices)}, got {value!r}"
        elif k is list:
            if not isinstance(value, (list, tuple)):
                return f"{self.name} must be a list, got {value!r}"
            if self.length is not None and len(value) != self.length:
                return f"{self.name} must have {self.length} entries, got {len(value)}"
            for x in value:
                if isinstance(x, bool) or not isinstance(x, (int, float)) or (
                        self.item is int and not isinstance(x, int)) or not math.isfinite(x):
                    return f"{self.name} entries must be finite {self.item.__name__}s, got {x!r}"
        if k in (int, float):
            if self.low is not None and value < self.low or self.high is not None and value > self.high:
                return (f"{self.name} = {value} {self.unit} is outside "
                        f"[{self.low}, {self.high}]").replace("  ", " ")
        return ""


Validator = Callable[[Mapping[str, Any]], str]
"""Cross-check of a complete would-be parameter set: '' if fine, else the reason to refuse."""


@dataclass
class ParameterBinder:
    """Declares `defs` on `node` with defaults from the config files, and guards every change.

    `validate` sees the whole parameter set as it would be after a change and returns a reason to
    refuse it (or ''); `on_change` is called with the accepted changes (name -> value).
    """

    node: Node
    defs: Sequence[ParamDef]
    config_files: Sequence[str]
    validate: Optional[Validator] = None
    on_change: Optional[Callable[[dict[str, Any]], None]] = None
    values: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._defs = {d.name: d for d in self.defs}
        defaults = read_defaults_with_sources(self.node.get_name(), self.config_files)
        files = ", ".join(f"config/{f}" for f in self.config_files)
        for d in self.defs:
            if d.name not in defaults:
                raise ConfigError(f"{files}: no default for parameter {d.name!r} of node "
                                  f"{self.node.get_name()}")
            value, source = defaults[d.name]
            default = d.coerce(value)
            problem = d.problem(default)
            if problem:
                raise ConfigError(f"{source}: key {d.name}: {problem}")
            try:
                p = self.node.declare_parameter(d.name, default, d.descriptor())
            except (InvalidParameterTypeException, InvalidParameterValueException,
                    ParameterException) as exc:
                raise ConfigError(f"parameter {d.name}: {exc}") from None
            value = p.value
            if isinstance(value, (tuple,)) or type(value).__name__ == "array":
                value = list(value)
            problem = d.problem(value)
            if problem:
                raise ConfigError(f"parameter override refused: {problem}")
            self.values[d.name] = value
        if self.validate:
            problem = self.validate(self.values)
            if problem:
                raise ConfigError(f"parameters ({files} and overrides) are inconsistent: {problem}")
        self.node.add_on_set_parameters_callback(self._check)
        self.node.add_post_set_parameters_callback(self._apply)

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def _check(self, params: list[Parameter]) -> SetParametersResult:
        would_be = dict(self.values)
        for p in params:
            d = self._defs.get(p.name)
            if d is None:
                continue  # e.g. use_sim_time: rclpy's own
            value = p.value
            if type(value).__name__ == "array" or isinstance(value, tuple):
                value = list(value)
            # rclpy has already refused read-only names, wrong types and out-of-range numbers
            problem = d.problem(value)
            if problem:
                self.node.get_logger().warning(f"parameter set refused: {problem}")
                return SetParametersResult(successful=False, reason=problem)
            would_be[p.name] = value
        if self.validate:
            problem = self.validate(would_be)
            if problem:
                self.node.get_logger().warning(f"parameter set refused: {problem}")
                return SetParametersResult(successful=False, reason=problem)
        return SetParametersResult(successful=True)

    def _apply(self, params: list[Parameter]) -> None:
        changed = {}
        for p in params:
            if p.name in self._defs:
                value = p.value
                if type(value).__name__ == "array" or isinstance(value, tuple):
                    value = list(value)
                self.values[p.name] = value
                changed[p.name] = value
        if changed:
            self.node.get_logger().info(
                "parameters changed: " + ", ".join(f"{k}={v}" for k, v in changed.items()))
            if self.on_change:
                self.on_change(changed)

