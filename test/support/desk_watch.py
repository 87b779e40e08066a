"""What the control desk's tests and benchmark watch on DDS while a browser drives the desk: the
selector's state, the manual command and the samples, each stamped as it arrives; and the two
latencies issue 14 names (click -> latched state, browser gone -> manual 0 V)."""
from __future__ import annotations

import contextlib
import os
import threading
import time
from dataclasses import dataclass
from typing import Optional

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.task import Future
from selenium.webdriver.common.action_chains import ActionChains
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from hyd_backstepping.experiments.acceptance import LOAD_PRESSURE
from hyd_backstepping.experiments.session import RigSession
from hyd_backstepping.graph.spec import graph_nodes
from hyd_backstepping.graph.start import start_node
from hyd_msgs_util import contract, diagnostics, messages
from hyd_msgs_util.launcher import NodeProcess, ProcessGroup

from . import browser
from .rig_testing import every_message


@dataclass
class DeskRig:
    """The simulated graph (in real time, or paced lockstep) with the control desk, a session on
    it (50 bar, mode 1), a Watcher and one browser showing the desk page."""
    group: ProcessGroup
    procs: dict[str, NodeProcess]     # by executable
    session: RigSession
    watcher: "Watcher"
    page: "browser.Browser"
    url: str

    @property
    def selector(self) -> NodeProcess:
        """The process the selector runs in (its own, or the composed one)."""
        return self.procs.get("selector") or self.procs["composed"]


@contextlib.contextmanager
def desk_rig(session_name: str, echo=None, page_timeout: float = 20.0, paced: bool = False,
             composed: bool = False):
    """A DeskRig, up once the page shows the selector's mode (within `page_timeout` [s]);
    everything stopped afterwards. `paced`: the graph in lockstep paced to real time (the
    simulated rig never faster than the wall clock, and slower for as long as the machine is:
    nothing of the loop trips on a stall) in place of real time. `composed`: simulator,
    selector, reference and controller in one process (the same nodes and topics; measured
    here 73 % of a core in place of 113 %, which leaves the desk and the browsers room on two
    cores: with the graph in four processes, in a slow spell of this VM, the machine was
    saturated, a page's jog repeats lapsed past the dead-man and a frozen page's 0 V came 298 ms
    after).

    The browser starts with the rig idle (mode 2), the session selects mode 1 after it: a
    starting Chromium (a dozen processes at the normal priority) once held the loop's core for
    59 ms right after mode 1, and the selector's 50 ms command watchdog latched -- a trip before
    the first test, as it is meant to on a rig whose controller falls silent that long."""
    group = ProcessGroup(env=dict(os.environ), echo=echo)
    procs = {s.executable: start_node(group, s)
             for s in graph_nodes(lockstep=paced, paced=paced, composed=composed,
                                  desk_params={"desk.port": 0})}
    session = RigSession(session_name)
    watcher = page = None
    try:
        url = browser.desk_url(procs["control_desk"].output)
        assert url, "the desk logged no URL:\n" + procs["control_desk"].output()[-2000:]
        session.wait_for_graph()
        watcher = Watcher()
        page = browser.Browser(url)
        try:
            page.wait_for(lambda: page.text("safety-state") == "mode 2", page_timeout,
                          "the idle selector's state")
            session.prepare_rig(LOAD_PRESSURE)     # 50 bar load, mode 1
            page.wait_for(lambda: page.text("safety-state") == "mode 1", page_timeout,
                          "the selector's mode 1")
        except AssertionError as exc:   # what the page shows instead, and the selector's own
            heard = [ln for ln in procs["control_desk"].output().splitlines()
                     if "selector state:" in ln]
            # the watcher's state, not the session's: the session hears only while it spins,
            # and here it does not (a page that showed a watchdog trip rightly was once
            # reported as stale beside the session's older "mode 1")
            raise AssertionError(f"{exc}: the page shows {page.text('safety-state')!r} "
                                 f"({page.text('conn')}); the selector: {watcher.state()}; the "
                                 f"desk heard: {heard[-5:]}; the page was shown (ms, mode/"
                                 f"stopped/cause): {page.js('return stateLog')}") from exc
        yield DeskRig(group, procs, session, watcher, page, url)
    finally:
        if page is not None:
            page.close()
        if watcher is not None:
            watcher.close()
        session.close()
        group.stop_all()


class Watcher:
    """A node of the test's own, spun in a thread of its own, so that every message is stamped
    when it arrives (the main thread blocks in selenium's calls)."""

    def __init__(self):
        self.node = Node("desk_test_watcher")
        self.lock = threading.Lock()
        self.safety: list[tuple[float, dict]] = []      # (time.time(), values)
        self.manual: list[tuple[float, float, float]] = []  # (monotonic, stamp [s], u [V])
        self.x: list[tuple[int, float]] = []            # (stamp ns, x [m]) from the batches
        self.ctrl_u: Optional[float] = None             # the controller's newest command [V]
        self.node.create_subscription(DiagnosticStatus, contract.SAFETY_STATE.name,
                                      self._on_safety, every_message(contract.SAFETY_STATE))
        self.node.create_subscription(JointState, contract.MANUAL_COMMAND.name, self._on_manual,
                                      every_message(contract.MANUAL_COMMAND))
        self.node.create_subscription(JointTrajectory, contract.SAMPLE_BATCH.name,
                                      self._on_batch, contract.SAMPLE_BATCH.qos, raw=True)
        self.node.create_subscription(JointTrajectory, contract.CONTROL_COMMAND_BATCH.name,
                                      self._on_command_batch, contract.CONTROL_COMMAND_BATCH.qos,
                                      raw=True)
        # the EventsExecutor, spun as the nodes spin theirs (node_main): the single-threaded one
        # polled here took 12 % of a core beside the graph, the desk and a browser
        self.executor = EventsExecutor()
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._stopped = Future()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while not self._stop.is_set():
            self.executor.spin_until_future_complete(self._stopped, timeout_sec=0.1)

    def _on_safety(self, msg):
        with self.lock:
            self.safety.append((time.time(), diagnostics.values_of(msg)))

    def _on_manual(self, msg):
        stamp, u = messages.pump_voltage_from_msg(msg)   # the desk stamps it as it sends it
        with self.lock:
            self.manual.append((time.monotonic(), stamp * 1e-9, u))

    def _on_batch(self, data):
        rows = [(s.stamp_ns, s.x) for s in messages.samples_from_batch(data)]
        with self.lock:
            self.x = (self.x + rows)[-5000:]

    def _on_command_batch(self, data):
        _, rows = messages.series_from_bytes(data, [contract.PUMP_CHANNEL])
        if rows:
            with self.lock:
                self.ctrl_u = rows[-1][1][0]

    def newest_ctrl_u(self, timeout: float = 2.0) -> float:
        """The controller's newest command [V] (its batches come every 20 ms)."""
        self.wait(lambda: self.ctrl_u is not None, timeout, "controller command batch")
        with self.lock:
            return self.ctrl_u

    def state(self) -> dict:
        with self.lock:
            return dict(self.safety[-1][1]) if self.safety else {}

    def newest_x(self) -> float:
        with self.lock:
            return self.x[-1][1]

    def wait(self, cond, timeout: float, what: str):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if cond():
                return
            time.sleep(0.01)
        raise AssertionError(f"no {what} within {timeout} s (selector state {self.state()})")

    def close(self):
        self._stop.set()
        self._stopped.set_result(None)
        self.thread.join(2.0)
        self.node.destroy_node()


def _latch_times(selector_output: str) -> list[float]:
    """The wall-clock times [s] of the selector's 'ALL STOP [...]' log lines (its clock is the
    system clock in real time): the instants it latched and sent its state."""
    out = []
    for line in selector_output.splitlines():
        if "ALL STOP [" in line:
            try:
                out.append(float(line.split("] [", 2)[1]))
            except (IndexError, ValueError):
                pass
    return out


def _received_times(desk_output: str) -> list[float]:
    """The wall-clock times [s] the desk's web server took an all-stop request from a page."""
    return [float(line.split("] [", 2)[1]) for line in desk_output.splitlines()
            if "all-stop request from" in line and "received" in line]


def latch_latency(page, watcher: Watcher, selector_output, desk_output,
                  how: str = "click") -> tuple[float, float]:
    """(click -> latch, desk -> latch) [s]: from the all-stop click (or Space key) in `page` --
    the page's own clock -- and from the desk's receipt of the request, to the selector's latch,
    which sends the state message (its log line's time: the same machine's clock). Measured at
    the selector, not at this process's subscriber: a test process busy with the browser and the
    session added up to 0.3 s of its own here."""
    n, latched_before = len(watcher.safety), len(_latch_times(selector_output()))
    received_before = len(_received_times(desk_output()))
    page.js("window.__t_click = null; document.getElementById('all-stop')"
            ".addEventListener('click', () => { window.__t_click = "
            "performance.timeOrigin + performance.now(); }, { once: true });"
            "document.addEventListener('keydown', () => { window.__t_click = "
            "performance.timeOrigin + performance.now(); }, { once: true, capture: true });")
    if how == "click":
        page.el("all-stop").click()
    else:
        ActionChains(page.driver).send_keys(" ").perform()
    watcher.wait(lambda: any(v.get("stopped") == "True" for _, v in watcher.safety[n:]), 2.0,
                 "the latched state")
    cause = next(v for _, v in watcher.safety[n:] if v.get("stopped") == "True")
    assert cause.get("cause_code") == "REQUEST", f"the selector latched on its own: {cause}"
    deadline = time.monotonic() + 2.0
    # the log lines travel through the processes' pipes: the desk's, too, may come after the
    # state message (an IndexError here once)
    while (len(_latch_times(selector_output())) <= latched_before
           or len(_received_times(desk_output())) <= received_before) \
            and time.monotonic() < deadline:
        time.sleep(0.02)
    t_latch = _latch_times(selector_output())[latched_before]
    t_received = _received_times(desk_output())[received_before]
    return t_latch - page.js("return window.__t_click") / 1000.0, t_latch - t_received


def hold_steadily(other, watcher: Watcher, seconds: float = 0.2, timeout: float = 20.0) -> None:
    """Have `other` hold the + jog until the desk has sent it nonzero for `seconds` on end (the
    precondition of a dead-man measurement: the jog held when the browser goes, its last repeat
    less than the hold timeout before). A page whose repeats lapsed (its browser busy) trips the
    desk's dead-man; it lets go and presses again, as an operator would. (0.3 s on end was asked
    first: a headless page beside the loop on two cores, its repeats 13-313 ms apart, often
    took longer than 10 s to get there.)"""
    end = time.monotonic() + timeout
    other.js("startJog(1, document.getElementById('jog-plus'))")
    while time.monotonic() < end:
        time.sleep(0.05)
        with watcher.lock:
            recent = [(st, u) for _, st, u in watcher.manual if st > time.time() - seconds]
            steady = len(recent) >= 3 and all(u > 0.0 for _, u in recent) and \
                watcher.manual[-1][2] > 0.0 and \
                min(st for st, _ in recent) < time.time() - seconds + 0.1
        if steady:
            return
        if watcher.manual and watcher.manual[-1][2] == 0.0:
            other.js("stopJog(); startJog(1, document.getElementById('jog-plus'))")
    raise AssertionError(f"the page could not hold the jog steadily for {seconds} s")


def dead_man_latency(other, watcher: Watcher, sig: int) -> float:
    """Seconds from signalling `other`'s browser processes (SIGKILL: gone, SIGSTOP: frozen)
    while it holds a jog, to the desk's first 0 V manual command (its stamp: when the desk sent
    it); AssertionError if a nonzero command is sent after it."""
    n = len(watcher.manual)
    # the browser's processes found first: the scan of /proc took up to ~100 ms here, and was
    # counted in the figure while the clock started before it
    pids = other.processes()
    t_gone = time.time()
    other.signal_browser(sig, pids)
    watcher.wait(lambda: any(u == 0.0 for _, _, u in watcher.manual[n:]), 2.0, "0 V")
    t_zero = next(st for _, st, u in watcher.manual[n:] if u == 0.0)
    time.sleep(0.3)
    later = [(st, u) for _, st, u in watcher.manual if st > t_zero and u != 0.0]
    assert not later, f"the manual command came back after 0 V: {later[:3]}"
    return t_zero - t_gone


def second_browser_gone_while_jogging(page, url: str, watcher: Watcher, sig: int,
                                      ensure_running) -> float:
    """dead_man_latency for a second browser that holds the jog on the desk at `url` (manual
    override taken on `page` first if it is off, after `ensure_running()`), then is signalled."""
    from .browser import Browser
    # the second browser starts before manual is taken (as desk_rig's first one does before
    # mode 1): its start-up is the heaviest load a browser puts on the machine
    other = Browser(url)
    try:
        # (the state shown: a mode, or an all-stop a stall latched meanwhile in real time)
        other.wait_for(lambda: other.text("safety-state").startswith(("mode", "ALL-STOP")), 30,
                       "the selector's state on the second page")
        if watcher.state().get("manual") != "True" or watcher.state().get("stopped") == "True":
            ensure_running()
            page.el("take-manual").click()
            watcher.wait(lambda: watcher.state().get("manual") == "True", 5.0, "manual on")
        other.wait_for(lambda: not other.el("jog-plus").get_attribute("disabled"), 30,
                       "jog enabled on the second page")
        hold_steadily(other, watcher)
        return dead_man_latency(other, watcher, sig)
    finally:
        other.close()
