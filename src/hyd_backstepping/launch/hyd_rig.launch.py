"""The hyd-rig graph for native ROS 2 Jazzy installs (colcon build + `source install/setup.bash`):

    ros2 launch hyd_backstepping hyd_rig.launch.py [lockstep:=true [paced:=true]] [virtual_rig:=true]
        [composed:=true] [controller:=backstepping|pid|identification] [record:=<dir>]
        [desk:=true] [side:=all|rig|control]
        [params_file:=<your overrides.yaml>] [config_dir:=<dir with config/*.yaml>]

Starts the nodes hyd_backstepping.graph.spec.graph_nodes lists -- the same ones, with the same
parameters, as the process launcher `ros2 run hyd_backstepping graph` (which needs no launch
tools). Each node reads its defaults from the config files (share/hyd_msgs_util/config/, or
`config_dir`); `params_file` (ROS parameter-file format) overrides them for every node it names.
Discovery stays on this machine unless ROS_AUTOMATIC_DISCOVERY_RANGE is set in the environment;
`side:=rig` / `side:=control` start one machine's part of a graph across two (README, "Two
machines": set ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET or ROS_STATIC_PEERS on both).
The rig stays in mode 2 until a mode is selected.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable
from launch.substitutions import EnvironmentVariable, LaunchConfiguration
from launch_ros.actions import Node

from hyd_backstepping.graph.spec import graph_nodes

ARGUMENTS = {
    "lockstep": ("false", "simulated time: the plant advances one period per command"),
    "paced": ("false", "with lockstep: the simulated rig no faster than real time"),
    "virtual_rig": ("false", "the plant behind Modbus TCP and the I/O bridge (the real rig's path)"),
    "composed": ("false", "simulator, reference and controller in one process"),
    "controller": ("backstepping", "backstepping, pid or identification"),
    "record": ("", "record the graph's topics into a bag under this directory ('' = no)"),
    "desk": ("false", "the operator's web control desk too (http://127.0.0.1:8090/)"),
    "side": ("all", "all, or one machine's part of a graph across two: rig or control"),
    "params_file": ("", "a ROS parameter file overriding the config defaults ('' = none)"),
    "config_dir": ("", "directory of the config/*.yaml defaults ('' = the installed ones)"),
}


def _flag(text: str) -> bool:
    if text.lower() in ("true", "1", "yes"):
        return True
    if text.lower() in ("false", "0", "no"):
        return False
    raise ValueError(f"expected true or false, got {text!r}")


def _nodes(context):
    arg = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    record = arg["record"]
    specs = graph_nodes(lockstep=_flag(arg["lockstep"]), composed=_flag(arg["composed"]),
                        virtual_rig=_flag(arg["virtual_rig"]), controller=arg["controller"],
                        recorder_params={"output_dir": record, "prefix": "graph"} if record else None,
                        desk_params={} if _flag(arg["desk"]) else None,
                        paced=_flag(arg["paced"]), side=arg["side"])
    actions = []
    if arg["config_dir"]:
        actions.append(SetEnvironmentVariable("HYD_RIG_CONFIG_DIR", arg["config_dir"]))
    overrides = [arg["params_file"]] if arg["params_file"] else []
    for spec in specs:
        actions.append(Node(package=spec.package, executable=spec.executable,
                            arguments=list(spec.args), output="screen", emulate_tty=True,
                            # the graph variant's own settings last: they must hold
                            parameters=[*overrides, dict(spec.params)]))
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, (default, text) in ARGUMENTS.items()),
        SetEnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE",
                               EnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE",
                                                   default_value="LOCALHOST")),
        OpaqueFunction(function=_nodes),
    ])
