"""What the I/O bridge writes to the rig's outputs: the selector's newest actuator commands, judged
at this edge. No rclpy import.

`ActuatorOutputs` is filled from the ROS thread (the actuator topics) and read by the I/O thread
(one output image a period); a Condition guards it, and wakes a lockstep cycle waiting for the
answer to its sample.
- Each command is checked against the converter's range (register_map.output_problem): one the
  outputs cannot carry is refused with the reason -- not written, the last valid one holds.
- Outputs are written only once the selector has sent the valve pattern and the load setpoint;
  until then there is no output image (the transactions only read; the module keeps its
  power-up outputs).
- Lockstep: pump commands are kept by the stamp they answer (the 64 newest), so that a later
  command for another stamp -- the selector's reply to a mode request, a re-answer of an earlier
  sample -- does not hide the answer to the present sample.
- Real time, rule 3 of issue 12: the pump command's age (hyd_msgs_util.command_age) -- no valid
  pump command for `actuator_timeout_s` and the image carries 0 V and the mode-2 pattern (the
  load setpoint stays) until the next one.
- Full scale (rule 8): an image the converter cannot carry (a command that passed the checks, a
  map whose gains do not suit it) is never clipped: 0 V and mode 2 instead, with the reason once
  while the refusal lasts.
"""
from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import Callable, Optional

from hyd_msgs_util.command_age import CommandAgeLimit
from hyd_msgs_util.valve_modes import ALL_STOP_MODE, Pattern, default_mode_table

from .register_map import RegisterMap, RegisterMapError

ANSWERS_KEPT = 64
"""Lockstep: answers held by stamp (a few periods of the selector's replies are plenty)."""


@dataclass
class Image:
    """An output image for one transaction; `refused` != '' the first period the commands could
    not be encoded (0 V and mode 2 written instead: log it and request an all-stop, once)."""

    registers: Optional[list[int]]
    refused: str = ""


class ActuatorOutputs:
    """The bridge's actuator outputs (see module docstring); times in s on a steady clock."""

    def __init__(self, rmap: RegisterMap, actuator_timeout_s: float, lockstep: bool):
        self.rmap, self.lockstep = rmap, lockstep
        self.cv = threading.Condition()
        self.all_stop_pattern: Pattern = default_mode_table().mode(ALL_STOP_MODE).pattern
        # until the selector says otherwise, 0 V and mode 2 (fail closed)
        self.u = 0.0
        self.pattern: Pattern = self.all_stop_pattern
        self.load = 0.0
        self.answers: "OrderedDict[int, float]" = OrderedDict()
        self.have = {"valves": False, "load": False}
        self.age = CommandAgeLimit(actuator_timeout_s)
        self.refused_outputs = 0
        self._output_refused = False

    # ------------------------------------------------------------------ from the selector
    def pump(self, stamp_ns: int, u: float, now_s: float) -> tuple[str, bool]:
        """A pump command [V] answering the sample stamped `stamp_ns`: (refusal or '', True if
        it ends an actuator timeout)."""
        problem = self.rmap.output_problem(u=u)
        if problem:
            return f"pump command refused: {problem}", False
        with self.cv:
            self.u = u
            self.answers[stamp_ns] = u
            while len(self.answers) > ANSWERS_KEPT:
                self.answers.popitem(last=False)
            cleared = not self.lockstep and self.age.fresh(now_s)
            self.cv.notify_all()
        return "", cleared

    def valves(self, pattern: Pattern) -> None:
        """A (valid) valve pattern V0..V6."""
        with self.cv:
            self.pattern = pattern
            self.have["valves"] = True

    def load_setpoint(self, p: float) -> str:
        """A load pressure setpoint [Pa]: refusal or ''."""
        problem = self.rmap.output_problem(load_pressure=p)
        if problem:
            return f"load setpoint refused: {problem}"
        with self.cv:
            self.load = p
            self.have["load"] = True
        return ""

    # ------------------------------------------------------------------ lockstep answers
    def wait_answer(self, stamp_ns: int, timeout_s: float,
                    stopped: Callable[[], bool]) -> Optional[float]:
        """Lockstep: the pump voltage answering the sample stamped `stamp_ns`, waited for up to
        `timeout_s` (or until `stopped()`); None if none came -- never the newest command for
        another stamp. Answers held for later stamps -- not sent yet: an old run's -- are
        dropped."""
        with self.cv:
            self.cv.wait_for(lambda: stamp_ns in self.answers or stopped(), timeout=timeout_s)
            u = self.answers.get(stamp_ns)
            for later in [k for k in self.answers if k > stamp_ns]:
                del self.answers[later]
        return u

    def forget_answers(self) -> None:
        """Lockstep, the rig restarted (a reset): answers held for the old run's stamps would be
        taken for answers to the new run's samples of the same stamps."""
        with self.cv:
            self.answers.clear()

    def wake(self) -> None:
        """Wake a waiting cycle (a stop)."""
        with self.cv:
            self.cv.notify_all()

    def held_stamps(self) -> list[int]:
        with self.cv:
            return list(self.answers)

    # ------------------------------------------------------------------ the output image
    def image(self, answer_step: int, u: Optional[float] = None) -> Image:
        """The output image (pump voltage `u`, default the newest command), or none while the
        outputs are not yet known (read only)."""
        with self.cv:
            if not all(self.have.values()):
                return Image(None)
            try:
                regs = self.rmap.encode_outputs(answer_step, self.u if u is None else u,
                                                self.load, self.pattern)
                self._output_refused = False
                return Image(regs)
            except RegisterMapError as exc:
                reason = str(exc)
            load = self.load
        self.refused_outputs += 1
        first, self._output_refused = not self._output_refused, True
        return Image(self._safe(answer_step, load), reason if first else "")

    def image_realtime(self, answer_step: int, now_s: float) -> tuple[Image, bool]:
        """Real time: (the output image -- 0 V and mode 2, load setpoint as commanded, while the
        pump command is older than the limit -- True exactly when a timeout begins now)."""
        with self.cv:
            started = self.age.check(now_s)
            timed_out = self.age.timed_out
            load, ready = self.load, all(self.have.values())
        if not timed_out:
            return self.image(answer_step), started
        if not ready:
            return Image(None), started   # never driven yet: the power-up outputs stay
        return Image(self.rmap.encode_outputs(answer_step, 0.0, load, self.all_stop_pattern)), started

    def _safe(self, answer_step: int, load: float) -> list[int]:
        try:
            return self.rmap.encode_outputs(answer_step, 0.0, load, self.all_stop_pattern)
        except RegisterMapError:  # the load setpoint itself: 0 Pa too
            return self.rmap.encode_outputs(answer_step, 0.0, 0.0, self.all_stop_pattern)
