"""What `ros2 param dump`, `ros2 param load` and `ros2 param set` (ros2cli's ros2param, Jazzy
0.32) do with a node's parameters, without the ros2 CLI (not installed here), for tests.

- dump (ros2param/verb/dump.py, DumpVerb.main): list every parameter, get their values, turn
  each ParameterValue into its Python value (ros2param/api get_value, i.e. rclpy's
  parameter_value_to_python), nest the dotted names (DumpVerb.insert_dict: split at the first
  '.', recursively) under {full node name: {ros__parameters: ...}} and print
  `yaml.dump(..., default_flow_style=False)`. `dump_text` follows that; the user redirects it
  into a file.
- load (ros2param/api load_parameter_file): rclpy's AsyncParameterClient.load_parameter_file,
  which reads the file with rclpy.parameter.parameter_dict_from_yaml_file(file, use_wildcard)
  and sends every parameter in one set_parameters request (the node sets them one by one). That
  reader passes each value through `get_parameter_value(str(value))`: the value is printed by
  Python and parsed again by PyYAML (YAML 1.1), where `1e-11` (Python's text for 1.0e-11) has no
  dot and is a string, `on` is a boolean. `load_parameters` calls that same rclpy function (it is
  installed), so the test parses exactly as the CLI does.
- set (ros2param/verb/set.py, SetVerb.main): `get_parameter_value(string_value=<the text>)`.
  `set_text` is the text of a value as it appears in a dump (flow style for lists, as a user
  would type it on the command line).
"""
from __future__ import annotations

from typing import Any, Mapping

import yaml
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterValue
from rclpy.parameter import get_parameter_value, parameter_dict_from_yaml_file, parameter_value_to_python


def _nest(tree: dict, name: str, value: Any) -> None:
    """ros2param/verb/dump.py DumpVerb.insert_dict: 'a.b.c' -> tree['a']['b']['c']."""
    head, _, rest = name.partition(".")
    if rest:
        _nest(tree.setdefault(head, {}), rest, value)
    else:
        tree[name] = value


def dump_text(full_node_name: str, values: Mapping[str, ParameterValue]) -> str:
    """The output of `ros2 param dump <node>` for these parameter values (DumpVerb.main:
    names sorted, `print(yaml.dump(...))`, hence the extra newline)."""
    params: dict = {}
    for name in sorted(values):
        _nest(params, name, parameter_value_to_python(values[name]))
    return yaml.dump({full_node_name: {"ros__parameters": params}}, default_flow_style=False) + "\n"


def load_parameters(path: str) -> list[ParameterMsg]:
    """The parameters `ros2 param load <node> <path>` sends, in its order (use_wildcard: the
    CLI's default, --no-use-wildcard not given)."""
    return list(parameter_dict_from_yaml_file(path, True).values())


def set_text(value: Any) -> str:
    """A value's text in a dump, as a user copies it into `ros2 param set` (lists in flow style)."""
    text = yaml.dump(value, default_flow_style=True)
    return text[:-len("\n...\n")] if text.endswith("\n...\n") else text.strip()


def set_value(text: str) -> ParameterValue:
    """The value `ros2 param set <node> <name> <text>` sends (SetVerb.main)."""
    return get_parameter_value(string_value=text)
