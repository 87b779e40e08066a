"""Every hyd-rig node's parameters survive `ros2 param dump` then `ros2 param load`, and a
`ros2 param set` of each value's dumped text (issue 13: the controller's gains.rho1..rho3 came
back as strings). Over real DDS: each node is started as a user would start it, its parameters
are listed and read through the standard parameter services, dumped, parsed and sent back as the
CLI does (support/param_cli.py); every writable parameter must be accepted and keep its type and
value. Parameters fixed at start-up (read-only, and use_sim_time in every hyd-rig node) are
refused by the node, as the CLI shows for them, and are left out there; the node started again
with its dump as --params-file has every value of the dump."""
from __future__ import annotations

import pytest
import yaml
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter, parameter_value_to_python

from support.isolation import DOMAIN_ID
from support.param_cli import dump_text, load_parameters, set_text, set_value
from hyd_msgs_util.launcher import param_args
from hyd_msgs_util.ros_params import CLOCK_PARAMETER, ParamDef, _coerced

PORT = 15400 + DOMAIN_ID
RIG = {"io.modbus.port": PORT, "lockstep": True}

# (package, executable, -p parameters, the log line that says it is up, node names to check)
NODES = {
    "simulator": [("hyd_plant_sim", "simulator", {"lockstep": True}, "simulated rig up", "plant_sim")],
    "scripted_input": [("hyd_plant_sim", "scripted_input", {}, "", "scripted_input")],
    "selector": [("hyd_io_bridge", "selector", {}, "selector up", "selector")],
    # the virtual rig is the simulator's node (plant_sim) serving Modbus: two binders, one node
    "io_bridge": [("hyd_io_bridge", "virtual_rig", RIG, "virtual rig serving", "plant_sim"),
                  ("hyd_io_bridge", "io_bridge", RIG, "I/O bridge up", "io_bridge")],
    "controller": [("hyd_backstepping", "controller", {}, "backstepping controller up",
                    "backstepping_controller")],
    "pid_controller": [("hyd_backstepping", "pid_controller", {}, "PID controller up", "pid_controller")],
    "identification": [("hyd_backstepping", "identification", {}, "relay identification up",
                        "relay_identification")],
    "reference": [("hyd_backstepping", "reference", {}, "reference up", "reference")],
    "recorder": [("hyd_msgs_util", "recorder", {"output_dir": "{tmp}"}, "recording", "recorder")],
}


def _python(value):
    """(type, value) of a ParameterValue, lists as lists (arrays compare by content)."""
    v = parameter_value_to_python(value)
    return value.type, list(v) if isinstance(v, (list, tuple)) or type(v).__name__ == "array" else v


class Parameters:
    """The standard parameter services of one node, through rclpy's AsyncParameterClient (what
    the ros2 CLI uses), spun by the test's probe."""

    def __init__(self, probe, node_name: str):
        self.probe = probe
        self.client = probe.parameter_client(node_name)
        probe.spin_until(self.client.services_are_ready, 20.0, f"parameter services of {node_name}")

    def _wait(self, send, what):
        """`send()` sent again while no reply comes (Probe._resending, printed and counted): the
        first request of a new client can be answered before the node has matched its reply
        reader, and that reply is lost (seen in CI: 'timed out after 20 s waiting for
        list_parameters', the first call on the io_bridge). Every call here is idempotent."""
        return self.probe._resending(send, 20.0, what)

    def names(self) -> list[str]:
        return sorted(self._wait(self.client.list_parameters, "list_parameters").result.names)

    def values(self, names) -> dict:
        return dict(zip(names, self._wait(lambda: self.client.get_parameters(names),
                                          "get_parameters").values))

    def descriptors(self, names) -> list:
        return self._wait(lambda: self.client.describe_parameters(names),
                          "describe_parameters").descriptors

    def fixed(self, names) -> set[str]:
        """Names the node refuses to set at run time."""
        return {d.name for d in self.descriptors(names) if d.read_only} | {CLOCK_PARAMETER}

    def set(self, params: list[ParameterMsg]) -> list:
        return self._wait(lambda: self.client.set_parameters(params), "set_parameters").results

    def load(self, path: str) -> list:
        """`ros2 param load` (ros2param/api load_parameter_file): the client's own file loader."""
        return self._wait(lambda: self.client.load_parameter_file(path, True),
                          "load_parameter_file").results


def _refusals(params: list[ParameterMsg], results, writable: set[str]) -> list[str]:
    return [f"{p.name} = {parameter_value_to_python(p.value)!r} "
            f"(type {p.value.type}): {r.reason}"
            for p, r in zip(params, results) if p.name in writable and not r.successful]


def _changed(before: dict, after: dict, names) -> list[str]:
    return [f"{n}: {_python(before[n])} -> {_python(after[n])}" for n in names
            if _python(before[n]) != _python(after[n])]


# The nodes run side by side, one start for all (the default run's time budget): two groups,
# as the simulator and the virtual rig are both the node plant_sim
GROUPS = {"simulated": [c for c in NODES if c != "io_bridge"], "modbus": ["io_bridge"]}


def _start(cases, processes, tmp_path, params_file: bool = False) -> None:
    """The cases' nodes, each with its dump as --params-file if `params_file`; all started
    before any is waited for."""
    started = []
    for case in cases:
        for package, executable, params, ready, node_name in NODES[case]:
            params = {k: (str(tmp_path) if v == "{tmp}" else v) for k, v in params.items()}
            args = param_args(params)
            if params_file:
                args += ["--params-file", str(tmp_path / f"{node_name}.yaml")]
            started.append((processes.start(package, executable, args), ready))
    for node, ready in started:
        if ready:
            assert node.wait_for_output(ready, 60.0), node.output()


def _check_node(probe, node_name: str, tmp_path, recorder: bool) -> dict:
    """Dump, load back, set as a user types it; the values of the nudged dump for the restart."""
    srv = Parameters(probe, node_name)
    names = srv.names()
    before = srv.values(names)
    writable = set(names) - srv.fixed(names)
    assert writable or recorder, f"{node_name}: nothing to set?"

    # ros2 param dump /node > file; ros2 param load /node file
    path = tmp_path / f"{node_name}.yaml"
    path.write_text(dump_text(f"/{node_name}", before))
    loaded = load_parameters(str(path))
    assert sorted(p.name for p in loaded) == names
    results = srv.load(str(path))
    assert len(results) == len(loaded)
    refused = _refusals(loaded, results, writable)
    after = srv.values(names)
    changed = _changed(before, after, names)
    assert not refused and not changed, (
        f"{node_name}: the dump does not load back.\n{path.read_text()}\nrefused:\n  "
        + "\n  ".join(refused) + "\nchanged:\n  " + "\n  ".join(changed))

    # ros2 param set /node <name> <text>: the value's text in the dump; as Python prints it
    # (1e-11, what `load` re-parses, and what a user types); a whole double as an integer
    for how, text_of in USER_TEXTS.items():
        texts = {n: text_of(parameter_value_to_python(before[n])) for n in sorted(writable)}
        typed = [ParameterMsg(name=n, value=set_value(t)) for n, t in texts.items() if t is not None]
        refused = _refusals(typed, srv.set(typed), writable)
        changed = _changed(before, srv.values(names), names)
        assert not refused and not changed, (
            f"{node_name}: ros2 param set of a value {how} fails.\nrefused:\n  "
            + "\n  ".join(refused) + "\nchanged:\n  " + "\n  ".join(changed))
    _choices_read_back_as_text(srv, names)
    return _nudged_dump(srv, names, writable, path, node_name)


@pytest.mark.parametrize("group", list(GROUPS))
def test_dump_loads_back_and_each_dumped_value_sets(group, processes, probe, tmp_path):
    cases = GROUPS[group]
    _start(cases, processes, tmp_path)
    dumped = {}  # node -> parameter values in its dump file for the restart
    for case in cases:
        for *_, node_name in NODES[case]:
            dumped[node_name] = _check_node(probe, node_name, tmp_path, case == "recorder")

    # the dump as a parameter file at start-up (rcl's own YAML reader): the same values
    processes.stop_all()
    _start(cases, processes, tmp_path, params_file=True)
    for node_name, values in dumped.items():
        srv = Parameters(probe, node_name)
        names = sorted(values)
        changed = _changed(values, srv.values(names), names)
        assert not changed, f"{node_name} started with its dump: " + "\n  ".join(changed)


def _nudged_dump(srv, names, writable, path, node_name) -> dict:
    """One writable double moved by a relative 2**-20 (so a start-up that ignored the file would
    show), then the node dumped to `path` again; the values dumped."""
    values = srv.values(names)
    for n in sorted(writable):
        v = values[n]
        if v.type == ParameterType.PARAMETER_DOUBLE and v.double_value != 0.0:
            msg = ParameterMsg(name=n, value=set_value(repr(v.double_value * (1 + 2.0 ** -20))))
            if srv.set([msg])[0].successful:
                break
    values = srv.values(names)
    path.write_text(dump_text(f"/{node_name}", values))
    return values


def _integer_text(value):
    """'40' for a double 40.0 (a user's `ros2 param set ... gains.k1 40`), else None."""
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return None


USER_TEXTS = {"as dumped": set_text, "as Python prints it": str, "as an integer": _integer_text}


def _choices_read_back_as_text(srv, names) -> None:
    """Each admissible value of a string parameter with choices (its descriptor's
    'one of: ...') is a string for `ros2 param set` and through a dump (not `on`, `no`, `1`)."""
    for d in srv.descriptors(names):
        if d.type == ParameterType.PARAMETER_STRING and d.additional_constraints.startswith("one of: "):
            for choice in d.additional_constraints[len("one of: "):].split(", "):
                for text in (choice, set_text(choice), str(yaml.safe_load(set_text(choice)))):
                    v = set_value(text)
                    assert (v.type, v.string_value) == (ParameterType.PARAMETER_STRING, choice), (
                        f"{d.name}: choice {choice!r} written {text!r} is not that text for the CLI")


# ------------------------------------------------------------------ the rules, without DDS
def _loaded(value):
    """What `ros2 param load` sends for `value` dumped (support/param_cli, the CLI's parsers)."""
    import tempfile
    with tempfile.NamedTemporaryFile("w", suffix=".yaml") as f:
        f.write(dump_text("/n", {"p": Parameter("p", value=value).get_parameter_value()}))
        f.flush()
        (msg,) = load_parameters(f.name)
    return Parameter.from_parameter_msg(msg)


@pytest.mark.parametrize("value, cli_type", [
    (1e-11, Parameter.Type.STRING), (5e-06, Parameter.Type.STRING), (2.5e-06, Parameter.Type.DOUBLE),
    (1e16, Parameter.Type.STRING), ([0.25, 5e-05], Parameter.Type.STRING), (40.0, Parameter.Type.DOUBLE)])
def test_the_cli_loads_a_dumped_double_as_text_when_python_writes_it_without_a_dot(value, cli_type):
    """The trap itself, so the helper is known to follow the CLI: load prints each value with
    Python and parses that with YAML 1.1 (rclpy parameter_dict_from_yaml_file)."""
    assert _loaded(value).type_ == cli_type


@pytest.mark.parametrize("d, sent, want", [
    (ParamDef("x", "", kind=float), "1e-11", 1e-11),
    (ParamDef("x", "", kind=float), 40, 40.0),
    (ParamDef("x", "", kind=list, item=float), "[0.25, 5e-05]", [0.25, 5e-05]),
    (ParamDef("x", "", kind=list, item=float), [], []),
    (ParamDef("x", "", kind=list, item=int), [], []),
    (ParamDef("x", "", kind=list, item=float), [1, 2], [1.0, 2.0]),
])
def test_a_node_takes_each_cli_form_of_a_number_in_the_declared_type(d, sent, want):
    """What the binder's pre-set step makes of a value as the CLI sends it (`ros2 param set` of
    an empty list sends a boolean array, `load` of a dumped [] too)."""
    p = Parameter("x", value=sent) if sent != [] else Parameter("x", Parameter.Type.BOOL_ARRAY, [])
    got = _coerced(p, {"x": d})
    assert got.type_ == d.ros_type()
    values = list(got.value) if d.kind is list else [got.value]
    assert values == (want if d.kind is list else [want])
    assert all(type(v) is (d.item if d.kind is list else d.kind) for v in values)


@pytest.mark.parametrize("sent", [True, "on", "1e-11x", "nan", "[0.1, on]"])
def test_anything_else_reaches_the_node_as_sent_and_is_refused_there(sent):
    d = ParamDef("x", "", kind=list, item=float) if str(sent).startswith("[") else ParamDef("x", "")
    p = Parameter("x", value=sent)
    assert _coerced(p, {"x": d}) is p
