"""The virtual rig: the simulated plant behind a Modbus TCP server with the real I/O module's map.

    ros2 run hyd_io_bridge virtual_rig [--ros-args -p lockstep:=true]

So that the whole path -- plant -> Modbus -> I/O bridge -> selector -> controller -- runs on this
machine against a real server on loopback. The node is the simulator node (name `plant_sim`: the
same parameters, reset service, ground truth and /clock) without its DDS sample and actuator
topics; instead it serves config/io_bridge.yaml's register map (pymodbus, in its own asyncio
thread). The bridge writes the outputs and reads the inputs in one function-23 transaction:
- real time: the plant steps on its own 1 kHz timer; a write applies the commands;
- lockstep: a write whose answer-step equals the plant's step count advances one period, so the
  read of the same transaction returns the next sample.
`VirtualRigImage` is the register logic without ROS or sockets.
"""
from __future__ import annotations

import asyncio
import threading
from typing import Optional

from rclpy.task import Future

from hyd_msgs_util.node_main import run_node
from hyd_msgs_util.rig_errors import StartupError
from hyd_msgs_util.ros_params import ParameterBinder
from hyd_msgs_util.sample import MeasuredSample
from hyd_plant_sim.simulator import RigSimulator
from hyd_plant_sim.simulator_node import SimulatorNode

from .modbus_params import io_param_defs
from .register_map import INPUTS, OUTPUTS, RegisterMap

IO_CONFIG = "io_bridge.yaml"


class VirtualRigImage:
    """The I/O module's register image of a RigSimulator. Not thread-safe: callers hold a lock."""

    def __init__(self, sim: RigSimulator, rmap: RegisterMap, lockstep: bool):
        self.sim, self.rmap, self.lockstep = sim, rmap, lockstep
        self.inputs: list[int] = [0] * len(INPUTS)
        self.writes = 0
        self.refused = 0
        self.refresh(sim.last_sample)

    def refresh(self, s: MeasuredSample) -> None:
        """The input image after the plant produced sample `s`."""
        self.inputs = self.rmap.encode_inputs(self.sim.step_count, s.x_raw, s.p_a, s.p_l, s.p_b,
                                              s.alpha, s.end_left, s.end_right)

    def write_outputs(self, regs: list[int]) -> bool:
        """Apply an output image; True if the plant advanced (lockstep answer to its step)."""
        out = self.rmap.decode_outputs(regs)
        self.writes += 1
        if tuple(out.pattern) != tuple(self.sim.pattern):
            self.sim.command_valves(out.pattern)
        if abs(out.load_pressure - self.sim.plant.p_l_setpoint) > 1.0:
            if self.sim.command_load(max(out.load_pressure, 0.0)):
                self.refused += 1
        if self.lockstep:
            if out.answer_step != (self.sim.step_count & 0xFFFFFFFF):
                return False  # not an answer to the present sample: commands kept, no step
            self.sim.command_pump(out.u)
            self.refresh(self.sim.step())
            return True
        if self.sim.command_pump(out.u):
            self.refused += 1
        return False


class VirtualRigNode(SimulatorNode):
    def __init__(self, **node_options) -> None:
        super().__init__(dds_io=False, **node_options)
        self.io = ParameterBinder(self, io_param_defs(), (IO_CONFIG,))
        self.rmap = RegisterMap.from_parameters(self.io.values)
        self.lock = threading.Lock()
        self.image = VirtualRigImage(self.sim, self.rmap, self.lockstep_mode)
        self._loop: Optional[asyncio.AbstractEventLoop] = None
        # a server that cannot run (port taken, pymodbus missing) ends the node with the reason:
        # a virtual rig without its I/O must not look alive
        self.done = Future()
        self._thread = threading.Thread(target=self._serve, name="modbus-server", daemon=True)
        self._thread.start()
        host, port = self.io["io.modbus.host"], self.io["io.modbus.port"]
        self.get_logger().info(f"virtual rig serving Modbus TCP on {host}:{port} "
                               f"({'lockstep' if self.lockstep_mode else 'real time'})")

    # --------------------------------------------------------------- Modbus server (own thread)
    def _serve(self) -> None:
        try:
            from pymodbus.server import StartAsyncTcpServer
            from pymodbus.simulator import DataType, SimData, SimDevice
        except ImportError as exc:
            self.done.set_exception(StartupError(
                f"pymodbus is not installed ({exc}): pip install -r config/requirements.txt"))
            return
        size = max(self.rmap.input_address + len(INPUTS), self.rmap.output_address + len(OUTPUTS))
        device = SimDevice(id=self.io["io.modbus.device_id"],
                           simdata=[SimData(0, values=[0] * size, datatype=DataType.REGISTERS)],
                           action=self._action)
        self._loop = asyncio.new_event_loop()
        try:
            self._loop.run_until_complete(StartAsyncTcpServer(
                context=device, address=(self.io["io.modbus.host"], self.io["io.modbus.port"])))
        except BaseException as exc:  # noqa: BLE001 -- reported through `done`
            self.done.set_exception(StartupError(f"Modbus server failed: {exc!r}"))
            return
        if not self.done.done():  # the server stopped without being asked
            self.done.set_exception(StartupError("Modbus server stopped"))

    async def _action(self, func_code, start_address, address, count, registers, values):
        """pymodbus calls this on every access: a write of the output block applies it (and in
        lockstep may step); every access sees the present input image."""
        ia, oa = self.rmap.input_address, self.rmap.output_address
        with self.lock:
            if values is not None and address <= oa < address + count:
                block = list(registers[oa - start_address:oa - start_address + len(OUTPUTS)])
                block[oa - address:oa - address + len(values)] = list(values)[:len(OUTPUTS)]
                stepped = self.image.write_outputs(block[:len(OUTPUTS)])
                if stepped:
                    SimulatorNode._publish(self, self.sim.last_sample)
            registers[ia - start_address:ia - start_address + len(INPUTS)] = self.image.inputs
        return None

    # --------------------------------------------------------------- simulator hooks
    def _publish(self, sample) -> None:
        if hasattr(self, "image"):  # the base class publishes once before the image exists
            self.image.refresh(sample)
        super()._publish(sample)

    def _tick(self) -> None:
        with self.lock:
            super()._tick()

    def _resend_if_unanswered(self) -> None:
        # Under the lock like every other access to the plant and the image: this timer runs on
        # the ROS thread, and a resend that interleaved with a Modbus step refreshed the image
        # with the sample from before the step -- the bridge then sent an old stamp after a newer
        # one, the controller took it for a rig restart and restarted its observers mid-run.
        with self.lock:
            super()._resend_if_unanswered()

    def _on_reset(self, request, response):
        with self.lock:
            return super()._on_reset(request, response)

    def close(self) -> None:
        if not self.done.done():
            self.done.set_result(True)  # an asked-for stop: the server ending is no failure
        if self._loop is not None:
            from pymodbus.server import ServerAsyncStop
            try:
                asyncio.run_coroutine_threadsafe(ServerAsyncStop(), self._loop).result(timeout=2.0)
            except Exception:  # noqa: BLE001 -- stopping anyway
                pass


def main(args=None) -> int:
    return run_node(VirtualRigNode, args, name="virtual_rig")


if __name__ == "__main__":
    raise SystemExit(main())
