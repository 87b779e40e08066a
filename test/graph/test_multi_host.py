"""The graph across two machines (issue 16): the rig PC and the control PC as network namespaces
on one bridge (test/support/netns.py), DDS between them over UDP only -- shared memory would
carry the data past the link -- with `ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`. Each side is the
process launcher's `graph --side rig|control` in its namespace; the operator's session, the rig
side's watcher, a bystander and a UDP ping-pong are test/support/multi_host_client.py on their
host, each a process of its own that prints JSON lines.

Figures (printed; `-s` shows them): the lockstep figures against the same runs on one machine,
the real-time errors, the loop's latency as the selector measures it (a command's arrival minus
its sample's stamp) against a UDP ping-pong across the same link, and the cable pulled mid-move:
the selector's watchdog, 0 V on the outputs, what the control side and its recorder report.
Asserted: the lockstep figures equal one machine's (to the bit), no trip and no controller fault
in real time (with 1 % loss too), the watchdog's stop and 0 V within 0.2 s of the cut, the
recorder's report equal to its bag's gaps, a reset and a run after the cable is back, and the
discovery's reach. The real-time errors are printed, not asserted: on this 2-core VM they are the
machine's speed (a slow spell took a run on one machine over 0.1 mm as well; README).
The default run takes two of the test set's trajectories; HYD_TEST_FULL=1 the whole test set.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from support import netns
from support.isolation import DOMAIN_ID, FULL_RUN, node_echo
from hyd_backstepping.experiments.acceptance import REQUIREMENT
from hyd_msgs_util.config_files import config_path, load_yaml
from hyd_msgs_util.launcher import NodeProcess
from hyd_msgs_util.node_main import BUILTIN_TRANSPORTS_ENV

WHY_NOT = netns.unavailable()
pytestmark = pytest.mark.skipif(bool(WHY_NOT), reason=WHY_NOT or "")

CLIENT = Path(__file__).resolve().parents[1] / "support" / "multi_host_client.py"
SHORT_SET = ["poly-10mm-2s", "sine-2mm-0.5Hz"]
TEST_SET = load_yaml(config_path("trajectories.yaml"))["test_set"] if FULL_RUN else SHORT_SET
STOP_S = 20.0
"""A launcher's stop budget: it stops its nodes one after the other (5 s each at most)."""


def host_env(domain: int = DOMAIN_ID, discovery: str = "SUBNET") -> dict:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE=discovery)
    # no FASTDDS_BUILTIN_TRANSPORTS: the nodes' own default on SUBNET is UDP only
    # (node_main.default_discovery_to_localhost), and it must hold here -- /dev/shm is one for
    # all the namespaces, and shared memory would carry the data past the link
    env.pop(BUILTIN_TRANSPORTS_ENV, None)
    return env


@pytest.fixture(scope="module")
def segment():
    with netns.Segment(["rig", "control", "bystander"]) as seg:
        yield seg


def launcher(segment, host: str, *args: str, env: dict) -> NodeProcess:
    return NodeProcess("hyd_backstepping", "graph", args=list(args), env=env, echo=node_echo(),
                       name=f"graph@{host}", prefix=segment.prefix(host))


@contextmanager
def two_hosts(segment, *args: str, control_args: tuple = ()):
    """The rig side on `rig`, the control side on `control` (`args` to both launchers)."""
    env = host_env()
    rig = launcher(segment, "rig", "--side", "rig", *args, env=env)
    control = launcher(segment, "control", "--side", "control", *args, *control_args, env=env)
    try:
        yield rig, control
    finally:
        for p in (control, rig):
            p.stop(STOP_S)
        for host in ("rig", "control"):
            assert not segment.pids(host), f"processes left on {host}: {segment.pids(host)}"


@contextmanager
def one_host(segment, host: str, *args: str):
    """The whole graph on `host` alone, discovery on localhost (a single machine's default)."""
    graph = launcher(segment, host, *args, env=host_env(discovery="LOCALHOST"))
    try:
        yield graph
    finally:
        graph.stop(STOP_S)


def _events(text: str) -> list[dict]:
    return [json.loads(line) for line in text.splitlines() if line.startswith("{")]


def client(segment, host: str, *args: str, env: dict | None = None, timeout: float = 300.0):
    """Run the client on `host` to its end; its JSON events (AssertionError with its output if
    it failed; the report's 'machine' section says what the CPUs did meanwhile, test/conftest.py)."""
    done = subprocess.run([*segment.prefix(host), sys.executable, str(CLIENT), *args],
                          env=env or host_env(), capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, (f"client {' '.join(args)} on {host} ended with "
                                  f"{done.returncode}:\n{done.stdout[-4000:]}\n{done.stderr[-4000:]}")
    return _events(done.stdout)


def background(segment, host: str, *args: str, env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([*segment.prefix(host), sys.executable, str(CLIENT), *args],
                            env=env or host_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def finish(proc: subprocess.Popen, timeout: float = 60.0) -> tuple[int, str]:
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return proc.returncode, out


def runs_of(events: list[dict]) -> dict[str, dict]:
    return {e["name"]: e for e in events if e["event"] == "run"}


def test_lockstep_across_the_link_gives_the_figures_of_one_machine(segment):
    with one_host(segment, "control", "--lockstep"):
        local = runs_of(client(segment, "control", "run", *TEST_SET,
                               env=host_env(discovery="LOCALHOST")))
    with two_hosts(segment, "--lockstep"):
        across = runs_of(client(segment, "control", "run", *TEST_SET))
    job = main_job_across(segment, SHORT_SET[0])
    print("\nlockstep, sensor noise on: max |e| on one machine / across the link [um]")
    for name in TEST_SET:
        a, b = local[name], across[name]
        print(f"  {name:<16} {a['max_error_m'] * 1e6:.12f} / {b['max_error_m'] * 1e6:.12f}   "
              f"RMS {a['rms_error_m'] * 1e6:.12f} / {b['rms_error_m'] * 1e6:.12f}   "
              f"max |u| {a['max_u_v']:.5f} / {b['max_u_v']:.5f} V")
        for e in (a, b):
            assert e["faults"] == 0 and e["missing"] == 0, e
        # to the bit: the simulator holds after the reset until the selector runs, and the
        # session starts the trajectory before that (README, "Lockstep"), so no period of a run
        # depends on when a request came -- on one machine or across two
        for key in ("max_error_m", "rms_error_m", "max_u_v"):
            assert a[key] == b[key], (key, a, b)
    # the README's set-up as an operator runs it: the main job on the control PC
    print(f"  main job --side control: {job}")
    assert float(job.split("max |e|")[1].split("um")[0]) * 1e-6 < REQUIREMENT, job


def main_job_across(segment, trajectory: str) -> str:
    """`main_job --side control --lockstep` on the control PC against `graph --side rig
    --lockstep` on the rig PC; the job's figure line of `trajectory`."""
    env = host_env()
    rig = launcher(segment, "rig", "--side", "rig", "--lockstep", env=env)
    job = NodeProcess("hyd_backstepping", "main_job", args=[
        "--side", "control", "--lockstep", "--trajectories", trajectory, "--bags", "",
        "--quiet", "--plots", str(Path(os.environ["ROS_LOG_DIR"]) / "multi_host_plots")],
        env=env, echo=node_echo(), name="main_job@control", prefix=segment.prefix("control"))
    try:
        code = job.wait(240.0)
        out = job.output()
        assert code == 0 and "main job: done" in out, f"main job ended with {code}:\n{out[-3000:]}"
        return next(line for line in out.splitlines()
                    if line.startswith(f"main job: {trajectory}") and "max |e|" in line)
    finally:
        job.stop(STOP_S)
        rig.stop(STOP_S)


def test_real_time_across_the_link_and_its_latency_against_a_ping_pong(segment, witness):
    """No trip, no fault, every sample's truth, and the latency measured; the errors are printed
    beside the same run on one machine, not asserted: on this 2-core VM the loop leaves samples
    unanswered on a slow spell, on one machine as across the link (a speed, not a behaviour --
    README, "Two machines")."""
    port = 47000 + DOMAIN_ID
    echo = background(segment, "rig", "echo", str(port), "--seconds", "30")
    try:
        time.sleep(0.5)
        ping = client(segment, "control", "ping", segment.address("rig"), str(port), "2000")[0]
    finally:
        finish(echo, 35.0)
    assert ping["lost"] == 0, ping
    with one_host(segment, "rig"):        # the baseline: the same loop on one machine
        base = client(segment, "rig", "run", SHORT_SET[0], env=host_env(discovery="LOCALHOST"))[0]
    local = base["latency"]
    t0 = time.time()
    with two_hosts(segment):
        runs = runs_of(client(segment, "control", "run", *TEST_SET))
    machine = witness.report(t0, time.time())
    print(f"\nreal time across the link: UDP ping-pong p50 {ping['p50_ms']:.3f} ms, "
          f"p99 {ping['p99_ms']:.3f} ms, max {ping['max_ms']:.3f} ms; the loop on one machine "
          f"({SHORT_SET[0]}): latency p50 {local['command_age_p50_ms']:.3f} p99 "
          f"{local['command_age_p99_ms']:.3f} max {local['command_age_max_ms']:.3f} ms, max |e| "
          f"{base['max_error_m'] * 1e6:.1f} um\n  {machine}")
    for name in TEST_SET:
        r = runs[name]
        lat = r["latency"]
        print(f"{_run_line(r)} (p50 {lat['command_age_p50_ms'] / ping['p50_ms']:.1f} x the "
              f"ping-pong's)")
        assert r["faults"] == 0 and r["missing"] == 0, r
        assert 0.0 < lat["command_age_p50_ms"] <= lat["command_age_p99_ms"] <= lat["command_age_max_ms"]


def test_the_cable_pulled_mid_move_stops_the_rig_and_a_reset_after_it_is_back_runs(segment, tmp_path,
                                                                                    witness):
    from hyd_msgs_util.bag_reader import read
    from hyd_msgs_util.bag_summary import sample_arrays, stamp_gaps
    with two_hosts(segment, control_args=("--record", str(tmp_path))) as (rig, control):
        watch = background(segment, "rig", "watch", "120")
        move = background(segment, "control", "move", "poly-100mm-20s", "--timeout", "90")
        try:
            moving = _wait_for_event(move, "moving", 120.0)
            time.sleep(3.0)
            down = segment.link("control", False)
            time.sleep(7.0)          # longer than the 5 s of batches a reliable writer keeps
            up = segment.link("control", True)
            code, out = finish(move, 60.0)
            assert code == 0, out
            moved = _events(out)
            t_recover = time.time()
            recovered = client(segment, "control", "recover", "poly-10mm-2s")
            machine = witness.report(t_recover, time.time())
        finally:
            watch.terminate()
            _, watched_out = finish(watch, 20.0)
        rig_log, control_log = rig.output(), None
    control_log = control.output()
    watched = _events(watched_out)
    stop = next(e for e in watched if e["event"] == "stopped" and e["t"] > down)
    zero = next(e for e in watched if e["event"] == "u_zero" and e["t"] > down)
    lost = next(e for e in moved if e["event"] == "samples_lost")
    all_stop = next(e for e in moved if e["event"] == "all_stop")
    watchdog = next(line for line in rig_log.splitlines() if "watchdog" in line.lower())
    blind = next(line for line in control_log.splitlines() if "no sample" in line)
    missed = next(line for line in control_log.splitlines() if "sample stamps:" in line)
    print(f"\ncable pulled {down - moving['t']:.1f} s into poly-100mm-20s, back after {up - down:.1f} s:"
          f"\n  selector (rig side): stopped {1e3 * (stop['t'] - down):.0f} ms after the link went "
          f"down [{stop['code']}] {stop['cause']}\n  first 0 V on the outputs "
          f"{1e3 * (zero['t'] - down):.0f} ms after\n  control side: samples lost "
          f"{1e3 * (lost['t'] - down):.0f} ms after (last heard {1e3 * (lost['last_heard'] - down):.0f} ms"
          f" after); its session saw [{all_stop['code']}] once the link was back\n"
          f"  controller: {blind.split(']', 2)[-1].strip()}\n  recorder: {missed.split(']', 2)[-1].strip()}"
          f"\n  after: {[e for e in recovered if e['event'] == 'reset']}")
    assert stop["code"] == "WATCHDOG" and all_stop["code"] == "WATCHDOG", (stop, all_stop)
    assert 0.0 < zero["t"] - down < 0.2 and zero["u"] == 0.0, zero
    assert "watchdog" in watchdog.lower()
    run = runs_of(recovered)["poly-10mm-2s"]
    assert run["faults"] == 0 and run["missing"] == 0, run
    print(f"  after the reset:\n{_run_line(run)}\n  {machine}")
    # the recorder's report of what it missed is what its bag lacks
    # the bag by its first part's name (the recorder splits it into <name>, <name>_1, ...)
    bag = min((p for p in tmp_path.iterdir() if p.is_dir()), key=lambda p: len(p.name))
    stamps = sample_arrays(read(bag)).stamp
    _, gaps, missing, _ = stamp_gaps(stamps)
    assert f"{gaps} gaps, {missing} samples missing" in missed, (missed, gaps, missing)


@pytest.mark.skipif(bool(netns.no_nft()), reason=netns.no_nft() or "")
def test_datagrams_lost_on_the_link(segment, witness):
    """1 % of the UDP datagrams into and out of the control PC lost at random (nftables): no
    trip and no fault -- every reference point in time (with Fast DDS's 3 s heartbeat, not
    config/fastdds_profiles.xml's 50 ms: 1321-1826 of the answers 0 V, 3-8 mm off)."""
    with two_hosts(segment):
        segment.drop("control", 10)
        t0 = time.time()
        try:
            runs = runs_of(client(segment, "control", "run", *TEST_SET))
        finally:
            segment.drop("control", 0)
    machine = witness.report(t0, time.time())
    print("\n1 % of the datagrams lost both ways:")
    for name in TEST_SET:
        print(_run_line(runs[name]))
    print(f"  {machine}")
    for r in runs.values():
        assert r["faults"] == 0 and r["missing"] == 0, r


def _verdict(run: dict) -> str:
    return "ok" if run["max_error_m"] < REQUIREMENT else "OVER 0.1 mm"


def _run_line(r: dict) -> str:
    """A real-time run's figures: errors, faults, the selector's loop latency, the verdict."""
    lat = r["latency"]
    return (f"  {r['name']:<16} max |e| {r['max_error_m'] * 1e6:6.1f} um  RMS "
            f"{r['rms_error_m'] * 1e6:5.1f} um  max |u| {r['max_u_v']:.2f} V  faults {r['faults']}"
            f"  loop latency p50 {lat['command_age_p50_ms']:.3f} p99 "
            f"{lat['command_age_p99_ms']:.3f} max {lat['command_age_max_ms']:.3f} ms {_verdict(r)}")


def _wait_for_event(proc: subprocess.Popen, event: str, timeout: float) -> dict:
    """Read `proc`'s lines until the JSON event `event` (AssertionError after `timeout` s or
    if it ends first, with what it printed)."""
    seen = []
    end = time.monotonic() + timeout
    assert proc.stdout is not None
    while time.monotonic() < end:
        line = proc.stdout.readline()
        if not line:
            break
        seen.append(line)
        if line.startswith("{") and json.loads(line)["event"] == event:
            return json.loads(line)
    raise AssertionError(f"no {event!r} from the client: {''.join(seen)[-3000:]}")


def test_a_bystander_sees_the_graph_only_in_its_domain_and_a_single_machine_keeps_to_itself(segment):
    other = 1 + (DOMAIN_ID + 50) % 100
    with two_hosts(segment):
        time.sleep(3.0)
        same = client(segment, "bystander", "peek", "4")[0]
        elsewhere = client(segment, "bystander", "peek", "4", env=host_env(domain=other))[0]
    with one_host(segment, "rig"):     # the default: discovery on localhost
        time.sleep(3.0)
        segment_peek = client(segment, "bystander", "peek", "4")[0]
        on_the_host = client(segment, "rig", "peek", "4", env=host_env(discovery="LOCALHOST"))[0]
    print(f"\nbystander on the segment: domain {DOMAIN_ID}: {len(same['topics'])} topics, nodes "
          f"{same['nodes']}; domain {other}: {elsewhere}\ngraph on one machine (localhost "
          f"discovery): the bystander on the segment {segment_peek}; a peek on that machine "
          f"{len(on_the_host['topics'])} topics")
    assert "/hyd/sample" in same["topics"], same
    assert {"selector", "plant_sim", "backstepping_controller", "reference"} <= set(same["nodes"]), same
    assert elsewhere["topics"] == [] and elsewhere["nodes"] == [], elsewhere
    assert segment_peek["topics"] == [] and segment_peek["nodes"] == [], segment_peek
    assert "/hyd/sample" in on_the_host["topics"], on_the_host
