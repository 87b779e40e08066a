"""The I/O bridge's cycle: one Modbus transaction a period, from the rig's input image to the
sample contract and from the selector's commands to the output image. No rclpy import.

`IoCycle` runs in the bridge's I/O thread (modbus_link.run_with_reconnect calls `session` once
per connection) and tells a `BridgeSink` -- the node's ROS side -- what to publish, what to
request and what to log:
- the inputs arrive in SI (register_map.py); the sample is x = x_raw - `offset` [m] and the rest
  as read; an analogue input at full scale is NaN in it, after an all-stop request naming the
  sensor (once per episode, until it reads in range again) -- so the selector latches that cause
  and not the NaN's "not finite";
- real time: paced at the period (Pacer); a sample goes out only when the rig's step counter
  moved (`stale_polls` polls without a move: an all-stop request, a stale sample is never sent as
  fresh); stamped by the step counter on the period grid, anchored at the first read after a
  connect and re-anchored if it drifts MAX_DRIFT_NS from the reads; the output image follows
  rule 3 (bridge_outputs.ActuatorOutputs: 0 V and mode 2 while the pump command is too old);
- lockstep: the sample is stamped step x period; the cycle waits for the pump command answering
  it (`lockstep_resend_s`, then the sample is read and sent again) and writes it; the rig steps and
  the same transaction reads the next sample;
- a lost connection: an all-stop request (none if never connected: nothing has moved), no
  samples, nothing old sent as fresh after the reconnect.
"""
from __future__ import annotations

import threading
import time
from typing import Any, Mapping, Optional, Protocol

from hyd_msgs_util.sample import MeasuredSample
from hyd_msgs_util.units import S_PER_NS

from .bridge_outputs import ActuatorOutputs, Image
from .modbus_link import ModbusLink
from .register_map import RawInputs, RegisterMap

MAX_DRIFT_NS = 50_000_000
"""Real time: stamps from the rig's step counter that drift this far from the reads re-anchor
(a new clock: the controller restarts its observers). Half the controller's 0.1 s stale limit;
a rig process that stalls for less keeps its clock. (A real I/O module's crystal at 50 ppm
drifts that far in about 17 minutes.)"""
RESYNC_S = 0.1
"""Real time: a cycle this far behind its schedule (the process was stopped) starts afresh."""
THROTTLE_S = 1.0
"""A repeated warning (a re-anchored clock, an unanswered lockstep sample) is logged at most once
in this long [s], per kind."""


class BridgeSink(Protocol):
    """The ROS side of the cycle (bridge_node.py); called from the I/O thread."""

    def publish_sample(self, sample: MeasuredSample) -> None: ...
    def request_all_stop(self, reason: str) -> None: ...
    def log(self, level: str, text: str) -> None:
        """`level`: 'error', 'warning' or 'info'."""
    def now_ns(self) -> int: ...


class Throttle:
    """At most one line per kind in `interval_s` (steady clock)."""

    def __init__(self, interval_s: float = THROTTLE_S):
        self.interval_s = interval_s
        self._last: dict[str, float] = {}

    def due(self, kind: str) -> bool:
        now = time.monotonic()
        last = self._last.get(kind)
        if last is not None and now - last < self.interval_s:
            return False
        self._last[kind] = now
        return True


class Pacer:
    """Real time: sleeps until the next period of a fixed schedule (no drift)."""

    def __init__(self, period_s: float):
        self.period_s = period_s
        self.next_t = time.monotonic()

    def wait(self) -> None:
        self.next_t += self.period_s
        pause = self.next_t - time.monotonic()
        if pause > 0:
            time.sleep(pause)
        elif pause < -RESYNC_S:
            self.next_t = time.monotonic()  # far behind: resynchronise


class IoCycle:
    """The bridge's I/O cycle (see module docstring). `settings`: the node's live parameter
    values (stale_polls, lockstep_resend_s are read when used)."""

    def __init__(self, rmap: RegisterMap, outputs: ActuatorOutputs, sink: BridgeSink,
                 period_ns: int, lockstep: bool, offset_m: float, settings: Mapping[str, Any],
                 throttle_s: float = THROTTLE_S):
        """`throttle_s`: at most one repeated warning of a kind per this many seconds."""
        self.rmap, self.outputs, self.sink = rmap, outputs, sink
        self.period_ns, self.lockstep, self.settings = period_ns, lockstep, settings
        self.offset = offset_m
        """Raw encoder reading at x = 0 [m]."""
        self.stop = threading.Event()
        self.last: Optional[RawInputs] = None
        """The newest input image published (None before, or since a lost connection)."""
        self.connected = False
        self.last_error = ""
        self.rtt_max_s = 0.0
        self.over: tuple[str, ...] = ()   # the channels over range in the last sample
        self._anchor: Optional[tuple[int, int]] = None  # real time: (step, stamp [ns]) of the grid
        self._throttle = Throttle(throttle_s)
        self.stats: dict[str, Any] = {
            "refused_commands": 0, "transactions": 0, "samples": 0, "errors": 0, "reconnects": 0,
            "stale_polls": 0, "resends": 0, "actuator_timeouts": 0,
            "actuator_timeout_active": False, "actuator_timeout_cause": "",
            "actuator_timeout_at_ns": 0, "over_range_episodes": 0, "over_range_samples": 0}

    # ------------------------------------------------------------------ the connection
    def on_connect(self) -> None:
        self.connected = True
        if self.stats["reconnects"] or self.last_error:
            self.sink.log("info", "Modbus connection (re)established")

    def on_retry(self) -> None:
        self.stats["reconnects"] += 1

    def on_lost(self, why: str) -> None:
        self.stats["errors"] += 1
        if self.connected:
            self.sink.log("error", f"Modbus connection lost ({why}): all-stop requested, reconnecting")
            self.sink.request_all_stop(f"Modbus connection lost ({why})")
        elif not self.last_error:
            # Never connected (the rig's I/O not up yet, as at a graph's start): no sample has
            # gone out, so nothing can move -- an idle selector refuses to leave mode 2 without
            # samples, a running one trips on their timeout. No all-stop request: it would
            # latch a fresh graph for a start-up order (issue 12 rule 4).
            self.sink.log("warning", f"no Modbus connection yet ({why}): no samples; retrying")
        self.connected = False
        self.last_error = why
        self.last = None    # nothing old is ever sent as fresh after a reconnect
        self._anchor = None  # a new connection starts a new sample clock

    def session(self, link: ModbusLink) -> None:
        """One connection's cycles, until a stop (returns) or a failed transaction (raises)."""
        (self._run_lockstep if self.lockstep else self._run_realtime)(link)

    def transact(self, link: ModbusLink, image: Optional[list[int]]) -> RawInputs:
        t0 = time.perf_counter()
        inp = link.transact(image)
        self.rtt_max_s = max(self.rtt_max_s, time.perf_counter() - t0)
        self.stats["transactions"] += 1
        return inp

    # ------------------------------------------------------------------ inputs -> sample
    def publish_inputs(self, inp: RawInputs, stamp_ns: int) -> MeasuredSample:
        """The sample of input image `inp`, stamped `stamp_ns`, out (after any over-range stop)."""
        self._check_over_range(inp)
        s = MeasuredSample(stamp_ns=stamp_ns, x=inp.x_raw - self.offset, p_a=inp.p_a, p_b=inp.p_b,
                           p_l=inp.p_l, alpha=inp.alpha, end_left=inp.end_left,
                           end_right=inp.end_right, x_raw=inp.x_raw)
        self.sink.publish_sample(s)
        self.stats["samples"] += 1
        return s

    def _check_over_range(self, inp: RawInputs) -> None:
        if inp.over_range:
            self.stats["over_range_samples"] += 1
        for channel in inp.over_range:
            if channel in self.over:
                continue  # the same episode: said once
            self.stats["over_range_episodes"] += 1
            reason = self.rmap.over_range_text(channel)
            self.sink.log("error", f"{reason}: published as NaN, all-stop requested")
            self.sink.request_all_stop(reason)
        for channel in self.over:
            if channel not in inp.over_range:
                self.sink.log("info", f"{channel} reads in range again")
        self.over = inp.over_range

    def stamp_of(self, step: int) -> int:
        """Real time: the sampling instant of the rig's step `step` on the anchored grid [ns]."""
        now = self.sink.now_ns()
        if self._anchor is not None:
            stamp = self._anchor[1] + (step - self._anchor[0]) * self.period_ns
            if step >= self._anchor[0] and abs(stamp - now) <= MAX_DRIFT_NS:
                return stamp
            if self._throttle.due("re-anchored"):
                self.sink.log("warning", f"sample clock re-anchored: the rig's step {step} is "
                                         f"{(stamp - now) * 1e-6:+.1f} ms from this PC's clock")
        self._anchor = (step, now)
        return now

    # ------------------------------------------------------------------ commands -> outputs
    def image(self, answer_step: int, u: Optional[float] = None) -> Optional[list[int]]:
        """The output image to write (None: read only); a refused one said once."""
        return self._said(self.outputs.image(answer_step, u))

    def image_realtime(self, answer_step: int) -> Optional[list[int]]:
        """Real time: the output image under rule 3; a timeout that begins now said once, with
        the moment the outputs went to 0 V on this PC's clock (for the figure kill -> 0 V)."""
        image, started = self.outputs.image_realtime(answer_step, time.monotonic())
        if started:
            age = self.outputs.age
            self.stats.update(actuator_timeouts=age.count, actuator_timeout_active=True,
                              actuator_timeout_cause=age.cause,
                              actuator_timeout_at_ns=self.sink.now_ns())
            self.sink.log("error", f"actuator timeout: {age.cause}")
        return self._said(image)

    def _said(self, image: Image) -> Optional[list[int]]:
        if image.refused:
            self.sink.log("error", f"{image.refused}: 0 V and mode 2 written, all-stop requested")
            self.sink.request_all_stop(image.refused)
        return image.registers

    # ------------------------------------------------------------------ the loops
    def _run_lockstep(self, link: ModbusLink) -> None:
        resend = self.settings["lockstep_resend_s"]
        inp = self.transact(link, None)
        last_step = -1
        while not self.stop.is_set():
            if inp.step < last_step:
                self.outputs.forget_answers()  # the rig restarted (a reset)
            last_step = inp.step
            self.last = inp
            stamp = inp.step * self.period_ns
            self.publish_inputs(inp, stamp)
            u = self.outputs.wait_answer(stamp, resend, self.stop.is_set)
            if u is None and self.stop.is_set():
                break  # closing: no answer is written for it
            if u is None:
                self.stats["resends"] += 1
                if self._throttle.due("unanswered"):
                    self.sink.log("warning", f"lockstep: no answer to the sample of step {inp.step} "
                                             f"within {resend:g} s: sending it again (answers held "
                                             f"for stamps {self.outputs.held_stamps()[-3:]})")
                inp = self.transact(link, None)  # send it again (or the rig was reset meanwhile)
                continue
            inp = self.transact(link, self.image(inp.step, u))

    def _run_realtime(self, link: ModbusLink) -> None:
        stale = 0
        step: Optional[int] = None
        pacer = Pacer(self.period_ns * S_PER_NS)
        while not self.stop.is_set():
            pacer.wait()
            inp = self.transact(link, self.image_realtime(step or 0))
            if inp.step != step:
                step, stale = inp.step, 0
                self.last = inp
                self.publish_inputs(inp, self.stamp_of(inp.step))
                continue
            stale += 1
            self.stats["stale_polls"] += 1
            if stale == self.settings["stale_polls"]:
                self.sink.log("error", "input image stale: the rig's step counter stopped")
                self.sink.request_all_stop("input image stale")
