"""ROS parameter definitions of the valve mode table (`valve_modes.mode<N>.*`, read-only)."""
from __future__ import annotations

from .ros_params import ParamDef
from .valve_modes import MODE_NUMBERS, N_VALVES, LoadSide, Port


def valve_mode_param_defs(prefix: str = "valve_modes") -> list[ParamDef]:
    """One name, pattern, port_a, port_b and load_side parameter per mode 1..5; all read-only."""
    ports = tuple(p.value for p in Port)
    defs: list[ParamDef] = []
    for n in MODE_NUMBERS:
        key = f"{prefix}.mode{n}"
        defs += [
            ParamDef(f"{key}.name", f"mode {n}: name", read_only=True, kind=str),
            ParamDef(f"{key}.pattern", f"mode {n}: valve pattern V0..V6", read_only=True,
                     kind=list, length=N_VALVES),
            ParamDef(f"{key}.port_a", f"mode {n}: working chamber A connection", read_only=True,
                     kind=str, choices=ports),
            ParamDef(f"{key}.port_b", f"mode {n}: working chamber B connection", read_only=True,
                     kind=str, choices=ports),
            ParamDef(f"{key}.load_side", f"mode {n}: load chamber carrying p_L", read_only=True,
                     kind=str, choices=tuple(s.value for s in LoadSide)),
        ]
    return defs
