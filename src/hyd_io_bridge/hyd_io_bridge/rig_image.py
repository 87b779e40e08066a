"""The I/O module's register image of a simulated rig (the virtual rig's register logic, without
ROS or sockets). No rclpy import.

The bridge writes the outputs and reads the inputs in one function-23 transaction:
- real time: the plant steps on its own timer; a write applies the commands;
- lockstep: a write whose answer-step equals the plant's step count advances one period, so the
  read of the same transaction returns the next sample.
"""
from __future__ import annotations

from hyd_msgs_util.sample import MeasuredSample
from hyd_plant_sim.simulator import RigSimulator

from .register_map import INPUTS, RegisterMap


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
