"""What a desk page may ask, checked before anything reaches ROS. No rclpy import.

A page sends JSON objects over the websocket, each with an "op". Anything malformed -- not JSON,
an unknown op, a missing or mistyped field, a non-finite number -- is refused with the reason and
changes nothing. Nothing here reaches the actuators: every operation is a request to the selector
(mode, all-stop, reset, manual on/off, the manual command through the dead-man), the reference
node, the identification node or a controller's parameter services, which keep their own rules.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

from hyd_msgs_util.valve_modes import MODE_NUMBERS as MODES

# op -> {field: type}; bool is checked before int (a JSON true is not a mode number)
FIELDS: dict[str, dict[str, type]] = {
    "all_stop": {},
    "reset": {},
    "return_to_start": {},
    "mode": {"n": int},
    "manual": {"on": bool},
    "jog": {"u": float},
    "jog_release": {},
    "trajectory": {"name": str},
    "start": {},
    "stop": {},
    "ident_start": {},
    "ident_abort": {},
    "set_param": {"node": str, "name": str, "value": object},
    "params": {"node": str},
    "window": {"s": float},
    "frame_ack": {},
}


class RequestError(ValueError):
    """A page's message that cannot be acted on; the text says why (sent back to the page)."""


@dataclass(frozen=True)
class Request:
    op: str
    args: dict

    def __getitem__(self, key: str) -> Any:
        return self.args[key]


def _field(op: str, name: str, kind: type, value: Any) -> Any:
    if kind is object:
        if isinstance(value, float) and not math.isfinite(value):
            raise RequestError(f"{op}: {name} is not finite")
        if not isinstance(value, (bool, int, float, str, list)):
            raise RequestError(f"{op}: {name} must be a number, text, true/false or a list")
        return value
    if kind is bool:
        if not isinstance(value, bool):
            raise RequestError(f"{op}: {name} must be true or false")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise RequestError(f"{op}: {name} must be an integer")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise RequestError(f"{op}: {name} must be a number")
        if not math.isfinite(value):
            raise RequestError(f"{op}: {name} is not finite ({value})")
        return float(value)
    if not isinstance(value, str) or not value:
        raise RequestError(f"{op}: {name} must be a non-empty text")
    return value


def parse(text: str) -> Request:
    """The request in a page's message; RequestError with the reason if it is not one."""
    try:
        # NaN/Infinity are not JSON: refused here rather than passed on as floats
        data = json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(
            RequestError(f"{c} is not a number the desk takes")))
    except json.JSONDecodeError as exc:
        raise RequestError(f"not JSON: {exc.msg}") from None
    if not isinstance(data, dict):
        raise RequestError("a request must be a JSON object with an 'op'")
    op = data.get("op")
    if op not in FIELDS:
        raise RequestError(f"unknown op {op!r} (one of: {', '.join(FIELDS)})")
    args = {}
    for name, kind in FIELDS[op].items():
        if name not in data:
            raise RequestError(f"{op}: missing {name!r}")
        args[name] = _field(op, name, kind, data[name])
    if op == "mode" and args["n"] not in MODES:
        raise RequestError(f"mode: n must be one of {MODES} (got {args['n']})")
    return Request(op, args)
