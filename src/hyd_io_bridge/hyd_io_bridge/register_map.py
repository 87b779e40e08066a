"""The rig's I/O as Modbus registers, and the conversions at that edge (seed 000 Tables 5 and 11).

What a lab I/O module exposes is raw: ADC counts of normalised +-10 V signals (+-1 unit =
+-`adc_counts_per_unit` counts), SSI encoder counts, digital I/O words whose bit n is channel IOn.
Everything inside hyd-rig is SI. This module is the only place that converts between the two:
- inputs  p_A, p_L (, p_B): 315 bar per unit;  z_act: 17.72 mm per unit;  encoder: 20 um per count;
          end switches: IO12 (left) and IO21 (right);
- outputs pump valve: 1/10 unit per volt;  desired load pressure: 1/315 unit per bar;
          pump maximum pressure: a constant in units;  valves V0..V6 on IO1, IO3, ..., IO13.
The register addresses, channel numbers and gains come from config/io_bridge.yaml (`io.*`), shared
by the I/O bridge and the virtual rig, so both sides read the same map. The first two input
registers carry a step counter (samples since the rig's last reset): the virtual rig provides it;
it also lets the bridge see a stale input image. One Modbus transaction per period (function 23:
write the outputs, then read the inputs). No rclpy import.
"""
from __future__ import annotations

import math

from dataclasses import dataclass
from typing import Any, Mapping, Optional

from hyd_msgs_util.units import M_PER_MM, PA_PER_BAR
from hyd_msgs_util.valve_modes import N_VALVES, Pattern

INPUTS = ("step_hi", "step_lo", "encoder_hi", "encoder_lo", "p_a", "p_l", "z_act", "p_b",
          "di_lo", "di_hi")
OUTPUTS = ("answer_hi", "answer_lo", "pump_valve", "load_pressure", "pump_max_pressure",
           "do_lo", "do_hi")
VALVE_CHANNELS = tuple(f"V{i}" for i in range(N_VALVES))


class RegisterMapError(ValueError):
    """An inconsistent register map or an out-of-range value; the text names it."""


@dataclass(frozen=True)
class RawInputs:
    """One input image, converted to SI."""

    step: int
    x_raw: float          # m, encoder counts x m/count
    p_a: float            # Pa
    p_l: float            # Pa
    p_b: Optional[float]  # Pa, None if the rig has no p_B sensor
    alpha: float          # m, z_act
    end_left: bool
    end_right: bool


@dataclass(frozen=True)
class Outputs:
    answer_step: int
    u: float              # V
    load_pressure: float  # Pa
    pattern: Pattern


def _s16(value: float) -> int:
    """A signed count as an unsigned 16-bit register (two's complement)."""
    return int(value) & 0xFFFF


def _from_s16(reg: int) -> int:
    return reg - 0x10000 if reg & 0x8000 else reg


@dataclass(frozen=True)
class RegisterMap:
    input_address: int
    output_address: int
    channels: Mapping[str, int]     # V0..V6, end_left, end_right -> IO channel number
    adc_counts_per_unit: int
    encoder_m_per_count: float
    pa_per_unit: float              # p_A, p_B, p_L: 315 bar per unit
    alpha_m_per_unit: float         # z_act: 17.72 mm per unit
    unit_per_volt: float            # control output: 1/10 unit per volt
    unit_per_pa: float              # desired load: 1/315 unit per bar
    pump_max_pressure_unit: float
    has_p_b: bool = True

    @classmethod
    def from_parameters(cls, v: Mapping[str, Any]) -> "RegisterMap":
        """From the flat `io.*` parameters (config/io_bridge.yaml)."""
        try:
            channels = {name: int(v[f"io.channels.{name}"])
                        for name in (*VALVE_CHANNELS, "end_left", "end_right")}
            m = cls(input_address=int(v["io.registers.inputs"]),
                    output_address=int(v["io.registers.outputs"]),
                    channels=channels,
                    adc_counts_per_unit=int(v["io.adc_counts_per_unit"]),
                    encoder_m_per_count=float(v["io.encoder_m_per_count"]),
                    pa_per_unit=float(v["io.gains.pressure_bar_per_unit"]) * PA_PER_BAR,
                    alpha_m_per_unit=float(v["io.gains.z_act_mm_per_unit"]) * M_PER_MM,
                    unit_per_volt=float(v["io.gains.control_unit_per_volt"]),
                    unit_per_pa=float(v["io.gains.load_unit_per_bar"]) / PA_PER_BAR,
                    pump_max_pressure_unit=float(v["io.gains.pump_max_pressure_unit"]),
                    has_p_b=bool(v["io.has_p_b"]))
        except KeyError as exc:
            raise RegisterMapError(f"register map: parameter {exc.args[0]} is missing") from None
        return m.check()

    @property
    def pump_range_v(self) -> float:
        """Largest |pump voltage| [V] the analog output can represent (full scale = 1 unit)."""
        return 1.0 / self.unit_per_volt

    @property
    def load_range_pa(self) -> float:
        """Largest load pressure setpoint [Pa] the analog output can represent."""
        return 1.0 / self.unit_per_pa

    def output_problem(self, u: Optional[float] = None, load_pressure: Optional[float] = None) -> str:
        """'' if the pump voltage [V] / load setpoint [Pa] fit the analog outputs, else why not
        (an output beyond full scale would be clipped by the converter: a silent wrong value)."""
        if u is not None and not (math.isfinite(u) and abs(u) <= self.pump_range_v):
            return f"pump command {u!r} V outside +-{self.pump_range_v:g} V"
        if load_pressure is not None and not (
                math.isfinite(load_pressure) and 0.0 <= load_pressure <= self.load_range_pa):
            return (f"load setpoint {load_pressure / PA_PER_BAR!r} bar outside "
                    f"[0, {self.load_range_pa / PA_PER_BAR:g}] bar")
        return ""

    def check(self) -> "RegisterMap":
        ins = range(self.input_address, self.input_address + len(INPUTS))
        outs = range(self.output_address, self.output_address + len(OUTPUTS))
        if set(ins) & set(outs):
            raise RegisterMapError("register map: input and output blocks overlap")
        for name, ch in self.channels.items():
            if not 0 <= ch < 32:
                raise RegisterMapError(f"register map: channel {name} = IO{ch} outside IO0..IO31")
        valve_ch = [self.channels[v] for v in VALVE_CHANNELS]
        if len(set(valve_ch)) != N_VALVES:
            raise RegisterMapError("register map: two valves on one output channel")
        if self.adc_counts_per_unit <= 0 or self.encoder_m_per_count <= 0:
            raise RegisterMapError("register map: counts per unit and metres per count must be > 0")
        return self

    # ------------------------------------------------------------------ helpers
    def _adc(self, value: float, per_unit: float) -> int:
        c = round(value / per_unit * self.adc_counts_per_unit)
        return max(-32768, min(32767, c))

    def _unadc(self, reg: int, per_unit: float) -> float:
        return _from_s16(reg) / self.adc_counts_per_unit * per_unit

    @staticmethod
    def _word_bits(bits: Mapping[int, bool]) -> tuple[int, int]:
        word = 0
        for ch, on in bits.items():
            if on:
                word |= 1 << ch
        return word & 0xFFFF, (word >> 16) & 0xFFFF

    # ------------------------------------------------------------------ inputs (rig -> bridge)
    def encode_inputs(self, step: int, x_raw: float, p_a: float, p_l: float, p_b: Optional[float],
                      alpha: float, end_left: bool, end_right: bool) -> list[int]:
        """The input image of a rig at these (SI) readings: what the I/O module would show."""
        counts = round(x_raw / self.encoder_m_per_count)
        if not 0 <= counts < 1 << 32:
            raise RegisterMapError(f"encoder count {counts} outside the 32-bit range")
        di_lo, di_hi = self._word_bits({self.channels["end_left"]: end_left,
                                        self.channels["end_right"]: end_right})
        step &= 0xFFFFFFFF
        return [step >> 16, step & 0xFFFF, counts >> 16, counts & 0xFFFF,
                _s16(self._adc(p_a, self.pa_per_unit)), _s16(self._adc(p_l, self.pa_per_unit)),
                _s16(self._adc(alpha, self.alpha_m_per_unit)),
                _s16(self._adc(p_b if p_b is not None else 0.0, self.pa_per_unit)), di_lo, di_hi]

    def decode_inputs(self, regs: list[int]) -> RawInputs:
        """SI readings from an input image."""
        if len(regs) != len(INPUTS):
            raise RegisterMapError(f"input image has {len(regs)} registers, expected {len(INPUTS)}")
        r = dict(zip(INPUTS, regs))
        di = r["di_lo"] | r["di_hi"] << 16
        return RawInputs(
            step=r["step_hi"] << 16 | r["step_lo"],
            x_raw=(r["encoder_hi"] << 16 | r["encoder_lo"]) * self.encoder_m_per_count,
            p_a=self._unadc(r["p_a"], self.pa_per_unit),
            p_l=self._unadc(r["p_l"], self.pa_per_unit),
            p_b=self._unadc(r["p_b"], self.pa_per_unit) if self.has_p_b else None,
            alpha=self._unadc(r["z_act"], self.alpha_m_per_unit),
            end_left=bool(di >> self.channels["end_left"] & 1),
            end_right=bool(di >> self.channels["end_right"] & 1))

    # ------------------------------------------------------------------ outputs (bridge -> rig)
    def encode_outputs(self, answer_step: int, u: float, load_pressure: float,
                       pattern: Pattern) -> list[int]:
        """The output image for pump voltage u [V], load setpoint [Pa], valve pattern."""
        if len(pattern) != N_VALVES:
            raise RegisterMapError(f"valve pattern needs {N_VALVES} entries")
        do_lo, do_hi = self._word_bits({self.channels[f"V{i}"]: bool(b) for i, b in enumerate(pattern)})
        answer_step &= 0xFFFFFFFF
        return [answer_step >> 16, answer_step & 0xFFFF,
                _s16(self._adc(u * self.unit_per_volt, 1.0)),
                _s16(self._adc(load_pressure * self.unit_per_pa, 1.0)),
                _s16(self._adc(self.pump_max_pressure_unit, 1.0)), do_lo, do_hi]

    def decode_outputs(self, regs: list[int]) -> Outputs:
        if len(regs) != len(OUTPUTS):
            raise RegisterMapError(f"output image has {len(regs)} registers, expected {len(OUTPUTS)}")
        r = dict(zip(OUTPUTS, regs))
        do = r["do_lo"] | r["do_hi"] << 16
        pattern = tuple(do >> self.channels[f"V{i}"] & 1 for i in range(N_VALVES))
        return Outputs(
            answer_step=r["answer_hi"] << 16 | r["answer_lo"],
            u=_from_s16(r["pump_valve"]) / self.adc_counts_per_unit / self.unit_per_volt,
            load_pressure=_from_s16(r["load_pressure"]) / self.adc_counts_per_unit / self.unit_per_pa,
            pattern=pattern)
