"""Fault suite, part 4 (issue 7): malformed configuration.

- Every node started with a broken config file (a copy of config/ in $HYD_RIG_CONFIG_DIR with one
  fault: bad YAML, a wrong type, a value out of range, a missing key) exits with code 2 and a
  message naming the file and the key; so does a wrong-typed --params-file override.
- Malformed parameter sets through the standard parameter services -- wrong type, out of range,
  read-only safety limits, use_sim_time at run time, an atomic set with one bad value among good
  ones -- are refused with a reason, and nothing of a refused set is applied.
- A params file cannot set a selector safety limit wider than the rig allows (issue 12 rule 1).
"""
import os
import re
import shutil


from hyd_msgs_util.config_files import config_dir
from hyd_msgs_util.launcher import NodeProcess, param_args

# (package, executable, file, regex on the file's text, replacement, words the message must hold)
BROKEN = [
    ("hyd_plant_sim", "simulator", "plant_sim.yaml", r"rate_hz: 1000.0", "rate_hz: fast",
     ["plant_sim.yaml", "rate_hz"]),
    ("hyd_io_bridge", "selector", "selector.yaml", r"watchdog_s: 0.05", "watchdog_s: -1.0",
     ["selector.yaml", "safety.watchdog_s"]),
    ("hyd_backstepping", "reference", "reference.yaml", r"\n\s*lead_periods: 20[^\n]*", "",
     ["reference.yaml", "lead_periods"]),
    ("hyd_backstepping", "controller", "controller.yaml", r"k1: 40.0", "k1: [40.0",
     ["controller.yaml", "not valid YAML"]),
    ("hyd_backstepping", "pid_controller", "pid.yaml", r"kp: 54480.0", "kp: strong",
     ["pid.yaml", "gains.kp"]),
    ("hyd_backstepping", "identification", "identification.yaml", r"amplitude: 10.0",
     "amplitude: 99.0", ["identification.yaml", "relay.amplitude"]),
    ("hyd_io_bridge", "io_bridge", "io_bridge.yaml", r"port: 15020", "port: 70000",
     ["io_bridge.yaml", "io.modbus.port"]),
    ("hyd_io_bridge", "virtual_rig", "rig_model.yaml", r"m: 333.06", "m: -5.0",
     ["rig_model.yaml", "model.m"]),
    ("hyd_msgs_util", "recorder", "recorder.yaml", r"storage: mcap", "storage: zip",
     ["recorder.yaml", "storage"]),
]


def test_a_broken_config_file_ends_every_node_with_code_2_naming_file_and_key(tmp_path):
    procs = []
    for pkg, exe, name, pattern, repl, words in BROKEN:
        d = tmp_path / exe
        shutil.copytree(config_dir(), d)
        text = (d / name).read_text()
        broken, n = re.subn(pattern, repl, text, count=1)
        assert n == 1, f"{name} no longer holds {pattern!r}: update this test"
        (d / name).write_text(broken)
        env = {**os.environ, "HYD_RIG_CONFIG_DIR": str(d)}
        # all at once: each spends most of its second importing
        procs.append((NodeProcess(pkg, exe, env=env, echo=None), words))
    lines = []
    for proc, words in procs:
        code = proc.wait(60.0)
        out = proc.output()
        assert code == 2, f"{proc.name}: exit code {code}\n{out}"
        assert all(w in out for w in words), f"{proc.name}: {words} not in\n{out}"
        assert "Traceback" not in out, out
        lines.append(f"{proc.name}: {next(l for l in out.splitlines() if 'error' in l)[:150]}")
    print("\n  " + "\n  ".join(lines))


def test_a_wrong_typed_override_ends_the_node_with_code_2(tmp_path):
    bad = tmp_path / "override.yaml"
    bad.write_text("selector:\n  ros__parameters:\n    load_pressure: fifty bar\n")
    proc = NodeProcess("hyd_io_bridge", "selector", ["--params-file", str(bad)], echo=None)
    assert proc.wait(60.0) == 2, proc.output()
    assert "load_pressure" in proc.output()


# (node name, executable, a valid change, [(bad set, words of the reason)])
PARAM_CASES = [
    ("selector", ("hyd_io_bridge", "selector"), {"load_pressure": 40e5}, [
        ({"load_pressure": "fifty"}, "type"),
        ({"load_pressure": -5.0}, "range"),
        ({"safety.watchdog_s": 1.0}, "read-only"),
        ({"safety.pressure_limit": 400e5}, "read-only"),
        ({"use_sim_time": True}, "fixed at start-up"),    # issue 12 rule 2: every node
    ]),
    ("backstepping_controller", ("hyd_backstepping", "controller"), {"gains.k1": 30.0}, [
        ({"gains.k1": "fast"}, "type"),
        ({"gains.k1": -1.0}, "range"),
        ({"rate_hz": 500.0}, "read-only"),
        ({"gains.kf3": 5000.0}, "range"),
        ({"use_sim_time": True}, "fixed at start-up"),
    ]),
    ("reference", ("hyd_backstepping", "reference"), {"trajectory": "poly-10mm-2s"}, [
        ({"trajectory": "no-such-trajectory"}, "no-such-trajectory"),
        ({"lead_periods": 5}, "read-only"),
        ({"limits.max_acceleration": 0.0}, "range"),
        ({"use_sim_time": True}, "fixed at start-up"),
    ]),
    ("plant_sim", ("hyd_plant_sim", "simulator"), {"initial.x": 0.2}, [
        ({"initial.x": 2.0}, "outside the stroke"),
        ({"initial.pattern": [0, 1]}, "7"),
        ({"model.A1": 0.05}, "read-only"),
        ({"use_sim_time": False}, "fixed at start-up"),   # the lockstep simulator's sim time
    ]),
]


def test_malformed_parameter_sets_are_refused_with_a_reason_and_nothing_is_half_applied(
        processes, probe):
    from rclpy.parameter import Parameter
    procs = {node: processes.start(pkg, exe, param_args({"lockstep": True}) if exe == "simulator"
                                   else []) for node, (pkg, exe), _, _ in PARAM_CASES}
    report = []
    for node, _, good, bad_sets in PARAM_CASES:
        names = sorted(set(good) | {k for b, _ in bad_sets for k in b})
        before = probe.get_parameters(node, names, timeout=30.0)
        for bad, words in bad_sets:
            result, = probe.set_parameters(node, bad)
            assert not result.successful, (node, bad)
            assert words in result.reason, (node, bad, result.reason)
            report.append(f"{node} {bad}: {result.reason[:90]}")
            # atomically with a valid change: the whole set is refused, the valid part too
            client = probe.parameter_client(node)
            future = client.set_parameters_atomically(
                [Parameter(k, value=v) for k, v in {**good, **bad}.items()])
            atomic = probe.wait_future(future, 10.0, f"atomic set on {node}").result
            assert not atomic.successful, (node, good, bad)
            assert probe.get_parameters(node, names) == before, (node, "half-applied", bad)
        if node == "plant_sim":
            # initial.x moves the rig: written only while the selector (started above, idle in
            # mode 2) holds it -- once the simulator has heard it (issue 12 rule 7)
            assert procs[node].wait_for_output("moving the rig allowed", 20.0), procs[node].output()
        ok, = probe.set_parameters(node, good)
        assert ok.successful, (node, good, ok.reason)
    print("\n  " + "\n  ".join(report))
    assert all(p.running() for p in processes.nodes)


# issue 12 rule 1: each safety limit just past what the rig allows (hyd_msgs_util/rig_limits.py)
PAST_THE_RIG = {"safety.u_max": 10.5, "safety.watchdog_s": 0.25, "safety.sample_timeout_s": 0.5,
                "safety.wall_watchdog_s": 6.0, "safety.pressure_limit": 251e5,
                "safety.manual_switch_limit": 1.5, "safety.manual_timeout_s": 1.5,
                "load_pressure": 260e5}


def test_no_params_file_widens_a_selector_limit_past_the_rig(tmp_path):
    procs = []
    for key, value in PAST_THE_RIG.items():
        f = tmp_path / f"{key}.yaml"
        nested = key.split(".")
        body = f"    {nested[0]}: {value}\n" if len(nested) == 1 else \
            f"    {nested[0]}:\n      {nested[1]}: {value}\n"
        f.write_text("selector:\n  ros__parameters:\n" + body)
        procs.append((key, NodeProcess("hyd_io_bridge", "selector", ["--params-file", str(f)],
                                       echo=None)))
    lines = []
    for key, proc in procs:
        code = proc.wait(60.0)
        out = proc.output()
        # (rclpy's range check words it "out of range"; the cross-check, "outside")
        assert code == 2 and key in out and re.search("out of range|outside", out), \
            f"{key}: exit {code}\n{out}"
        assert "Traceback" not in out, out
        lines.append(next(line for line in out.splitlines() if key in line)[:150])
    print("\n  " + "\n  ".join(lines))
