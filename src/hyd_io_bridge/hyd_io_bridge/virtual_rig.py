"""The virtual rig: the simulated plant behind a Modbus TCP server with the real I/O module's map.

    ros2 run hyd_io_bridge virtual_rig [--ros-args -p lockstep:=true]

So that the whole path -- plant -> Modbus -> I/O bridge -> selector -> controller -- runs on this
machine against a real server on loopback. The node (name `plant_sim`) composes the simulated
rig that the simulator node composes too (hyd_plant_sim.simulator_shell.SimulatedRig: the same
parameters, core, reset service, rule 7 guard, ground truth and diagnostics) with, instead of the
DDS sample and actuator topics, a Modbus server (modbus_server.RegisterServer, its own thread)
serving config/io_bridge.yaml's register map from the plant's register image
(rig_image.VirtualRigImage):
- real time: the plant steps on its own 1 kHz timer; a write applies the commands;
- lockstep: a write whose answer-step equals the plant's step count advances one period, so the
  read of the same transaction returns the next sample. /clock comes from the I/O bridge, which
  sends the samples on.
One lock orders the Modbus thread's accesses and the ROS thread's ticks and resets: a resend or
tick that interleaved with a Modbus step refreshed the image with the sample from before the
step -- the bridge then sent an old stamp after a newer one.
"""
from __future__ import annotations

import threading
from typing import Optional

from rclpy.node import Node
from rclpy.task import Future

from hyd_msgs_util.node_main import run_node
from hyd_msgs_util.rig_errors import StartupError
from hyd_msgs_util.ros_params import ParameterBinder
from hyd_msgs_util.sample import MeasuredSample
from hyd_plant_sim.simulator_params import NODE_NAME
from hyd_plant_sim.simulator_shell import SimulatedRig

from .modbus_params import io_param_defs
from .modbus_server import RegisterServer
from .register_map import RegisterMap, RegisterMapError
from .rig_image import VirtualRigImage

__all__ = ["VirtualRigImage", "VirtualRigNode", "main"]

IO_CONFIG = "io_bridge.yaml"


class VirtualRigNode(Node):
    """SimulatedRig behind a Modbus server (see module docstring)."""

    def __init__(self, **node_options) -> None:
        super().__init__(NODE_NAME, **node_options)
        self.lock = threading.Lock()
        self.image: Optional[VirtualRigImage] = None
        self.rig = SimulatedRig(self, self._emit, self.lock)
        self.sim = self.rig.sim
        self.io = ParameterBinder(self, io_param_defs(), (IO_CONFIG,))
        try:
            # the map's io.* and the sensors' shared sensors.* (the simulated rig's own)
            self.rmap = RegisterMap.from_parameters({**self.rig.params.values, **self.io.values})
        except RegisterMapError as exc:  # the bridge refuses the same map: so does its rig
            raise StartupError(str(exc)) from None
        self.image = VirtualRigImage(self.sim, self.rmap, self.rig.lockstep)
        self.rig.start()
        # a server that cannot run (port taken) ends the node with the reason:
        # a virtual rig without its I/O must not look alive
        self.done = Future()
        host, port = self.io["io.modbus.host"], self.io["io.modbus.port"]
        self.server = RegisterServer(self.rmap, host, port, self.io["io.modbus.device_id"],
                                     self._access, self._server_ended)
        self.get_logger().info(f"virtual rig serving Modbus TCP on {host}:{port} "
                               f"({'lockstep' if self.rig.lockstep else 'real time'})")

    def _emit(self, sample: MeasuredSample) -> None:
        """The plant produced `sample` (under the lock): the input image shows it."""
        if self.image is not None:
            self.image.refresh(sample)

    def _access(self, outputs: Optional[list[int]]) -> list[int]:
        """A Modbus access (server thread): a write of the output block applies it (and in
        lockstep may step); every access sees the present input image."""
        with self.lock:
            if outputs is not None and self.image.write_outputs(outputs):
                self.rig.publish(self.sim.last_sample)
            return list(self.image.inputs)

    def _server_ended(self, reason: str) -> None:
        if not self.done.done():
            self.done.set_exception(StartupError(reason))

    def close(self) -> None:
        if not self.done.done():
            self.done.set_result(True)  # an asked-for stop: the server ending is no failure
        self.server.close()


def main(args=None) -> int:
    return run_node(VirtualRigNode, args, name="virtual_rig")


if __name__ == "__main__":
    raise SystemExit(main())
