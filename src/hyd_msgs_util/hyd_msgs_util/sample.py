"""The measured sample: one instant of every channel the rig measures, in SI units.

This module is the only place that knows the channel layout. A sample always travels whole (one
stamped message), so a consumer can never mix channels of different instants. The simulator and the
I/O bridge produce it; controllers, the selector and the recorder consume it. No rclpy import here:
`hyd_msgs_util.messages` does the ROS message conversion.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

# Channel names as they appear in the message, in publication order. Units in SAMPLE_UNITS.
X = "x_c"                # piston position after the encoder offset [m], 0 = retracted end
P_A = "p_A"              # working cylinder chamber A pressure [Pa, absolute]
P_B = "p_B"              # working cylinder chamber B pressure [Pa, absolute]; absent if not measured
P_L = "p_L"              # load cylinder chamber A pressure [Pa, absolute]
ALPHA = "alpha"          # pump control-cylinder stroke z_act (swashplate) [m]
END_LEFT = "end_left"    # left (retracted, x = 0) end switch [1 = active]
END_RIGHT = "end_right"  # right (extended, x = stroke) end switch [1 = active]
X_RAW = "x_raw"          # raw encoder position before the offset is removed [m]

SAMPLE_CHANNELS: tuple[str, ...] = (X, P_A, P_B, P_L, ALPHA, END_LEFT, END_RIGHT, X_RAW)
OPTIONAL_CHANNELS: frozenset[str] = frozenset({P_B})
SAMPLE_UNITS: dict[str, str] = {
    X: "m", P_A: "Pa", P_B: "Pa", P_L: "Pa", ALPHA: "m",
    END_LEFT: "0/1", END_RIGHT: "0/1", X_RAW: "m",
}


PLAUSIBLE: dict[str, tuple[float, float]] = {
    X: (-10.0, 10.0), X_RAW: (-10.0, 10.0),          # m: a 0.5 m stroke, any encoder offset
    # Pa abs: a chamber near vacuum reads a little below 0 through sensor noise and the ADC (one
    # count of 315 bar / 2^15 is 961 Pa: seen on p_B), but not a bar below it nor beyond 1000 bar
    P_A: (-1e5, 1000e5), P_B: (-1e5, 1000e5), P_L: (-1e5, 1000e5),
    ALPHA: (-0.05, 0.05),                            # m: the control cylinder has +-17.7 mm
}
"""Readings outside these bounds cannot come from this rig's sensors: a broken sensor, cable or
sender, never a measurement. (The selector's own limits -- 250 bar, end switches -- are tighter
and act on plausible readings.)"""


class SampleError(ValueError):
    """A message or value that is not a valid measured sample (the text says which channel, why)."""


@dataclass(frozen=True, slots=True)
class MeasuredSample:
    """One measured instant of the rig. All values SI; stamp in integer nanoseconds."""

    stamp_ns: int
    x: float
    p_a: float
    p_b: Optional[float]
    p_l: float
    alpha: float
    end_left: bool
    end_right: bool
    x_raw: float

    def values(self) -> list[float]:
        """Channel values in SAMPLE_CHANNELS order (p_B omitted when None)."""
        out = [self.x, self.p_a]
        if self.p_b is not None:
            out.append(self.p_b)
        out += [self.p_l, self.alpha, 1.0 if self.end_left else 0.0,
                1.0 if self.end_right else 0.0, self.x_raw]
        return out

    def channel_names(self) -> tuple[str, ...]:
        """Channel names matching values()."""
        return SAMPLE_CHANNELS if self.p_b is not None else _NAMES_WITHOUT_P_B

    def is_finite(self) -> bool:
        """True when every present channel is a finite number."""
        return all(math.isfinite(v) for v in self.values())


_NAMES_WITHOUT_P_B: tuple[str, ...] = tuple(c for c in SAMPLE_CHANNELS if c != P_B)


def sample_from_channels(stamp_ns: int, names: list[str] | tuple[str, ...],
                         values: list[float] | tuple[float, ...]) -> MeasuredSample:
    """Build a sample from parallel name/value lists; raise SampleError if anything is off.

    Refuses: a length mismatch, an unknown or repeated channel, a missing required channel, a
    non-finite or implausible value (PLAUSIBLE), an end switch that is not 0 or 1. Order of the channels does not matter.
    """
    if len(names) != len(values):
        raise SampleError(f"{len(names)} channel names but {len(values)} values")
    got: dict[str, float] = {}
    for name, value in zip(names, values):
        if name not in SAMPLE_UNITS:
            raise SampleError(f"unknown channel {name!r}")
        if name in got:
            raise SampleError(f"channel {name!r} appears twice")
        v = float(value)
        if not math.isfinite(v):
            raise SampleError(f"channel {name!r} is not finite ({v})")
        lo, hi = PLAUSIBLE.get(name, (-math.inf, math.inf))
        if not lo <= v <= hi:
            raise SampleError(f"channel {name!r} = {v:g} {SAMPLE_UNITS[name]} is outside the "
                              f"plausible [{lo:g}, {hi:g}]: a sensor fault")
        got[name] = v
    missing = [c for c in SAMPLE_CHANNELS if c not in got and c not in OPTIONAL_CHANNELS]
    if missing:
        raise SampleError(f"missing channel(s) {', '.join(missing)}")
    for switch in (END_LEFT, END_RIGHT):
        if got[switch] not in (0.0, 1.0):
            raise SampleError(f"end switch {switch!r} must be 0 or 1, got {got[switch]}")
    return MeasuredSample(
        stamp_ns=int(stamp_ns), x=got[X], p_a=got[P_A], p_b=got.get(P_B), p_l=got[P_L],
        alpha=got[ALPHA], end_left=got[END_LEFT] == 1.0, end_right=got[END_RIGHT] == 1.0,
        x_raw=got[X_RAW])


# The simulator's true state, published for evaluation only (a real rig has no such topic).
GROUND_TRUTH_CHANNELS: tuple[str, ...] = ("x", "v", "p_A", "p_B", "p_L", "alpha", "alpha_dot")
GROUND_TRUTH_UNITS: tuple[str, ...] = ("m", "m/s", "Pa", "Pa", "Pa", "m", "m/s")
