"""Declaring, validating and applying a node's parameters the same way in every hyd-rig node.

A node lists its parameters as `ParamDef`s (meaning, unit, range, read-only); their default values
come from `config/*.yaml` (see config_files). `ParameterBinder` declares each one with a full
ParameterDescriptor, refuses bad sets with a reason (type, range, choices, then the node's own
cross-checks) before anything changes, and hands accepted values to the node afterwards.
Read-only parameters (safety limits, model constants) can only be given at start-up. So can
rclpy's own `use_sim_time` in every hyd-rig node: switched at run time, it would change the clock
under the watchdogs (a frozen ROS time leaves only the wall-clock watchdog; issue 12 rule 2).

A value reaches the node in its declared type whichever way it was written (`ParamDef.coerce`,
before rclpy's type check, for sets as for config defaults): `ros2 param set` and `ros2 param load`
parse values with PyYAML, i.e. YAML 1.1, where `1e-11` (no dot) is text and `3` an integer, and
`load` even re-parses Python's own text of each value from the file (rclpy
parameter_dict_from_yaml_file: `get_parameter_value(str(value))`), so a double Python writes
without a dot (one significant digit, below 1e-4 or from 1e16 on: 5e-06, 1e-11) comes back from
a `ros2 param dump` as a string, and an empty list as a boolean array. Number text for a number
parameter is taken as the number (the rule of YAML 1.2 and of rcl's own parameter files).
"""
from __future__ import annotations

import math
import re
import weakref
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Optional, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.node import Node
from rclpy.parameter import Parameter

from .config_files import ConfigError, read_defaults_with_sources

_NUMBER = re.compile(r"[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?")
"""A decimal number as YAML 1.2 (and Python, and rcl's own parameter-file parser) read it; YAML 1.1
wants a dot in the mantissa and a sign in the exponent."""


def _number(value: Any, item: type) -> Any:
    """`value` as an `item` (float or int) if it is one written another way (3 for 3.0, the text
    '1e-11'), else `value` unchanged."""
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and _NUMBER.fullmatch(value.strip()):
        number = float(value)
        value = int(number) if item is int and number.is_integer() and "." not in value else number
    if item is float and isinstance(value, int):
        return float(value)
    return value


def _list(value: Any, item: type) -> Any:
    """A list of `item`s from a list, a tuple or the flow-style text rclpy keeps when it cannot
    type a list ('[0.5, 5e-05]': a float and a string in YAML 1.1); else `value` unchanged."""
    if isinstance(value, str):
        text = value.strip()
        if not (text.startswith("[") and text.endswith("]")):
            return value
        value = text[1:-1].split(",") if text[1:-1].strip() else []
    if not isinstance(value, (list, tuple)):
        return value
    return [_number(x, item) for x in value]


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
    aliases: tuple[str, ...] = ()
    """Former names, still accepted: at start-up (a parameter file, `-p`) and by a set (`ros2 param
    set`, which then sets this name); not declared, so a dump holds only the name itself."""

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
        """The value in the declared type if it is one written another way: YAML `3` for a float
        parameter becomes 3.0, the text '1e-11' (a string in YAML 1.1) 1e-11, '[0.5, 5e-05]'
        the list of floats; anything else is returned unchanged (for `problem` to name)."""
        if self.kind is float:
            return _number(value, float)
        if self.kind is list:
            return _list(value, self.item)
        return value

    def ros_type(self) -> Parameter.Type:
        """The type rclpy declares this parameter with."""
        if self.kind is list:
            return Parameter.Type.DOUBLE_ARRAY if self.item is float else Parameter.Type.INTEGER_ARRAY
        return {float: Parameter.Type.DOUBLE, int: Parameter.Type.INTEGER, bool: Parameter.Type.BOOL,
                str: Parameter.Type.STRING}[self.kind]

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


CLOCK_PARAMETER = "use_sim_time"
CLOCK_FIXED = (f"{CLOCK_PARAMETER} is fixed at start-up: switching the clock at run time would "
               f"change the time base under the watchdogs (give it on the command line)")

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
            value, source = self._alias_override(d, value, source)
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
        coercions = _coercion_for(self.node)
        coercions.update(self._defs)
        coercions.update({a: d for d in self.defs for a in d.aliases})
        self.node.add_on_set_parameters_callback(self._check)
        self.node.add_post_set_parameters_callback(self._apply)

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def _alias_override(self, d: ParamDef, value: Any, source: str) -> tuple[Any, str]:
        """(value, where it came from) for `d`: the start-up override of one of its former names
        (d.aliases) if one was given, else `value` from `source` unchanged. rclpy keeps the
        start-up overrides (parameter files, `-p`) in `Node._parameter_overrides` and has no
        public accessor; it applies an override of d.name itself when `d` is declared. Both
        names given different values: a ConfigError."""
        overrides = getattr(self.node, "_parameter_overrides", {})
        given = [a for a in d.aliases if a in overrides]
        if not given:
            return value, source
        alias = given[0]
        old = d.coerce(overrides[alias].value)
        for other in (*given[1:], d.name):
            if other in overrides and d.coerce(overrides[other].value) != old:
                raise ConfigError(f"parameter {d.name} given twice: as {other} = "
                                  f"{overrides[other].value!r} and as its former name {alias} = "
                                  f"{overrides[alias].value!r}")
        self.node.get_logger().warning(f"parameter {alias} is now {d.name}: took {alias} = {old!r}")
        return old, f"the start-up override of {alias}"

    def _check(self, params: list[Parameter]) -> SetParametersResult:
        would_be = dict(self.values)
        for p in params:
            d = self._defs.get(p.name)
            if p.name == CLOCK_PARAMETER:
                self.node.get_logger().warning(f"parameter set refused: {CLOCK_FIXED}")
                return SetParametersResult(successful=False, reason=CLOCK_FIXED)
            if d is None:
                continue  # rclpy's own parameters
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


_COERCIONS: "weakref.WeakKeyDictionary[Node, dict[str, ParamDef]]" = weakref.WeakKeyDictionary()


def _coercion_for(node: Node) -> dict[str, ParamDef]:
    """The definitions whose values `node` coerces before rclpy checks a set (all its binders'),
    also under their former names: one pre-set callback per node, since rclpy concatenates what
    several of them return."""
    if node not in _COERCIONS:
        defs: dict[str, ParamDef] = {}
        _COERCIONS[node] = defs
        node.add_pre_set_parameters_callback(lambda params: [_coerced(p, defs) for p in params])
    return _COERCIONS[node]


def _coerced(p: Parameter, defs: Mapping[str, ParamDef]) -> Parameter:
    """`p` in its declared type where `ParamDef.coerce` can give it one, else `p` (rclpy refuses
    it with its own type message); a former name (ParamDef.aliases) becomes the name itself."""
    d = defs.get(p.name)
    if d is None:
        return p
    if p.name != d.name:
        p = Parameter(d.name, p.type_, p.value)
    if p.type_ == d.ros_type():
        return p
    value = p.value
    if type(value).__name__ == "array" or isinstance(value, tuple):
        value = list(value)
    try:
        return Parameter(p.name, d.ros_type(), d.coerce(value))
    except (TypeError, ValueError):  # not a value of the declared type: as sent
        return p
