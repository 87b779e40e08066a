"""Control desk figures (issue 14): the whole graph in real time with the desk and one headless
Chromium on it, as an operator would have it open.

    test/bench/run.sh bench_desk.py [--clicks 10] [--dead-man N] [--trajectories NAME ...]
                                    [--screenshot log/desk.png] [--paced] [--composed] [--short]

Prints: click -> latched state [ms] (the page's clock at the click, this machine's at the state
message) over --clicks all-stops, each reset from the page; a browser killed and one frozen
while holding a jog -> the manual command's 0 V [ms]; the frames per second the page drew and
its ms per frame; the desk's CPU share (its process's CPU time over the wall time, one browser,
the loop at 1 kHz); the tracking accuracy of the controller's test set run with the desk and the
browser open (max |e| of the true position, against the 0.1 mm requirement). --screenshot saves
the page during a run (the README's picture). --paced: the graph in lockstep paced to real time instead (as the desk's tests run it: a stall of
the machine slows the simulated rig instead of tripping a watchdog). --short: paced, one click, one
trajectory, a killed browser only, no screenshot unless asked (the default test run checks the
script works; its figures are not judged there). --composed: the loop's nodes in one process (--short
too, as the desk's tests run it).
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
from pathlib import Path

import rclpy

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # test/support
from support import browser, desk_watch  # noqa: E402

from hyd_backstepping.experiments.acceptance import REQUIREMENT  # noqa: E402
from hyd_backstepping.experiments.errors import AllStopDuringRun  # noqa: E402
from hyd_backstepping.reference.trajectories import load_trajectory_file  # noqa: E402
from hyd_msgs_util.config_files import config_path, load_yaml  # noqa: E402
from hyd_msgs_util.stop_causes import StopCause  # noqa: E402


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process `pid` [s] (/proc/<pid>/stat, clock ticks)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


RT_SHARE_LIMIT = 0.95
"""The SCHED_FIFO share of a core past which this kernel stopped a FIFO thread for ~50 ms in
every second (measured: README, Real time)."""


def on_the_last_cpu(procs: dict) -> list[str]:
    """The executables of `procs` whose process runs on the last CPU only: the control chain
    (config/realtime.yaml pins it there once it is up)."""
    last = max(os.sched_getaffinity(0))
    return [name for name, p in procs.items() if os.sched_getaffinity(p.proc.pid) == {last}]


def total_cpu(pids: list[int]) -> float:
    """CPU time of the processes `pids` still there [s]."""
    total = 0.0
    for pid in pids:
        try:
            total += cpu_seconds(pid)
        except OSError:
            pass
    return total


def stats(values: list[float]) -> str:
    v = sorted(values)
    return (f"median {v[len(v) // 2] * 1e3:.1f} ms, max {v[-1] * 1e3:.1f} ms"
            if len(v) > 1 else f"{v[0] * 1e3:.1f} ms")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clicks", type=int, default=10)
    ap.add_argument("--dead-man", type=int, default=1, metavar="N",
                    help="measure the killed and the frozen browser N times each")
    ap.add_argument("--trajectories", nargs="*", help="run these instead of the test set")
    ap.add_argument("--screenshot", default="")
    ap.add_argument("--paced", action="store_true",
                    help="lockstep paced to real time in place of real time")
    ap.add_argument("--composed", action="store_true",
                    help="simulator, selector, reference and controller in one process")
    ap.add_argument("--short", action="store_true")
    opts = ap.parse_args()
    problem = browser.missing()
    if problem:
        print(f"bench_desk: {problem}", file=sys.stderr)
        return 1
    os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 80))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    clicks = 1 if opts.short else opts.clicks
    names = load_yaml(config_path("trajectories.yaml"))["test_set"]
    names = ["poly-10mm-2s"] if opts.short else (opts.trajectories or names)
    traj = load_trajectory_file(config_path("trajectories.yaml"))

    rclpy.init()
    try:
        paced, composed = opts.paced or opts.short, opts.composed or opts.short
        with desk_watch.desk_rig("bench_desk", page_timeout=30.0, paced=paced,
                                 composed=composed) as rig:
            return measure(rig, opts, names, traj, clicks)
    finally:
        rclpy.try_shutdown()


def measure(rig: desk_watch.DeskRig, opts, names: list[str], traj: dict, clicks: int) -> int:
    """The figures on a running DeskRig, printed; 0."""
    procs, session, watcher, page, url = rig.procs, rig.session, rig.watcher, rig.page, rig.url
    page.wait_for(lambda: page.text("safety-state") == "mode 1", 30, "mode 1")
    graph = ("lockstep paced to real time" if opts.paced or opts.short else "real time") + \
        (", composed" if opts.composed or opts.short else "")
    print(f"bench_desk: graph in {graph} + desk + 1 headless chromium ({url})", flush=True)
    # in real time a stall of this machine trips the loop's watchdogs (a figure of its own,
    # printed at the end): the bench resets those and goes on; paced, none is expected
    paced = opts.paced or opts.short
    resets = [StopCause.REQUEST] + ([] if paced else [StopCause.WATCHDOG, StopCause.NO_SAMPLE])
    cut: list[str] = []

    # the tracking runs, with the page following them; the desk's CPU meanwhile
    desk_pid = procs["control_desk"].proc.pid
    chain_names = on_the_last_cpu(procs)
    chain = [procs[n].proc.pid for n in chain_names]
    chrome = page.processes()
    cpu0, wall0 = cpu_seconds(desk_pid), time.monotonic()
    chain0, chrome0 = total_cpu(chain), total_cpu(chrome)
    fps = []
    worst = 0.0
    for i, name in enumerate(names):
        shot = None
        if opts.screenshot and i == 0:
            # the page mid-run, taken beside the session (which spins this thread meanwhile)
            shot = threading.Timer(min(traj[name].duration * 0.7, 12.0),
                                   page.driver.save_screenshot, (opts.screenshot,))
            shot.start()
        try:
            run = session.run_trajectory(traj[name], reset=resets)
        except AllStopDuringRun as exc:
            if paced or not exc.timing:
                raise
            cut.append(f"{name} [{exc.code.value}]")
            print(f"  {name}: cut by an all-stop [{exc.code.value}] ({exc.cause})", flush=True)
            continue
        finally:
            if shot is not None:
                shot.join()
                print(f"  screenshot: {opts.screenshot}", flush=True)
        fps.append(page.js("return window.deskStats") or {})
        worst = max(worst, run.max_error)
        print(f"  {name}: max |e| {run.max_error * 1e6:.1f} um with the desk open", flush=True)
    wall = time.monotonic() - wall0
    share = (cpu_seconds(desk_pid) - cpu0) / wall
    chain_share = (total_cpu(chain) - chain0) / wall
    chrome_share = (total_cpu(chrome) - chrome0) / wall
    # every run's figure, a 0 too (a page that drew nothing in the 2 s before the run's end)
    drawn = [f.get("fps") or 0.0 for f in fps if f]
    came = [f.get("framesIn") or 0.0 for f in fps if f]
    per = [f["drawMs"] for f in fps if f.get("drawMs")]

    latch = []
    for how in ["click", "key"] * max(1, clicks // 2) if clicks > 1 else ["click"]:
        session.ensure_running(reset=resets)
        page.wait_for(lambda: page.text("safety-state") == "mode 1", 10, "mode 1")
        latch.append(desk_watch.latch_latency(page, watcher, rig.selector.output,
                                              procs["control_desk"].output, how))
        page.wait_for(lambda: page.text("safety-state") == "ALL-STOP LATCHED", 10, "latch")

    dead: dict[str, list[float]] = {}
    gone = (("killed", signal.SIGKILL),) + ((("frozen", signal.SIGSTOP),) if not opts.short else ())
    for _ in range(1 if opts.short else max(1, opts.dead_man)):
        for how, sig in gone:
            session.ensure_running(reset=resets)
            dead.setdefault(how, []).append(desk_watch.second_browser_gone_while_jogging(
                page, url, watcher, sig, lambda: session.ensure_running(reset=resets)))

    print(f"click -> latched state: {stats([a for a, _ in latch])} over {len(latch)} (target "
          f"<= 100 ms); of it the desk -> latch: {stats([b for _, b in latch])}")
    print("browser gone while jogging -> manual 0 V: "
          + ", ".join(f"{how} {stats(dts)}" for how, dts in dead.items())
          + f" over {len(dead['killed'])} each (target <= 200 ms)")
    if drawn:
        print(f"plots drawn: {min(drawn):.1f}..{max(drawn):.1f} frames/s of "
              f"{min(came):.1f}..{max(came):.1f} received, "
              f"{sum(per) / max(len(per), 1):.1f} ms per frame (target >= 20 frames/s)")
    print(f"desk CPU share: {share * 100:.1f} % of a core (1 browser, loop at 1 kHz); the "
          f"browser's {chrome_share * 100:.0f} %")
    print(f"control chain's core ({' + '.join(chain_names) or 'none pinned'}, SCHED_FIFO): "
          f"{chain_share * 100:.0f} % of it over the runs (past {RT_SHARE_LIMIT * 100:.0f} % in "
          f"any second the kernel stops them ~50 ms: README, Real time)")
    print(f"tracking with the desk open: max |e| {worst * 1e6:.1f} um over {len(names) - len(cut)} "
          f"trajectories (requirement {REQUIREMENT * 1e6:.0f} um; {graph})"
          + (f"; cut by a timing all-stop: {', '.join(cut)}" if cut else ""))
    trips = [f"{code.value} ({cause})" for code, cause in session.resets if code.timing]
    print(f"timing all-stops (watchdog, sample timeout) reset during the bench: {len(trips)}"
          + (": " + "; ".join(trips) if trips else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
