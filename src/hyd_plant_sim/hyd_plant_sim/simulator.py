"""The simulated rig as a whole, independent of ROS: plant + sensors + valve modes + command checks.

`RigSimulator` is what the simulator node drives. It holds the last valid actuator commands
(refusing non-finite and out-of-range ones with a reason; the previous value then holds), maps the
valve pattern to the ports of the mode table (a pattern in no mode blocks both ports: fail closed),
advances the plant one period at a time and produces the measured sample. Sample stamps are the
nominal sampling instants, origin + k * period in integer nanoseconds (as hardware-timed sampling
gives them), so they never drift; the origin is 0 in lockstep and the clock time at start or reset
in real time. No rclpy import.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Optional

from hyd_msgs_util.sample import MeasuredSample
from hyd_msgs_util.units import PA_PER_BAR, S_PER_NS
from hyd_msgs_util.valve_modes import (Pattern, ValveMode, ValveModeError, ValveModeTable,
                                       pattern_to_str, validate_pattern)

from .plant_model import PlantModel, PlantState, Ports, rest_state
from .rig_params import RigParams
from .sensors import SensorConfig, SensorModel

LOAD_SETPOINT_MAX = 315.0 * PA_PER_BAR
"""DBE 6 proportional relief valve range (T10); the 250 bar system limit is the selector's to enforce."""


@dataclass(frozen=True, slots=True)
class InitialConditions:
    """Where a run starts: piston at rest at `x` [m], load pressure `p_l` [Pa], chamber B at `p_b` [Pa]."""

    x: float
    p_l: float
    p_b: float
    pattern: Pattern


@dataclass
class CommandCounters:
    """How many commands were taken and refused, per kind (for diagnostics)."""

    accepted: dict[str, int] = field(default_factory=lambda: {"pump": 0, "valves": 0, "load": 0})
    refused: dict[str, int] = field(default_factory=lambda: {"pump": 0, "valves": 0, "load": 0})
    last_refusal: str = ""


class RigSimulator:
    """Plant, sensors and command handling of the simulated rig, stepped at a fixed period."""

    def __init__(self, prm: RigParams, sensors: SensorConfig, modes: ValveModeTable,
                 initial: InitialConditions, period_ns: int, substeps: int = 1):
        if period_ns <= 0 or substeps < 1:
            raise ValueError("period must be > 0 and substeps >= 1")
        self.prm = prm
        self.modes = modes
        self.period_ns = int(period_ns)
        self.substeps = int(substeps)
        self._h = self.period_ns * S_PER_NS / self.substeps
        self.sensors = SensorModel(sensors)
        self.counters = CommandCounters()
        self.initial = initial
        self.plant = PlantModel(prm, PlantState(0, 0, prm.Po, prm.Po, 0, 0, 0))
        self.reset()

    # ------------------------------------------------------------------ run control
    def reset(self, initial: Optional[InitialConditions] = None,
              origin_ns: int = 0) -> MeasuredSample:
        """Back to the initial state (optionally new initial conditions); plant time 0, stamps
        from `origin_ns` on; the noise stream restarts. Commanded valves and load setpoint stay
        (initial.pattern and initial.p_l apply to them only until the first command)."""
        if initial is not None:
            self.initial = initial
        init = self.initial
        self.origin_ns = int(origin_ns)
        self.step_count = 0
        self.u = 0.0  # the pump command restarts at 0 V; valves and load setpoint are commanded from
        #               outside (the selector) and keep their last commanded values
        if not self.counters.accepted["valves"]:
            self.pattern: Pattern = validate_pattern(init.pattern)
        ports, self.mode = self._ports_for(self.pattern)
        state = rest_state(self.prm, init.x, init.p_l, ports, p_b=init.p_b)
        self.plant.set_state(state)
        self.plant.set_ports(ports)
        if not self.counters.accepted["load"]:
            self.plant.p_l_setpoint = init.p_l
        self.sensors.reseed(self.sensors.config.seed)
        self.last_sample = self.sensors.measure(self.plant.state, self.origin_ns)
        return self.last_sample

    @property
    def time_ns(self) -> int:
        """Plant time since the last reset [ns]."""
        return self.step_count * self.period_ns

    @property
    def stamp_ns(self) -> int:
        """Stamp of the current sample: origin + plant time [ns]."""
        return self.origin_ns + self.step_count * self.period_ns

    def restamp(self, origin_ns: int) -> MeasuredSample:
        """Move the stamp origin so that the current sample is stamped `origin_ns` + plant time,
        without touching the plant or the commands; the re-stamped current sample."""
        self.origin_ns = int(origin_ns) - self.time_ns
        self.last_sample = dataclasses.replace(self.last_sample, stamp_ns=self.stamp_ns)
        return self.last_sample

    def slip(self, periods: int) -> None:
        """Move the stamp origin on by `periods` without advancing the plant (a real-time simulator
        that fell too far behind the wall clock: the gap shows as missing stamps)."""
        self.origin_ns += int(periods) * self.period_ns

    def step(self) -> MeasuredSample:
        """Advance one period with the held commands; return the new measured sample."""
        for _ in range(self.substeps):
            self.plant.step(self.u, self._h)
        self.step_count += 1
        self.last_sample = self.sensors.measure(self.plant.state, self.stamp_ns)
        return self.last_sample

    def lockstep(self, stamp_ns: int, u: float) -> Optional[MeasuredSample]:
        """Lockstep: a pump command answering the current sample advances one period.

        Returns the new sample, or None if the command answers another sample (stale or duplicate:
        ignored, so a re-sent sample answered twice still advances once). A refused value still
        advances time, with the last valid voltage held, as in real-time mode.
        """
        if stamp_ns != self.last_sample.stamp_ns:
            return None
        self.command_pump(u)
        return self.step()

    def truth(self) -> tuple[float, ...]:
        """The true state (x, v, p_A, p_B, p_L, alpha, alpha_dot), SI."""
        return self.plant.state_tuple()

    # ------------------------------------------------------------------ commands
    def command_pump(self, u: float) -> str:
        """Set the pump valve voltage [V]; '' if taken, else why it was refused (old value holds)."""
        if not isinstance(u, (int, float)) or not math.isfinite(u):
            return self._refuse("pump", f"pump voltage {u!r} is not finite")
        if abs(u) > self.prm.u_max:
            return self._refuse("pump", f"pump voltage {u:.4g} V is outside +-{self.prm.u_max:g} V")
        self.u = float(u)
        self.counters.accepted["pump"] += 1
        return ""

    def command_valves(self, pattern) -> str:
        """Set the valve pattern V0..V6; '' if taken (a pattern in no mode blocks the ports)."""
        try:
            pat = validate_pattern(pattern)
        except ValveModeError as exc:
            return self._refuse("valves", str(exc))
        self.pattern = pat
        ports, self.mode = self._ports_for(pat)
        self.plant.set_ports(ports)
        self.counters.accepted["valves"] += 1
        return ""

    def command_load(self, p: float) -> str:
        """Set the load pressure setpoint [Pa abs]; '' if taken, else the reason."""
        if not isinstance(p, (int, float)) or not math.isfinite(p):
            return self._refuse("load", f"load pressure setpoint {p!r} is not finite")
        if not 0.0 <= p <= LOAD_SETPOINT_MAX:
            return self._refuse("load", f"load pressure setpoint {p / PA_PER_BAR:.4g} bar is outside "
                                        f"[0, {LOAD_SETPOINT_MAX / PA_PER_BAR:g}] bar")
        self.plant.p_l_setpoint = max(float(p), self.prm.p_floor)
        self.counters.accepted["load"] += 1
        return ""

    # ------------------------------------------------------------------ helpers
    def _ports_for(self, pattern: Pattern) -> tuple[Ports, Optional[ValveMode]]:
        mode = self.modes.mode_for_pattern(pattern)
        if mode is None:
            return Ports.blocked(), None
        return Ports(mode.port_a, mode.port_b, mode.load_side), mode

    def _refuse(self, kind: str, reason: str) -> str:
        self.counters.refused[kind] += 1
        self.counters.last_refusal = reason
        return reason

    def describe_mode(self) -> str:
        """'mode 1 (working cylinder forward)' or 'pattern 0000000 (no mode: ports blocked)'."""
        if self.mode is None:
            return f"pattern {pattern_to_str(self.pattern)} (no mode: ports blocked)"
        return f"mode {self.mode.number} ({self.mode.name})"
