"""The simulated rig's safety edge (issue 12), shared by the simulator node and the virtual rig.
No rclpy import. (Rule 7's SelectorWatch, shared with the I/O bridge, is in
hyd_msgs_util.selector_state.)

- `ActuatorEdge`, rule 3 (a dead selector leaves no voltage on the outputs): the pump command has
  an age limit of its own (hyd_msgs_util.command_age). A valid pump command older than the limit
  on the steady clock puts the pump at 0 V and the valves in mode 2 (the load setpoint stays);
  valve patterns that come meanwhile are held, and the next valid pump command applies the newest
  of them again. Before the first pump command nothing is judged.
"""
from __future__ import annotations

from typing import Optional, Sequence

from hyd_msgs_util.command_age import CommandAgeLimit
from hyd_msgs_util.valve_modes import Pattern, ValveModeError, validate_pattern

from .simulator import RigSimulator


class ActuatorEdge:
    """Rule 3 on a RigSimulator's commands (see module docstring); times in s on a steady clock."""

    def __init__(self, sim: RigSimulator, limit_s: float, all_stop_pattern: Pattern):
        self.sim = sim
        self.age = CommandAgeLimit(limit_s)
        self.all_stop_pattern = all_stop_pattern
        self.commanded_pattern: Optional[Pattern] = None
        """The newest valid pattern received (applied unless held in mode 2)."""
        self.timeout_stamp_ns: Optional[int] = None
        """Sample stamp at which the newest timeout began (the next step is the first at 0 V)."""

    def pump(self, u: float, now_s: float) -> tuple[str, bool]:
        """A pump command [V] at `now_s`: (refusal reason or '', True if it ends a timeout --
        then the newest commanded pattern applies again)."""
        reason = self.sim.command_pump(u)
        if reason:
            return reason, False
        if not self.age.fresh(now_s):
            return "", False
        if self.commanded_pattern is not None:
            self.sim.command_valves(self.commanded_pattern)
        return "", True

    def valves(self, pattern: Sequence[int]) -> tuple[str, bool]:
        """A valve pattern V0..V6: (refusal reason or '', True if held in mode 2 by a timeout)."""
        try:
            valid = validate_pattern(list(pattern))
        except ValveModeError:
            valid = None
        if self.age.timed_out and valid is not None:
            self.commanded_pattern = valid  # applied with the next fresh pump command
            return "", True
        reason = self.sim.command_valves(list(pattern))
        if not reason:
            self.commanded_pattern = valid
        return reason, False

    def check(self, now_s: float) -> bool:
        """Judge the pump command's age at `now_s`; True exactly when a timeout begins: the pump
        is then at 0 V and the valves in mode 2 (log `self.age.cause` once, report at once)."""
        if not self.age.check(now_s):
            return False
        self.sim.u = 0.0  # not a command received: set directly, the pump counters stay honest
        if self.commanded_pattern is None:
            self.commanded_pattern = self.sim.pattern  # none received: the one in effect returns
        self.sim.command_valves(self.all_stop_pattern)
        self.timeout_stamp_ns = self.sim.stamp_ns
        return True
