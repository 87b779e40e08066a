"""The five working modes: valve patterns V0..V6 (seed 000 Table 6) and what each does hydraulically.

The table itself lives in `config/valve_modes.yaml` (one place, so a real rig's plumbing can be
described without code changes); this module gives it a type and validates it. The selector uses the
mode -> pattern direction, the simulator the pattern -> hydraulics direction. No rclpy import.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Iterable, Mapping, Optional

N_VALVES = 7
"""Directional valves V0..V6; a pattern lists V0 first."""

MODE_NUMBERS: tuple[int, ...] = (1, 2, 3, 4, 5)
ALL_STOP_MODE = 2
"""Mode 2 blocks the working cylinder: the mode every safe stop ends in."""

Pattern = tuple[int, ...]


class Port(str, enum.Enum):
    """What a working-cylinder chamber is connected to in a mode."""

    PUMP = "pump"        # the servo pump's delivery line (flow K_Q * alpha)
    TANK = "tank"        # tank through the directional valve (seed eq. 9) and the anti-cavitation check
    BLOCKED = "blocked"  # closed


class LoadSide(str, enum.Enum):
    """Which load-cylinder chamber carries the load pressure p_L and so the direction of the load force."""

    A = "A"  # load chamber A: pushes the working piston back, F = -p_L * A1 (seed eq. 16-18)
    B = "B"  # load ring side: pulls the working piston forward, F = +p_L * A2 (mode 5 reading)


class ValveModeError(ValueError):
    """An invalid mode table or pattern; the text says which entry and why."""


@dataclass(frozen=True, slots=True)
class ValveMode:
    """One working mode: its number, name, valve pattern and the hydraulic reading of the pattern."""

    number: int
    name: str
    pattern: Pattern
    port_a: Port
    port_b: Port
    load_side: LoadSide


BLOCKED_HYDRAULICS = (Port.BLOCKED, Port.BLOCKED, LoadSide.A)
"""What the simulator does for a pattern that is in no mode: fail closed, both ports blocked."""


def validate_pattern(values: Iterable[int]) -> Pattern:
    """Return the pattern as a tuple of 0/1 ints, or raise ValveModeError (wrong length or values)."""
    vals = list(values)
    if len(vals) != N_VALVES:
        raise ValveModeError(f"a valve pattern has {N_VALVES} entries (V0..V6), got {len(vals)}")
    out = []
    for i, v in enumerate(vals):
        if v not in (0, 1) or isinstance(v, float) and v != int(v):
            raise ValveModeError(f"valve V{i} must be 0 or 1, got {v!r}")
        out.append(int(v))
    return tuple(out)


def pattern_to_str(pattern: Pattern) -> str:
    """'1000001' form used in the manual."""
    return "".join(str(v) for v in pattern)


class ValveModeTable:
    """The validated mode table: lookup by mode number and by pattern."""

    def __init__(self, modes: Iterable[ValveMode]):
        self._by_number: dict[int, ValveMode] = {}
        self._by_pattern: dict[Pattern, ValveMode] = {}
        for mode in modes:
            if mode.number in self._by_number:
                raise ValveModeError(f"mode {mode.number} defined twice")
            if mode.pattern in self._by_pattern:
                other = self._by_pattern[mode.pattern].number
                raise ValveModeError(
                    f"modes {other} and {mode.number} share pattern {pattern_to_str(mode.pattern)}")
            self._by_number[mode.number] = mode
            self._by_pattern[mode.pattern] = mode
        missing = [n for n in MODE_NUMBERS if n not in self._by_number]
        if missing:
            raise ValveModeError(f"mode table lacks mode(s) {missing}")
        extra = [n for n in self._by_number if n not in MODE_NUMBERS]
        if extra:
            raise ValveModeError(f"mode table has unknown mode number(s) {extra}; modes are 1..5")
        stop = self._by_number[ALL_STOP_MODE]
        if stop.port_a is not Port.BLOCKED or stop.port_b is not Port.BLOCKED:
            raise ValveModeError("mode 2 (all stop) must block both working-cylinder ports")

    def mode(self, number: int) -> ValveMode:
        """The mode with this number; ValveModeError if there is none."""
        try:
            return self._by_number[number]
        except KeyError:
            raise ValveModeError(f"unknown mode {number!r}; modes are 1..5") from None

    def mode_for_pattern(self, pattern: Pattern) -> Optional[ValveMode]:
        """The mode whose pattern this is, or None."""
        return self._by_pattern.get(tuple(pattern))

    def __iter__(self):
        return iter(self._by_number[n] for n in MODE_NUMBERS)


def table_from_parameters(params: Mapping[str, object], prefix: str = "valve_modes") -> ValveModeTable:
    """Build the table from flat ROS parameters `<prefix>.mode<N>.{name,pattern,port_a,port_b,load_side}`."""
    modes = []
    for n in MODE_NUMBERS:
        key = f"{prefix}.mode{n}"
        try:
            name = str(params[f"{key}.name"])
            pattern = validate_pattern(params[f"{key}.pattern"])
            port_a = Port(params[f"{key}.port_a"])
            port_b = Port(params[f"{key}.port_b"])
            load_side = LoadSide(params[f"{key}.load_side"])
        except KeyError as exc:
            raise ValveModeError(f"mode table: parameter {exc.args[0]} is missing") from None
        except ValueError as exc:
            raise ValveModeError(f"mode table entry {key}: {exc}") from None
        modes.append(ValveMode(n, name, pattern, port_a, port_b, load_side))
    return ValveModeTable(modes)


MODE_PARAMETER_FIELDS = ("name", "pattern", "port_a", "port_b", "load_side")
"""Per-mode parameter names under `valve_modes.mode<N>.`"""


def default_mode_table() -> ValveModeTable:
    """The mode table of config/valve_modes.yaml (for scripts, benchmarks and tests)."""
    from .config_files import read_defaults
    return table_from_parameters(read_defaults("default", ["valve_modes.yaml"]))
