"""The desk's dead-man for manual jogging. No rclpy import.

A page sends a jog message (the command in volts) every JOG_REPEAT_S while the operator holds a
jog button, and a release when it is let go. The desk's manual command is that value only while
the holds keep coming: a closed tab or a lost websocket (`drop`), a frozen browser or a dead
browser process (no hold within `hold_timeout_s` of wall time) make it 0 V -- and a page whose
holds lapsed is tripped: its later holds are refused until it releases (button up) and presses
again, so a browser that stalls and resumes cannot restart the piston by itself. The desk sends its
manual command every `send_period_s` and at once on a change; the selector's own manual dead-man
(safety.manual_timeout_s) stands behind it if the desk itself dies.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

JOG_REPEAT_S = 0.05
"""How often a page repeats a held jog [s of wall time] (the page's script uses this value)."""


@dataclass
class DeadMan:
    """Which page holds a jog, with what command, until when."""

    hold_timeout_s: float = 0.12     # s of wall time without a hold: 0 V
    u_max: float = 10.0              # V, the pump command's range
    holder: Optional[str] = None     # the page (connection id) that holds the jog
    u: float = 0.0                   # V while held
    deadline: float = -math.inf      # wall time [s] the hold ends unless repeated
    released: list = field(default_factory=list)   # (when, why) of the last releases, for the log
    tripped: set = field(default_factory=set)      # pages whose holds lapsed: refused until released

    def hold(self, page: str, u: float, now: float) -> str:
        """A page holds the jog at `u` [V] at wall time `now` [s]; '' or why refused (the
        command is then 0 V). One page at a time: another page's hold is refused while it lasts."""
        if not math.isfinite(u):
            self._release(now, f"non-finite jog command from {page}")
            return f"jog command not finite ({u})"
        if abs(u) > self.u_max:
            self._release(now, f"jog command {u:+.2f} V beyond the range from {page}")
            return f"jog command {u:+.2f} V outside +-{self.u_max:g} V"
        if self.holder == page and now > self.deadline:
            # its repeats lapsed before this one came, whether or not a tick saw it meanwhile
            self.command(now)
        if page in self.tripped:
            return "the jog's dead-man tripped (its repeats stopped): let go and press again"
        if self.holder is not None and self.holder != page and now <= self.deadline:
            return "another page holds the jog"
        self.holder, self.u, self.deadline = page, float(u), now + self.hold_timeout_s
        return ""

    def release(self, page: str, now: float, why: str = "released") -> None:
        """The page let go (button up, page hidden, websocket closed): it may press again."""
        self.tripped.discard(page)
        if self.holder == page:
            self._release(now, why)

    def _release(self, now: float, why: str) -> None:
        if self.holder is not None:
            self.released = (self.released + [(now, why)])[-5:]
        self.holder, self.u, self.deadline = None, 0.0, -math.inf

    def command(self, now: float) -> float:
        """The manual command [V] at wall time `now`: the held value, or 0 V once the holds
        stopped coming."""
        if self.holder is not None and now > self.deadline:
            self.tripped.add(self.holder)
            self._release(now, f"no hold from {self.holder} for {self.hold_timeout_s:g} s")
        return self.u
