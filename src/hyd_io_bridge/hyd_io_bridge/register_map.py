"""The rig's I/O as Modbus registers, and the conversions at that edge (seed 000 Tables 5 and 11).

What a lab I/O module exposes is raw: ADC counts of normalised +-10 V signals (+-1 unit =
+-`adc_counts_per_unit` counts), SSI encoder counts, digital I/O words whose bit n is channel IOn.
Everything inside hyd-rig is SI. This module is the only place that converts between the two:
- inputs  p_A, p_L (, p_B): 315 bar per unit;  z_act: 17.72 mm per unit;  encoder: 20 um per count;
          end switches: IO12 (left) and IO21 (right);
- outputs pump valve: 1/10 unit per volt;  desired load pressure: 1/315 unit per bar;
          pump maximum pressure: a constant in units;  valves V0..V6 on IO1, IO3, ..., IO13.
The register addresses, channel numbers and output gains come from config/io_bridge.yaml (`io.*`),
the inputs' converter, gains and the encoder step from config/sensors.yaml (`sensors.*`, the
simulated rig's too); both shared by the I/O bridge and the virtual rig, so both sides read the
same map. The first two input
registers carry a step counter (samples since the rig's last reset): the virtual rig provides it;
it also lets the bridge see a stale input image. One Modbus transaction per period (function 23:
write the outputs, then read the inputs). No rclpy import.

Full scale, both ways (issue 12, rule 8: no silent clipping at this edge). A 16-bit signed register
holds -32768 ... +32767 counts; with the rig's 32768 counts per unit, +1 unit nominal is +32768,
one count beyond the register's top code.
- Outputs: a value beyond the converter's +-1 unit by more than half a count (the rounding) is
  refused (`RegisterMapError` naming channel, value, unit and range), never clipped; +1 unit
  itself (+10 V, 315 bar of desired load), and what rounds to it, is written as the top code
  32767, one count (0.03 %) short of nominal -- the converter's own full scale.
- Inputs: a converter reads its top or bottom code (32767 / -32768) when the signal is at or beyond
  full scale: the value is unknown, not the full-scale number. `decode_inputs` gives NaN for such an
  analogue channel (p_A, p_L, p_B, z_act) and names it in `RawInputs.over_range`; the bridge
  publishes the NaN and requests an all-stop naming the sensor. One count inside is a reading.
  (A module whose nominal full scale lies below the top code, e.g. 27648 counts per unit, passes
  counts between the two as readings: only the saturated codes are unknown.)
- `encode_inputs` (the virtual rig: what the I/O module would show) saturates at those codes, as a
  converter does: a reading beyond full scale shows as the top code, which the bridge flags.
- Config: `adc_counts_per_unit` must put +-1 unit into 16 bits (1 ... 32768), the pump output's
  full scale must carry the valve's +-10 V, and the pressure inputs' full scale must lie above the
  250 bar system limit, or the selector's pressure trip could never see an over-pressure.
"""
from __future__ import annotations

import math

from dataclasses import dataclass
from typing import Any, Mapping, Optional

from hyd_msgs_util.rig_limits import SYSTEM_PRESSURE_LIMIT_PA, VALVE_VOLTAGE_MAX_V
from hyd_msgs_util.sensor_params import (ADC_COUNTS_PER_UNIT, ENCODER_STEP, PRESSURE_BAR_PER_UNIT,
                                         Z_ACT_MM_PER_UNIT)
from hyd_msgs_util.units import M_PER_MM, PA_PER_BAR
from hyd_msgs_util.valve_modes import N_VALVES, Pattern

INPUTS = ("step_hi", "step_lo", "encoder_hi", "encoder_lo", "p_a", "p_l", "z_act", "p_b",
          "di_lo", "di_hi")
OUTPUTS = ("answer_hi", "answer_lo", "pump_valve", "load_pressure", "pump_max_pressure",
           "do_lo", "do_hi")
VALVE_CHANNELS = tuple(f"V{i}" for i in range(N_VALVES))
S16_MIN, S16_MAX = -0x8000, 0x7FFF
"""A 16-bit signed register's bottom and top codes [counts]."""
ANALOGUE_INPUTS = ("p_A", "p_L", "p_B", "z_act")
"""The analogue input channels, as the rig names them (Table 11; z_act is the sample's `alpha`)."""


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
    # analogue channels (ANALOGUE_INPUTS names) whose converter read its top or bottom code:
    # their values above are NaN (unknown), see `RegisterMap.over_range_text`
    over_range: tuple[str, ...] = ()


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
        """From the flat `io.*` parameters (config/io_bridge.yaml) and the sensors' shared
        `sensors.*` (config/sensors.yaml)."""
        try:
            channels = {name: int(v[f"io.channels.{name}"])
                        for name in (*VALVE_CHANNELS, "end_left", "end_right")}
            m = cls(input_address=int(v["io.registers.inputs"]),
                    output_address=int(v["io.registers.outputs"]),
                    channels=channels,
                    adc_counts_per_unit=int(v[ADC_COUNTS_PER_UNIT]),
                    encoder_m_per_count=float(v[ENCODER_STEP]),
                    pa_per_unit=float(v[PRESSURE_BAR_PER_UNIT]) * PA_PER_BAR,
                    alpha_m_per_unit=float(v[Z_ACT_MM_PER_UNIT]) * M_PER_MM,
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

    @property
    def _half_count(self) -> float:
        """Half a converter count [unit]: the rounding an output may exceed full scale by."""
        return 0.5 / self.adc_counts_per_unit

    def output_problem(self, u: Optional[float] = None, load_pressure: Optional[float] = None) -> str:
        """'' if the pump voltage [V] / load setpoint [Pa] fit the analog outputs, else why not
        (an output beyond full scale would be clipped by the converter: a silent wrong value).
        Full scale is +-1 unit, plus half a count of rounding (see the module docstring)."""
        if u is not None:
            unit = u * self.unit_per_volt
            if not (math.isfinite(unit) and abs(unit) <= 1.0 + self._half_count):
                return (f"pump command {u!r} V outside the pump valve output's full scale "
                        f"+-{self.pump_range_v:g} V")
        if load_pressure is not None:
            unit = load_pressure * self.unit_per_pa
            # a negative setpoint is no pressure a relief valve can hold: refused, not clipped
            if not (math.isfinite(unit) and 0.0 <= unit <= 1.0 + self._half_count):
                return (f"load setpoint {load_pressure / PA_PER_BAR!r} bar outside the desired "
                        f"load output's [0, {self.load_range_pa / PA_PER_BAR:g}] bar")
        return ""

    def over_range_text(self, channel: str) -> str:
        """Why analogue input `channel` (ANALOGUE_INPUTS) gives no value: the bridge's reason."""
        if channel == "z_act":
            scale = f"{self.alpha_m_per_unit / M_PER_MM:.4g} mm"
        elif channel in ANALOGUE_INPUTS:
            scale = f"{self.pa_per_unit / PA_PER_BAR:.4g} bar"
        else:
            raise RegisterMapError(f"{channel!r} is not an analogue input ({', '.join(ANALOGUE_INPUTS)})")
        return f"{channel} at full scale ({scale}): sensor over range"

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
        if not 0 < self.adc_counts_per_unit <= -S16_MIN:
            raise RegisterMapError(
                f"register map: {ADC_COUNTS_PER_UNIT} = {self.adc_counts_per_unit} does not put "
                f"+-1 unit (+-10 V) into a 16-bit signed register: it must be 1 ... {-S16_MIN}")
        gains = {ENCODER_STEP: (self.encoder_m_per_count, "m/count"),
                 PRESSURE_BAR_PER_UNIT: (self.pa_per_unit / PA_PER_BAR, "bar/unit"),
                 Z_ACT_MM_PER_UNIT: (self.alpha_m_per_unit / M_PER_MM, "mm/unit"),
                 "io.gains.control_unit_per_volt": (self.unit_per_volt, "unit/V"),
                 "io.gains.load_unit_per_bar": (self.unit_per_pa * PA_PER_BAR, "unit/bar")}
        for name, (value, unit) in gains.items():
            if not (math.isfinite(value) and value > 0.0):
                raise RegisterMapError(f"register map: {name} = {value:g} {unit} must be finite and > 0")
        if not (math.isfinite(self.pump_max_pressure_unit) and abs(self.pump_max_pressure_unit) <= 1.0):
            raise RegisterMapError(
                f"register map: io.gains.pump_max_pressure_unit = {self.pump_max_pressure_unit!r} "
                f"unit outside the converter's +-1 unit")
        if self.pump_range_v < VALVE_VOLTAGE_MAX_V:
            raise RegisterMapError(
                f"register map: io.gains.control_unit_per_volt = {self.unit_per_volt:g} unit/V puts "
                f"the pump output's full scale at +-{self.pump_range_v:g} V, below the valve's "
                f"+-{VALVE_VOLTAGE_MAX_V:g} V: commands the selector passes would be refused")
        if self.pa_per_unit <= SYSTEM_PRESSURE_LIMIT_PA:
            # at or below the limit, a pressure above it reads as the top code (unknown) at best:
            # the selector's pressure trip could never see it over Modbus (issue 12, rule 1)
            raise RegisterMapError(
                f"register map: {PRESSURE_BAR_PER_UNIT} = {self.pa_per_unit / PA_PER_BAR:g} "
                f"bar/unit puts the pressure inputs' full scale at or below the "
                f"{SYSTEM_PRESSURE_LIMIT_PA / PA_PER_BAR:g} bar system limit: an over-pressure "
                f"could never be read, so the selector's pressure limit could never trip")
        return self

    # ------------------------------------------------------------------ helpers
    def _dac(self, unit: float) -> int:
        """Output counts of `unit` (already checked to lie within full scale + half a count):
        +1 unit with 32768 counts per unit is the register's top code 32767 (module docstring)."""
        return min(S16_MAX, round(unit * self.adc_counts_per_unit))

    def _adc_saturating(self, name: str, value: float, per_unit: float) -> int:
        """Input counts a converter shows for `value` (SI; `per_unit` SI per unit): saturated at
        the register's bottom and top codes, as a converter saturates -- the bridge flags those
        codes as over range, so this clipping is never silent."""
        if not math.isfinite(value):
            raise RegisterMapError(f"input {name} = {value!r}: no converter shows a non-finite value")
        return max(S16_MIN, min(S16_MAX, round(value / per_unit * self.adc_counts_per_unit)))

    def _unadc(self, reg: int, per_unit: float) -> float:
        """SI value of an input register (`per_unit` SI per unit); NaN at the bottom or top code
        (the converter saturated: the value is unknown)."""
        counts = _from_s16(reg)
        if counts in (S16_MIN, S16_MAX):
            return math.nan  # math.nan itself: a repeated sample compares equal (batching)
        return counts / self.adc_counts_per_unit * per_unit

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
                _s16(self._adc_saturating("p_A", p_a, self.pa_per_unit)),
                _s16(self._adc_saturating("p_L", p_l, self.pa_per_unit)),
                _s16(self._adc_saturating("z_act", alpha, self.alpha_m_per_unit)),
                _s16(self._adc_saturating("p_B", p_b if p_b is not None else 0.0, self.pa_per_unit)),
                di_lo, di_hi]

    def decode_inputs(self, regs: list[int]) -> RawInputs:
        """SI readings from an input image. An analogue channel at its converter's bottom or top
        code reads NaN and is named in `over_range` (the value is unknown: module docstring)."""
        if len(regs) != len(INPUTS):
            raise RegisterMapError(f"input image has {len(regs)} registers, expected {len(INPUTS)}")
        r = dict(zip(INPUTS, regs))
        di = r["di_lo"] | r["di_hi"] << 16
        p_a = self._unadc(r["p_a"], self.pa_per_unit)
        p_l = self._unadc(r["p_l"], self.pa_per_unit)
        p_b = self._unadc(r["p_b"], self.pa_per_unit) if self.has_p_b else None
        alpha = self._unadc(r["z_act"], self.alpha_m_per_unit)
        over = tuple(name for name, value in zip(ANALOGUE_INPUTS, (p_a, p_l, p_b, alpha))
                     if value is not None and math.isnan(value))
        return RawInputs(
            step=r["step_hi"] << 16 | r["step_lo"],
            x_raw=(r["encoder_hi"] << 16 | r["encoder_lo"]) * self.encoder_m_per_count,
            p_a=p_a, p_l=p_l, p_b=p_b, alpha=alpha,
            end_left=bool(di >> self.channels["end_left"] & 1),
            end_right=bool(di >> self.channels["end_right"] & 1),
            over_range=over)

    # ------------------------------------------------------------------ outputs (bridge -> rig)
    def encode_outputs(self, answer_step: int, u: float, load_pressure: float,
                       pattern: Pattern) -> list[int]:
        """The output image for pump voltage u [V], load setpoint [Pa], valve pattern.
        RegisterMapError (channel, value, unit, range) for a value beyond the converter's full
        scale: refused, never clipped; +1 unit itself is the top code (module docstring)."""
        if len(pattern) != N_VALVES:
            raise RegisterMapError(f"valve pattern needs {N_VALVES} entries")
        problem = self.output_problem(u=u, load_pressure=load_pressure)
        if problem:
            raise RegisterMapError(f"output refused: {problem}")
        do_lo, do_hi = self._word_bits({self.channels[f"V{i}"]: bool(b) for i, b in enumerate(pattern)})
        answer_step &= 0xFFFFFFFF
        return [answer_step >> 16, answer_step & 0xFFFF,
                _s16(self._dac(u * self.unit_per_volt)),
                _s16(self._dac(load_pressure * self.unit_per_pa)),
                _s16(self._dac(self.pump_max_pressure_unit)), do_lo, do_hi]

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
