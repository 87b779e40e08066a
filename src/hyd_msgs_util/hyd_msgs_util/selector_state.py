"""What the rig's edge nodes know of the selector, and whether the rig may be moved now (issue 12,
rule 7: things that move the rig are refused while it runs). No rclpy import.

The selector publishes its state on /hyd/safety/state (contract.SAFETY_STATE: a
diagnostic_msgs/DiagnosticStatus, transient local) with the values `stopped` ("True"/"False"),
`mode` (1..5) and `returning` ("True"/"False") among others (which this module ignores). A reset of
the simulated rig, zeroing the encoder or changing its offset or the initial position all make
the piston jump in the controller's eyes (the sample's x changes without a motion): they are
allowed only while the selector holds the rig -- in mode 2 and not returning to the start -- or
has an all-stop latched. Fail closed: no state heard yet, or one that cannot be read, refuses.
`SelectorWatch` is what each edge node (simulator, virtual rig, I/O bridge) keeps of it, with the
line to log when whether the rig may be moved changes.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from .valve_modes import ALL_STOP_MODE, MODE_NUMBERS

NO_STATE = "no selector state heard"
HELD_AFTER_RESET = "lockstep: held at this sample until the selector runs"
"""What a lockstep simulator's reset reply says when it holds the loop (no period passes) until
the selector leaves idle: a session then starts its trajectory first (RigSession.start_trajectory),
and a run's every period is the same, whenever the requests came."""
RIG_RUNS = "the rig runs"
"""The two refusals' opening words (a session that has just put the selector to mode 2 asks
again while the node it asks has not heard that yet)."""
"""How every refusal for want of a (readable) selector state begins."""


@dataclass(frozen=True)
class SelectorState:
    """The selector's state as an edge node sees it; `problem` != '' if none could be read."""

    stopped: bool = False
    mode: int = 0
    returning: bool = False
    problem: str = ""
    manual: bool = True
    """Manual override on; a state without the key counts as manual (fail closed)."""

    def describe(self) -> str:
        """'mode 2', 'mode 3 (returning)', 'all-stop latched' or the problem (for logs)."""
        if self.problem:
            return f"{NO_STATE}: {self.problem}"
        if self.stopped:
            return "all-stop latched"
        return f"mode {self.mode}" + (" (returning)" if self.returning else "")


UNHEARD = SelectorState(problem="nothing on /hyd/safety/state yet")
"""A node's state before the selector's first message (fail closed)."""


def _flag(values: Mapping[str, str], key: str) -> bool:
    text = values.get(key)
    if text not in ("True", "False"):
        raise ValueError(f"{key} = {text!r}, not 'True' or 'False'")
    return text == "True"


def state_from_values(values: Mapping[str, str]) -> SelectorState:
    """The state from a safety status's key/values; a malformed one gives a state with `problem`
    set (never an exception: a node must go on refusing, not crash)."""
    try:
        stopped = _flag(values, "stopped")
        returning = _flag(values, "returning")
        text = values.get("mode")
        try:
            mode = int(text) if text is not None else None
        except ValueError:
            mode = None
        if mode not in MODE_NUMBERS:
            raise ValueError(f"mode = {text!r}, not one of {', '.join(map(str, MODE_NUMBERS))}")
    except ValueError as exc:
        return SelectorState(problem=f"malformed state on /hyd/safety/state: {exc}")
    return SelectorState(stopped=stopped, mode=mode, returning=returning,
                         manual=values.get("manual") != "False")


def state_from_status(status: Any) -> SelectorState:
    """The state from a diagnostic_msgs/DiagnosticStatus (anything with `values` of key/value
    pairs); see state_from_values."""
    try:
        values = {str(kv.key): str(kv.value) for kv in status.values}
    except (AttributeError, TypeError) as exc:
        return SelectorState(problem=f"malformed state on /hyd/safety/state: {exc}")
    return state_from_values(values)


def rig_may_be_moved(state: SelectorState) -> str:
    """'' if the rig may be moved now (reset, encoder zeroing, offset or initial position), else
    the reason it may not."""
    if state.problem:
        return f"{NO_STATE}: {state.problem} (allowed only with the selector in mode 2 or latched)"
    if state.stopped:
        return ""
    if state.mode == ALL_STOP_MODE and not state.returning:
        return ""
    return (f"{RIG_RUNS}: the selector is in {state.describe()} (allowed only in mode 2, not "
            f"returning, or with an all-stop latched)")


def controller_drives_pump(state: SelectorState, mode: int) -> str:
    """'' if the controller's command reaches the pump in its `mode` now (no all-stop, no manual
    override, not returning, the selector in `mode`), else why not -- what a controller's
    adaptation must know before it learns from what the rig does (fail closed)."""
    if state.problem:
        return f"{NO_STATE}: {state.problem}"
    if state.stopped:
        return "all-stop latched"
    if state.manual:
        return "manual override"
    if state.returning or state.mode != mode:
        return f"selector in {state.describe()}, not mode {mode}"
    return ""


class SelectorWatch:
    """The selector's state as the rig's edge knows it (rule 7); `moves` names what it guards,
    for the log line ('reset, initial.x, encoder offset')."""

    def __init__(self, moves: str):
        self.moves = moves
        self.state: SelectorState = UNHEARD

    def refusal(self) -> str:
        """'' if the rig may be moved now, else why not."""
        return rig_may_be_moved(self.state)

    def update(self, state: SelectorState) -> tuple[str, str]:
        """A state heard; (level, line) to log -- level 'warning' (a problem: log it throttled),
        'info' (the first state, or a change of whether the rig may be moved) or '' (nothing)."""
        first, before = self.state is UNHEARD, rig_may_be_moved(self.state)
        self.state = state
        after = rig_may_be_moved(state)
        if state.problem:
            return "warning", f"{after}: moving the rig refused"
        if first or bool(before) != bool(after):
            # rare (a mode change, a stop): the operator sees when the rig may be moved
            return "info", (f"selector {state.describe()}: moving the rig "
                            + ("refused from now on" if after else "allowed") + f" ({self.moves})")
        return "", ""
