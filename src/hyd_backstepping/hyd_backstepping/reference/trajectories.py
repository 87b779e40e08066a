"""Reference trajectories with analytic derivatives: x_d and its first three derivatives, SI.

Shapes (time t in s from the start of the shape):
- `Sine`:   x = x0 + A (1 - cos(2 pi f t)): starts at rest at its lower extremum x0 (the test
            set's form, rig.md §5: 0.25 m - A cos(w t) with x0 = 0.25 m - A);
- `SmoothStep`: a step of height d through four first-order lags of time constant tau:
            x = x0 + d (1 - e^{-t/tau} sum_{n<4} (t/tau)^n / n!), C3-smooth, peak speed 0.224 d / tau;
- `Poly7`:  the point-to-point move of seed 002, x = x0 + d s(t/T), s = -20t^7 + 70t^6 - 84t^5 + 35t^4:
            zero velocity, acceleration and jerk at both ends, peak speed 35/16 d/T;
- `Hold`:   stay at x0.
A `Sequence` chains shapes end to end; each shape starts where the previous one ended, so a
sequence is continuous in position by construction. `check` refuses a trajectory (with the reason)
that leaves the stroke or exceeds a speed or acceleration limit. No rclpy import.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence as Seq

import numpy as np

RefPoint = tuple[float, float, float, float]
"""(x_d [m], v_d [m/s], a_d [m/s^2], j_d [m/s^3])."""


class TrajectoryError(ValueError):
    """A trajectory that cannot be built or run; the text says why."""


class Shape:
    """One piece of a trajectory, relative to its own start position x0 (set by the sequence)."""

    duration: float
    displacement: float  # end position - start position [m]

    def at(self, t: float, x0: float) -> RefPoint:  # pragma: no cover - interface
        raise NotImplementedError


@dataclass(frozen=True)
class Hold(Shape):
    duration: float
    displacement: float = 0.0

    def at(self, t: float, x0: float) -> RefPoint:
        return (x0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Sine(Shape):
    """x = x0 + A (1 - cos(w t)): from rest at x0 (its lower extremum) over `cycles` periods."""

    amplitude: float
    frequency: float
    duration: float

    @property
    def displacement(self) -> float:
        w = 2 * math.pi * self.frequency
        return self.amplitude * (1.0 - math.cos(w * self.duration))

    def at(self, t: float, x0: float) -> RefPoint:
        w = 2 * math.pi * self.frequency
        a, c, s = self.amplitude, math.cos(w * t), math.sin(w * t)
        return (x0 + a * (1.0 - c), a * w * s, a * w * w * c, -a * w ** 3 * s)


@dataclass(frozen=True)
class SmoothStep(Shape):
    """A step of `height` smoothed by four first-order lags of `tau`; lasts `duration`."""

    height: float
    tau: float
    duration: float

    @property
    def displacement(self) -> float:
        return self.at(self.duration, 0.0)[0]

    def at(self, t: float, x0: float) -> RefPoint:
        d, tau = self.height, self.tau
        r = t / tau
        e = math.exp(-r)
        # x = d (1 - e (1 + r + r^2/2 + r^3/6)); dx/dt = d e r^3 / (6 tau); the Gamma(4) density
        x = d * (1.0 - e * (1.0 + r + r * r / 2.0 + r ** 3 / 6.0))
        v = d * e * r ** 3 / (6.0 * tau)
        a = d * e * (3.0 * r * r - r ** 3) / (6.0 * tau * tau)
        j = d * e * (6.0 * r - 6.0 * r * r + r ** 3) / (6.0 * tau ** 3)
        return (x0 + x, v, a, j)


@dataclass(frozen=True)
class Poly7(Shape):
    """Point-to-point move by `distance` in `duration` with the 7th-order polynomial of seed 002."""

    distance: float
    duration: float

    @property
    def displacement(self) -> float:
        return self.distance

    def at(self, t: float, x0: float) -> RefPoint:
        T, d = self.duration, self.distance
        tau = min(max(t / T, 0.0), 1.0)
        t2, t3 = tau * tau, tau ** 3
        s = t3 * tau * (35.0 - 84.0 * tau + 70.0 * t2 - 20.0 * t3)
        ds = t3 * (140.0 - 420.0 * tau + 420.0 * t2 - 140.0 * t3)
        dds = t2 * (420.0 - 1680.0 * tau + 2100.0 * t2 - 840.0 * t3)
        ddds = tau * (840.0 - 5040.0 * tau + 8400.0 * t2 - 4200.0 * t3)
        return (x0 + d * s, d * ds / T, d * dds / T ** 2, d * ddds / T ** 3)


@dataclass
class Limits:
    """What the rig can follow: stroke [m], speed [m/s], acceleration [m/s^2]."""

    x_min: float
    x_max: float
    max_speed: float
    max_acceleration: float


class Trajectory:
    """A named sequence of shapes starting at `start` [m]; evaluate with `at(t)`."""

    def __init__(self, name: str, start: float, shapes: Seq[Shape]):
        if not shapes:
            raise TrajectoryError(f"trajectory {name!r} has no segments")
        if not math.isfinite(start):
            raise TrajectoryError(f"trajectory {name!r}: start {start!r} is not finite")
        self.name = name
        self.start = float(start)
        self.shapes = list(shapes)
        self._t0: list[float] = []
        self._x0: list[float] = []
        t, x = 0.0, self.start
        for sh in self.shapes:
            if not (math.isfinite(sh.duration) and sh.duration > 0):
                raise TrajectoryError(f"trajectory {name!r}: a segment has duration {sh.duration!r}")
            self._t0.append(t)
            self._x0.append(x)
            t += sh.duration
            x += sh.displacement
        self.duration = t
        self.end = x

    def at(self, t: float) -> RefPoint:
        """Reference at trajectory time t [s]; before 0 and after the end it holds at rest."""
        if t <= 0.0:
            return (self.start, 0.0, 0.0, 0.0)
        if t >= self.duration:
            return (self.end, 0.0, 0.0, 0.0)
        i = int(np.searchsorted(self._t0, t, side="right")) - 1
        return self.shapes[i].at(t - self._t0[i], self._x0[i])

    def sampled(self, period: float) -> np.ndarray:
        """Array (n x 4) of reference points every `period` seconds over the whole trajectory."""
        n = int(math.floor(self.duration / period)) + 1
        return np.array([self.at(k * period) for k in range(n)])

    def check(self, limits: Limits, period: float = 1e-3) -> str:
        """'' if the rig can follow this trajectory, else why not (stroke, speed, acceleration)."""
        pts = self.sampled(period)
        lo, hi = pts[:, 0].min(), pts[:, 0].max()
        if lo < limits.x_min or hi > limits.x_max:
            return (f"trajectory {self.name!r} leaves the stroke: it spans {lo * 1e3:.2f} .. "
                    f"{hi * 1e3:.2f} mm, the rig allows {limits.x_min * 1e3:.1f} .. "
                    f"{limits.x_max * 1e3:.1f} mm")
        v = np.abs(pts[:, 1]).max()
        if v > limits.max_speed:
            return (f"trajectory {self.name!r} needs {v * 1e3:.2f} mm/s, more than the rig's "
                    f"{limits.max_speed * 1e3:.2f} mm/s at full pump flow")
        # a jump of velocity between segments is an infinite acceleration the samples would miss
        jumps = np.abs(np.diff(pts[:, 1])) / period
        k = int(np.argmax(jumps)) if len(jumps) else 0
        if len(jumps) and jumps[k] > 2.0 * limits.max_acceleration + 1e-12:
            return (f"trajectory {self.name!r} changes velocity abruptly at t = {k * period:.3f} s "
                    f"(segments must join at the same velocity)")
        a = np.abs(pts[:, 2]).max()
        if a > limits.max_acceleration:
            return (f"trajectory {self.name!r} needs {a * 1e3:.1f} mm/s^2, more than the "
                    f"acceleration limit {limits.max_acceleration * 1e3:.1f} mm/s^2")
        return ""


# ------------------------------------------------------------------------------------ files
_SHAPES = {
    "hold": (Hold, ("duration",)),
    "sine": (Sine, ("amplitude", "frequency", "duration")),
    "smooth_step": (SmoothStep, ("height", "tau", "duration")),
    "poly7": (Poly7, ("distance", "duration")),
}


def shape_from_spec(spec: Mapping[str, Any], where: str) -> Shape:
    """One shape from a mapping like {type: poly7, distance: 0.1, duration: 20}."""
    if not isinstance(spec, Mapping) or "type" not in spec:
        raise TrajectoryError(f"{where}: a segment needs a 'type' ({', '.join(_SHAPES)})")
    kind = spec["type"]
    if kind not in _SHAPES:
        raise TrajectoryError(f"{where}: unknown segment type {kind!r} ({', '.join(_SHAPES)})")
    cls, fields = _SHAPES[kind]
    extra = set(spec) - set(fields) - {"type"}
    if extra:
        raise TrajectoryError(f"{where}: {kind} segment has unknown key(s) {sorted(extra)}")
    values = []
    for f in fields:
        if f not in spec:
            raise TrajectoryError(f"{where}: {kind} segment lacks {f!r}")
        v = spec[f]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise TrajectoryError(f"{where}: {kind}.{f} must be a finite number, got {v!r}")
        values.append(float(v))
    if kind == "smooth_step" and values[1] <= 0:
        raise TrajectoryError(f"{where}: smooth_step.tau must be > 0")
    if kind == "sine" and values[1] <= 0:
        raise TrajectoryError(f"{where}: sine.frequency must be > 0")
    return cls(*values)


def trajectories_from_mapping(tree: Any, source: str) -> dict[str, Trajectory]:
    """{name: Trajectory} from {trajectories: {name: {start: x0, segments: [...]}}}."""
    if not isinstance(tree, Mapping) or not isinstance(tree.get("trajectories"), Mapping):
        raise TrajectoryError(f"{source}: top level must have a 'trajectories' mapping")
    out = {}
    for name, spec in tree["trajectories"].items():
        where = f"{source}: trajectory {name!r}"
        if not isinstance(spec, Mapping) or "start" not in spec or "segments" not in spec:
            raise TrajectoryError(f"{where} needs 'start' and 'segments'")
        segs = spec["segments"]
        if not isinstance(segs, list):
            raise TrajectoryError(f"{where}: 'segments' must be a list")
        start = spec["start"]
        if isinstance(start, bool) or not isinstance(start, (int, float)):
            raise TrajectoryError(f"{where}: 'start' must be a number, got {start!r}")
        shapes = [shape_from_spec(s, f"{where} segment {i}") for i, s in enumerate(segs)]
        out[str(name)] = Trajectory(str(name), float(start), shapes)
    if not out:
        raise TrajectoryError(f"{source}: no trajectories")
    return out


def load_trajectory_file(path) -> dict[str, Trajectory]:
    """Trajectories of a YAML file (see config/trajectories.yaml); TrajectoryError names the file."""
    from hyd_msgs_util.config_files import ConfigError, load_yaml
    try:
        tree = load_yaml(path)
    except ConfigError as exc:
        raise TrajectoryError(str(exc)) from None
    return trajectories_from_mapping(tree, str(path))
