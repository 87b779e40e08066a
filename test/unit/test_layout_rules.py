"""The layout's rules (issue 13), read from the sources: which hyd package may import which, that
package.xml declares what the code imports, that the cores import no ROS, and that modules and
functions stay small (or say why not)."""
from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src"
PACKAGES = ("hyd_msgs_util", "hyd_plant_sim", "hyd_io_bridge", "hyd_backstepping")
MAY_IMPORT = {
    "hyd_msgs_util": set(),                                   # the contract: imports no hyd package
    "hyd_plant_sim": {"hyd_msgs_util"},
    "hyd_io_bridge": {"hyd_msgs_util", "hyd_plant_sim"},     # never hyd_backstepping
    "hyd_backstepping": {"hyd_msgs_util", "hyd_plant_sim", "hyd_io_bridge"},
}
ROS_PACKAGES = {"rclpy", "builtin_interfaces", "std_msgs", "sensor_msgs", "trajectory_msgs", "std_srvs",
                "diagnostic_msgs", "rosgraph_msgs", "rcl_interfaces", "launch", "launch_ros"}
ROSDEP_KEY = {"numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
              "matplotlib": "python3-matplotlib", "pymodbus": "python3-pymodbus",
              "rosbags": "python3-rosbags", "aiohttp": "python3-aiohttp"}
# The modules that talk ROS (nodes, executors, launch, the session on the graph, the contract's QoS
# and message conversions). Every other module is core: no rclpy, no message types.
ROS_SIDE = {
    "hyd_msgs_util": {"actuator_topics", "contract", "diagnostics", "messages", "node_main",
                      "recorder_node", "ros_params", "series_publisher"},
    "hyd_plant_sim": {"scripted_input_node", "simulator_node", "simulator_shell"},
    "hyd_io_bridge": {"bridge_node", "selector_node", "virtual_rig", "desk.desk_node",
                      "desk.plot_feed", "desk.tuning_client"},
    "hyd_backstepping": {"nodes.*", "jobs.*", "graph.composed", "experiments.session",
                         "experiments.graph_client", "experiments.identification_run"},
}
MODULE_LINES = 320      # "no module over ~300 lines ... without a reason in its docstring"
FUNCTION_LINES = 65     # "... or function over ~60"
REASON = "Long because"


def modules(pkg: str):
    root = SRC / pkg / pkg
    for f in sorted(root.rglob("*.py")):
        rel = f.relative_to(root).with_suffix("")
        name = ".".join(rel.parts)
        yield (name[:-len(".__init__")] if name.endswith(".__init__") else name), f


def top_imports(tree: ast.AST) -> set[str]:
    out = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.Import):
            out |= {a.name.split(".")[0] for a in n.names}
        elif isinstance(n, ast.ImportFrom) and n.level == 0 and n.module:
            out.add(n.module.split(".")[0])
    return out


def ros_side(pkg: str, name: str) -> bool:
    return any(name == p or (p.endswith(".*") and name.startswith(p[:-1]))
               for p in ROS_SIDE[pkg])


def exec_depends(pkg: str) -> set[str]:
    root = ET.parse(SRC / pkg / "package.xml").getroot()
    return {e.text.strip() for tag in ("depend", "exec_depend") for e in root.iter(tag)}


@pytest.mark.parametrize("pkg", PACKAGES)
def test_imports_follow_the_package_rules_and_package_xml_declares_them(pkg):
    depends = exec_depends(pkg)
    used: set[str] = set()
    for name, f in modules(pkg):
        imports = top_imports(ast.parse(f.read_text())) - set(sys.stdlib_module_names) - {pkg}
        hyd = {m for m in imports if m.startswith("hyd_")}
        assert hyd <= MAY_IMPORT[pkg], f"{pkg}.{name} imports {sorted(hyd - MAY_IMPORT[pkg])}"
        used |= imports
    for mod in sorted(used):
        key = ROSDEP_KEY.get(mod, mod)
        assert key in depends, f"{pkg} imports {mod}: package.xml lacks <exec_depend>{key}</exec_depend>"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_only_the_ros_side_imports_rclpy_or_message_types(pkg):
    seen = set()
    for name, f in modules(pkg):
        ros = top_imports(ast.parse(f.read_text())) & ROS_PACKAGES
        if ros_side(pkg, name):
            seen.add(name)
        else:
            assert not ros, f"{pkg}.{name} is core (not in ROS_SIDE) but imports {sorted(ros)}"
    # the list names modules that exist (it cannot go stale unnoticed)
    for p in ROS_SIDE[pkg]:
        assert any(n == p or (p.endswith(".*") and n.startswith(p[:-1])) for n in seen), \
            f"ROS_SIDE names {pkg}.{p}, which does not exist"


def long_without_reason():
    for pkg in PACKAGES:
        for name, f in modules(pkg):
            text = f.read_text()
            tree = ast.parse(text)
            if len(text.splitlines()) > MODULE_LINES and REASON not in (ast.get_docstring(tree) or ""):
                yield f"{pkg}.{name}: {len(text.splitlines())} lines"
            for n in ast.walk(tree):
                if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    lines = n.end_lineno - n.lineno + 1
                    if lines > FUNCTION_LINES and REASON not in (ast.get_docstring(n) or ""):
                        yield f"{pkg}.{name}.{n.name}: {lines} lines"


def test_modules_and_functions_are_small_or_say_why():
    big = list(long_without_reason())
    assert not big, (f"over {MODULE_LINES} lines per module or {FUNCTION_LINES} per function, "
                     f"without '{REASON} ...' in the docstring:\n  " + "\n  ".join(big))
